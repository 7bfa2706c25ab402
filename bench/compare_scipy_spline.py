#!/usr/bin/python3
"""Compare kinetrace's m = 2 smoothing spline with scipy 1.10 make_smoothing_spline.

scipy minimises sum w_i (y_i - f(x_i))^2 + lam * int f''^2 (its docstring), so with unit weights
lam equals kinetrace's p.

Usage: compare_scipy_spline.py [KINETRACE]
KINETRACE is the path of the kinetrace command-line program (e.g. build/apps/kinetrace, from a
build that has the `smooth` command). With it the script writes N = 200000 uneven samples to a
CSV file with header `t,y`, runs
    KINETRACE smooth IN.csv OUT.csv --method spline --m 2 --mode p --value LAM --derivatives 0
reads OUT.csv (header `t,y`) and prints the max abs difference to scipy's fit and both run times.
It always times scipy (given lam, N = 200000; GCV, N = 100000).
"""
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.interpolate import make_smoothing_spline


def main():
    rng = np.random.default_rng(1)
    n = 200000
    x = np.cumsum(0.005 + 0.01 * rng.random(n))
    y = np.sin(2 * np.pi * 0.8 * x) + 0.05 * rng.standard_normal(n)
    lam = 1e-4
    t0 = time.perf_counter()
    ref = make_smoothing_spline(x, y, lam=lam)(x)
    print(f"scipy given lam, N={n}: {time.perf_counter() - t0:.3f} s")
    if len(sys.argv) > 1:
        with tempfile.TemporaryDirectory() as tmp:
            inp = os.path.join(tmp, "in.csv")
            out = os.path.join(tmp, "out.csv")
            np.savetxt(inp, np.column_stack([x, y]), delimiter=",", header="t,y", comments="",
                       fmt="%.17g")
            cmd = [sys.argv[1], "smooth", inp, out, "--method", "spline", "--m", "2", "--mode",
                   "p", "--value", repr(lam), "--derivatives", "0"]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            elapsed = time.perf_counter() - t0
            ours = np.loadtxt(out, delimiter=",", skiprows=1)
        if ours.shape != (n, 2) or np.max(np.abs(ours[:, 0] - x)) > 1e-9 * np.max(x):
            sys.exit(f"unexpected output layout from {sys.argv[1]}")
        diff = np.max(np.abs(ours[:, 1] - ref))
        print(f"kinetrace smooth (incl. CSV I/O), N={n}: {elapsed:.3f} s")
        print(f"max abs diff kinetrace vs scipy (N={n}, lam={lam}): {diff:.3e}")
    n2 = 100000
    x2 = np.arange(n2) * 0.01
    y2 = np.sin(2 * np.pi * 1.3 * x2) + 0.01 * rng.standard_normal(n2)
    t0 = time.perf_counter()
    try:
        make_smoothing_spline(x2, y2)
        print(f"scipy GCV, N={n2}: {time.perf_counter() - t0:.2f} s")
    except Exception as e:  # noqa: BLE001 - report whatever scipy raises
        print(f"scipy GCV, N={n2}: failed after {time.perf_counter() - t0:.2f} s: {e}")


if __name__ == "__main__":
    main()
