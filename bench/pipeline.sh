#!/usr/bin/env bash
# bench/pipeline: the demo trial at 4 × 1280×720, 60 fps (default 10 s) through the whole
# pipeline; prints the time per stage, the real-time factor (footage seconds / processing
# seconds, synthesis excluded, detection included: for the session, trial and calibration
# footage through every stage, and for the trial alone) and the peak resident memory.
#   bench/pipeline.sh [BUILD_DIR] [SECONDS] [THREADS] [full]
# (a 4th argument `full` detects on the full frame of every frame: `kinetrace demo --full-frame`;
# the default tracks tags from frame to frame).
set -euo pipefail
build=${1:-build}
seconds=${2:-10}
threads=${3:-0}
track=()
[[ "${4:-}" == full ]] && track=(--full-frame)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
kinetrace="$build/apps/kinetrace"
[[ -x "$kinetrace" ]] || { echo "bench/pipeline: $kinetrace not found (build first)" >&2; exit 1; }
/usr/bin/time -v -o "$out/time.txt" "$kinetrace" demo --out "$out/demo" --seconds "$seconds" \
  --threads "$threads" "${track[@]}" --quiet > "$out/table.txt"
cat "$out/table.txt"
rss_kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$out/time.txt")
/usr/bin/python3 - "$out/demo/demo.json" "$seconds" "$rss_kb" <<'PY'
import json, sys
j = json.load(open(sys.argv[1])); seconds = float(sys.argv[2]); rss = int(sys.argv[3])
st = j["seconds"]
proc = sum(v for k, v in st.items() if k != "synthesize")
trial = proc - st.get("calibrate", 0.0)
fs = j.get("footage_seconds", {})
calib = float(fs.get("calibration", 0.0))
print("\nbench/pipeline: %.0f s of 4-camera footage, %.0f s of calibration footage at %.0f fps"
      % (seconds, calib, float(fs.get("calibration_fps", 0.0))))
for k, v in st.items():
    print("  %-12s %8.1f s" % (k, v))
print("  processing   %8.1f s (synthesis excluded)" % proc)
print("  real-time factor %.2f for the session (%.0f s of footage / processing s); %.2f for the "
      "trial alone (calibration excluded: done once per session)"
      % ((seconds + calib) / proc, seconds + calib, seconds / trial))
print("  peak RSS %.0f MiB" % (rss / 1024.0))
PY
