#!/usr/bin/env bash
# bench/realism_table: the demo's 4-camera 1280×720 walking session rendered with every synth
# realism preset, through the whole pipeline (`kinetrace demo --realism P`), scored against the
# exact truth. Per preset: tag-corner recall and error of the detections (the run's residual table
# against truth/projections.csv, every truth-visible landmark of every camera frame), landmark
# RMSE, joint-angle RMSE, the verdict, failed IK frames, the time to render and the real-time
# factor (footage seconds / processing seconds, synthesis excluded).
#   bench/realism_table.sh [BUILD_DIR] [SECONDS] [SEEDS] [PRESETS]
# e.g. bench/realism_table.sh build 2.5 "1 2" "ideal lab webcam phone"
set -euo pipefail
build=${1:-build}
seconds=${2:-2.5}
seeds=${3:-1}
presets=${4:-ideal lab webcam phone}
kinetrace="$build/apps/kinetrace"
[[ -x "$kinetrace" ]] || { echo "bench/realism_table: $kinetrace not found (build first)" >&2; exit 1; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for seed in $seeds; do
  for p in $presets; do
    d="$out/$p-$seed"
    "$kinetrace" demo --out "$d" --seconds "$seconds" --seed "$seed" --realism "$p" --quiet \
      > "$d.txt" 2>&1 || true
  done
done
/usr/bin/python3 - "$out" "$seeds" "$presets" <<'PY'
import csv, json, math, os, sys
root, seeds, presets = sys.argv[1], sys.argv[2].split(), sys.argv[3].split()

def corner_scores(d):
    """Recall and error of the run's observations against the truth's visible projections."""
    truth = {}
    names = {}
    with open(os.path.join(d, "session", "truth", "projections.csv")) as f:
        for r in csv.DictReader(f):
            if r["visible"] == "1":
                truth[(int(r["frame"]), r["camera"], r["landmark"])] = (float(r["u"]), float(r["v"]))
    res = os.path.join(d, "run", "residuals.csv")
    if not os.path.exists(res):
        return None
    n = 0; sx = sy = s2 = 0.0; matched = set()
    with open(res) as f:
        for r in csv.DictReader(f):
            k = (int(r["frame"]), r["camera"], r["landmark"])
            t = truth.get(k)
            if t is None or k in matched:
                continue
            ex, ey = float(r["u"]) - t[0], float(r["v"]) - t[1]
            if ex * ex + ey * ey > 4.0:  # > 2 px: not this landmark's image
                continue
            matched.add(k); n += 1; sx += ex; sy += ey; s2 += ex * ex + ey * ey
    if n == 0:
        return {"recall": 0.0, "bias": float("nan"), "rms": float("nan"), "n": 0}
    return {"recall": len(matched) / max(1, len(truth)), "bias": math.hypot(sx / n, sy / n),
            "rms": math.sqrt(s2 / n), "n": n}

rows = {}
for seed in seeds:
    for p in presets:
        d = os.path.join(root, f"{p}-{seed}")
        try:
            j = json.load(open(os.path.join(d, "demo.json")))
        except (OSError, ValueError):
            err = open(d + ".txt").read().strip().splitlines()[-1:] if os.path.exists(d + ".txt") else ["?"]
            rows[(p, seed)] = {"error": err[0][:120]}
            continue
        c = corner_scores(d) or {"recall": float("nan"), "bias": float("nan"), "rms": float("nan"), "n": 0}
        failed = None
        fit = os.path.join(d, "run", "fit.json")
        if os.path.exists(fit):
            failed = json.load(open(fit)).get("frames_failed")
        st = j["seconds"]
        proc = sum(v for k, v in st.items() if k != "synthesize")
        footage = j["footage_seconds"]["trial"] + j["footage_seconds"]["calibration"]
        rows[(p, seed)] = dict(c, lm=j["landmark_rmse_raw_mm"], valid=j["landmark_valid_fraction"],
                               ja=j["joint_angle_rmse_deg"], verdict=j["verdict"] or "-",
                               stopped=j["stopped"], failed=failed, synth=st.get("synthesize", 0.0),
                               rtf=footage / proc if proc > 0 else float("nan"),
                               rot=j["calibration"]["rotation_deg"], pos=j["calibration"]["position_mm"])

def f(v, fmt):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

print("| preset | seed | corner recall (vs ideal) | corner bias / RMS (px) | calibration rot / pos | landmark RMSE raw (valid) | joint angles RMSE | verdict | failed IK frames | render s | real-time factor |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for seed in seeds:
    ideal = rows.get(("ideal", seed), {}).get("recall")
    for p in presets:
        r = rows[(p, seed)]
        if "error" in r:
            print(f"| {p} | {seed} | failed: {r['error']} |||||||||")
            continue
        rel = f" ({100 * r['recall'] / ideal:.0f} %)" if ideal else ""
        print(f"| {p} | {seed} | {100 * r['recall']:.1f} %{rel} | {f(r['bias'], '.3f')} / {f(r['rms'], '.3f')} "
              f"| {f(r['rot'], '.3f')}° / {f(r['pos'], '.2f')} mm | {f(r['lm'], '.2f')} mm ({100 * r['valid']:.1f} %) "
              f"| {f(r['ja'], '.2f')}° | {r['verdict']}{' (stopped)' if r['stopped'] else ''} | {f(r['failed'], 'd')} "
              f"| {r['synth']:.0f} | {f(r['rtf'], '.2f')} |")
PY
