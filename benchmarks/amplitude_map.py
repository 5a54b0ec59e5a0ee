"""Benchmark: the Fig. 3.12 amplitude map as one vectorised ODE system vs a point-by-point loop.

Run as ``python benchmarks/amplitude_map.py [--n 40] [--subset 20] [--seed 0]``.

The vectorised map integrates all n x n grid points of eq. 3.11 in a single solve_ivp call
(:func:`fpse_lab.analysis.limit_cycle.amplitude_map`).  The point-by-point reference solves a
random subset of the grid points one at a time with :func:`~fpse_lab.analysis.limit_cycle.
limit_cycle` (same solver, tolerances, transient and measurement window), its time is
extrapolated to the full grid, and the amplitudes of the two are compared on the subset.

The grid (kp in [0, 0.4], kc in [0, 1]) is our choice: the thesis does not print the axes
of Fig. 3.12.  It spans the Hopf point kp = 0.2636 at fl = -0.02.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fpse_lab.analysis import limit_cycle as lc
from fpse_lab.model import gas_spring as gs

FIG_3_12 = dict(fl=-0.02, fc=0.05, eps=(1.0, 1.0, 1.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="grid points per axis (default 40)")
    ap.add_argument("--subset", type=int, default=20, help="grid points solved point by point (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed for choosing the subset")
    ap.add_argument("--t-end", type=float, default=300.0)
    ap.add_argument("--window", type=float, default=60.0)
    args = ap.parse_args(argv)

    kp = np.linspace(0.0, 0.4, args.n)
    kc = np.linspace(0.0, 1.0, args.n)
    common = dict(t_end=args.t_end, window=args.window, **FIG_3_12)

    t0, c0 = time.perf_counter(), time.process_time()
    amap = lc.amplitude_map(kp, kc, **common)
    t_vec, c_vec = time.perf_counter() - t0, time.process_time() - c0

    # a random subset, so the extrapolation sees limit cycles and decaying points in the
    # proportion the grid has them (a regular sub-grid over-weights the cheap decaying rows)
    rng = np.random.default_rng(args.seed)
    flat = rng.choice(args.n**2, size=min(args.subset, args.n**2), replace=False)
    t0, c0 = time.perf_counter(), time.process_time()
    loop = {}
    for k in flat:
        i, j = divmod(int(k), args.n)
        loop[i, j] = lc.limit_cycle(kp=kp[i], kc=kc[j], **common)
    t_loop, c_loop = time.perf_counter() - t0, time.process_time() - c0
    n_sub = len(loop)
    n_sub_stable = sum(bool(amap.origin_stable[i, j]) for i, j in loop)
    t_loop_full = t_loop / n_sub * args.n**2
    c_loop_full = c_loop / n_sub * args.n**2

    d_xd = np.array([abs(lc.amplitude_xd - amap.amplitude_xd[i, j]) for (i, j), lc in loop.items()])
    d_xp = np.array([abs(lc.amplitude_xp - amap.amplitude_xp[i, j]) for (i, j), lc in loop.items()])
    scale = np.array([max(lc.amplitude_xd, lc.amplitude_xp, 1e-3) for lc in loop.values()])
    worst_rel = float(np.max(np.maximum(d_xd, d_xp) / scale))
    agree = worst_rel < 1e-4

    print(f"amplitude map {args.n}x{args.n} (kp 0..0.4, kc 0..1; fl = -0.02, fc = 0.05, eps = 1; "
          f"t_end = {args.t_end:g}, window = {args.window:g})")
    print("  (wall-clock s / CPU s of this process)")
    print(f"  vectorised, one solve_ivp over {args.n**2} points: {t_vec:8.2f} / {c_vec:8.2f}  ({amap.nfev} rhs calls)")
    print(f"  point by point, {n_sub} random points:            {t_loop:8.2f} / {c_loop:8.2f}  "
          f"({c_loop / n_sub:.3f} CPU s per point; {n_sub - n_sub_stable} limit cycles, {n_sub_stable} decaying)")
    print(f"  point by point extrapolated to {args.n**2} points:   {t_loop_full:8.1f} / {c_loop_full:8.1f}")
    print(f"  speed-up (extrapolated loop / vectorised):     {t_loop_full / t_vec:8.1f} x wall, "
          f"{c_loop_full / c_vec:.1f} x CPU")
    print(f"  agreement on the {n_sub}-point subset: max |d x_d| = {d_xd.max():.2e}, "
          f"max |d x_p| = {d_xp.max():.2e}, worst relative {worst_rel:.2e} -> {'OK' if agree else 'MISMATCH'}")
    settled = amap.converged | amap.origin_stable
    print(f"  grid points settled: {int(amap.converged.sum())} limit cycles converged, "
          f"{int(amap.origin_stable.sum())} with a stable origin (kp > Hopf point), "
          f"{int((~settled).sum())} still growing/decaying near the Hopf point")
    print(f"  peak amplitudes: x_d {amap.amplitude_xd.max():.3f}, x_p {amap.amplitude_xp.max():.3f} "
          f"at kp = kc = 0 ({gs.to_hz(amap.omega[0, 0]):.2f} Hz)")
    return 0 if agree else 1


if __name__ == "__main__":
    raise SystemExit(main())
