#!/usr/bin/python3
"""Compare kinetrace's dual-pass Butterworth with scipy.signal.butter + filtfilt.

Usage: /usr/bin/python3 bench/compare_scipy_butterworth.py [path/to/kt_bench]   (default build/bench/kt_bench)

1. Values: writes a long test signal and a list of cases (orders 2 and 4, several cutoffs, both
   pad-length conventions) to a temporary folder, lets kt_bench filter them (its
   KT_BUTTERWORTH_COMPARE mode), filters the same signal with scipy and prints the max abs
   difference per case (target < 1e-10).
2. Speed: runs kt_bench's BM_Butterworth (N = 1000 … 1 000 000) and times scipy's
   butter + filtfilt on the same signals in the same run (best of several repeats), printing
   both in ms and the speed ratio.
"""
import json
import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np
from scipy import signal


def make_signal(n):
    # The same signal as bench/butterworth_bench.cc.
    t = 0.01 * np.arange(n, dtype=np.float64)
    return np.sin(2.0 * t) + 0.01 * np.sin(977.0 * t * t)


def main():
    kt_bench = sys.argv[1] if len(sys.argv) > 1 else "build/bench/kt_bench"
    fs = 100.0
    cases = [(2, 6.0, "scipy"), (2, 6.0, "matlab"), (2, 20.0, "scipy"), (4, 6.0, "scipy"),
             (4, 12.0, "matlab"), (2, 1.0, "scipy")]
    rng = np.random.default_rng(1)
    n = 200000
    y = make_signal(n) + 0.05 * rng.standard_normal(n)
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        y.astype("<f8").tofile(os.path.join(tmp, "input.f64"))
        with open(os.path.join(tmp, "cases.txt"), "w") as f:
            for order, fc, pad in cases:
                f.write(f"{order} {fc!r} {fs!r} {pad}\n")
        env = dict(os.environ, KT_BUTTERWORTH_COMPARE=tmp)
        # Comparison mode only: a filter that matches no benchmark.
        run = subprocess.run([kt_bench, "--benchmark_filter=^$"], env=env, capture_output=True,
                             text=True)
        if run.returncode != 0 or "KT_BUTTERWORTH_COMPARE" in run.stderr:
            sys.exit(f"kt_bench failed: {run.stderr}")
        print(f"values, N = {n} (noisy sine, fs = {fs} Hz):")
        for i, (order, fc, pad) in enumerate(cases):
            b, a = signal.butter(order, fc, fs=fs)
            ntaps = max(len(a), len(b))
            padlen = 3 * ntaps if pad == "scipy" else 3 * (ntaps - 1)
            ref = signal.filtfilt(b, a, y, padlen=padlen)
            ours = np.fromfile(os.path.join(tmp, f"out_{i}.f64"), dtype="<f8")
            diff = float(np.max(np.abs(ours - ref)))
            worst = max(worst, diff)
            print(f"  order {order} fc {fc:5.1f} Hz padlen {pad:6s} ({padlen:2d}): "
                  f"max |kinetrace - scipy| = {diff:.3e}")
    print(f"  worst: {worst:.3e} ({'OK' if worst < 1e-10 else 'ABOVE 1e-10'})")

    out = subprocess.run([kt_bench, "--benchmark_filter=BM_Butterworth/",
                          "--benchmark_format=json", "--benchmark_repetitions=5",
                          "--benchmark_report_aggregates_only=true"],
                         check=True, capture_output=True, text=True).stdout
    ours = {}
    for bm in json.loads(out)["benchmarks"]:
        if bm.get("aggregate_name") == "median":
            ours[int(bm["run_name"].split("/")[1])] = bm["real_time"]  # ms (Unit kMillisecond)
    print("\ntime, order 2, fc 6 Hz, odd padding (median of 5 for kinetrace, best of 5 for scipy):")
    print(f"  {'N':>8s} {'kinetrace ms':>13s} {'scipy ms':>10s} {'scipy/kinetrace':>16s}")
    for n in sorted(ours):
        x = make_signal(n)
        number = max(1, 200000 // n)

        def run():
            b, a = signal.butter(2, 6.0, fs=fs)
            return signal.filtfilt(b, a, x)

        t = min(timeit.repeat(run, number=number, repeat=5)) / number * 1e3
        print(f"  {n:8d} {ours[n]:13.3f} {t:10.3f} {t / ours[n]:16.2f}")


if __name__ == "__main__":
    main()
