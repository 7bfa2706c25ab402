#!/usr/bin/python3
"""Compare kinetrace's m = 2 smoothing spline with scipy 1.10 make_smoothing_spline.

scipy minimises sum w_i (y_i - f(x_i))^2 + lam * int f''^2 (its docstring), so with unit weights
lam equals kinetrace's p. Usage: compare_scipy_spline.py [DRIVER]. DRIVER is an optional program
that reads "N p" and then N lines "x y" on stdin and prints the N fitted values of a given-p,
m = 2 kinetrace fit; with it the script prints the max abs difference on N = 20000 uneven
samples. It always times scipy (given lam, N = 20000; GCV, N = 100000).
"""
import subprocess
import sys
import time

import numpy as np
from scipy.interpolate import make_smoothing_spline


def main():
    rng = np.random.default_rng(1)
    n = 20000
    x = np.cumsum(0.005 + 0.01 * rng.random(n))
    y = np.sin(2 * np.pi * 0.8 * x) + 0.05 * rng.standard_normal(n)
    lam = 1e-4
    t0 = time.perf_counter()
    ref = make_smoothing_spline(x, y, lam=lam)(x)
    print(f"scipy given lam, N={n}: {time.perf_counter() - t0:.3f} s")
    if len(sys.argv) > 1:
        inp = f"{n} {lam!r}\n" + "\n".join(f"{a!r} {b!r}" for a, b in zip(x, y)) + "\n"
        out = subprocess.run([sys.argv[1]], input=inp, capture_output=True, text=True, check=True)
        ours = np.array([float(v) for v in out.stdout.split()])
        print(f"max abs diff kinetrace vs scipy (N={n}, lam={lam}): {np.max(np.abs(ours - ref)):.3e}")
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
