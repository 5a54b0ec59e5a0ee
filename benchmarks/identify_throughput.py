"""Throughput and memory of ``fpse-lab identify`` (the CLI) on a long run, beside a minimal pipeline.

The run (default 10 min at 10 kHz) is written with h5py into a temporary directory as the run
writer lays it out: /channels/x_p (float32; units mm, sample_rate_hz, t0_s). The signal is
what the lab records: a probe rest offset (1.5 mm) with a slow thermal drift, white noise
(2 um), and a pluck every 4 s (jittered): a hold at +0.5 mm, then a free decay of the piston
(zeta 0.21, 5.6 Hz, like the second arrangement) with a weak displacer mode (4 %, zeta 0.1,
3.1 Hz). No pluck events: the decays are found from the signal.

Measured, in the same run:

* ``fpse-lab identify RUN --json --no-store`` as a subprocess (wall time including start-up;
  peak RSS: the CLI process's VmHWM), after one warm-up call, its bytecode cached as an
  installed package's is (``cli_env``);
* the baseline: a minimal pipeline a competent user would write in the same process: read the
  channel, cut it at the known releases (the truth, which identify must find itself), and fit
  two damped modes plus offset to each decay with scipy's least_squares (block-averaged to 32
  samples per period, started from the true parameters: the least work that gives the same
  accuracy);

each alone and with ``--load N`` busy processes (pure-Python loops, one per core) running
beside it, so the ratio loaded / alone is measured on the same machine in the same minute;
and a fixed single-threaded CPU loop the same way: what the load costs a program that only
computes (``cpu_loop``).

    python benchmarks/identify_throughput.py [--minutes 10] [--rate 10000] [--load 2] [--repeat 1]

The CLI subprocess runs ``python -c``, which puts the current directory first on sys.path: it
measures the ``fpse_lab`` of the directory it is run from (PYTHONPATH comes after it). Run it
from the tree you want to measure.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

OFFSET_MM, DRIFT_MM, DRIFT_PERIOD_S, NOISE_MM = 1.5, 0.05, 3600.0, 0.002
AMPLITUDE_MM, HOLD_S, PERIOD_S = 0.5, 0.3, 4.0
PISTON = (0.21, 5.6)
DISPLACER = (0.04 * AMPLITUDE_MM, 0.1, 3.1)  # amplitude, zeta, fn
CHUNK = 1 << 20


def pluck_times(duration: float, rng) -> np.ndarray:
    t = np.arange(2.0, duration - 2.0, PERIOD_S)
    return t + rng.uniform(-0.5, 0.5, t.size)


def signal(t: np.ndarray, releases: np.ndarray) -> np.ndarray:
    """The noise-free displacement at times t (one chunk), in mm."""
    x = OFFSET_MM + DRIFT_MM * np.sin(2 * math.pi * t / DRIFT_PERIOD_S)
    zeta, fn = PISTON
    wn = 2 * math.pi * fn
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    a2, z2, f2 = DISPLACER
    w2 = 2 * math.pi * f2
    grabs = releases - HOLD_S
    first = max(0, int(np.searchsorted(releases, t[0])) - 1)
    for k in range(first, releases.size):
        if grabs[k] > t[-1]:
            break
        end = grabs[k + 1] if k + 1 < releases.size else math.inf
        hold = (t >= grabs[k]) & (t < releases[k])
        x[hold] += AMPLITUDE_MM * np.clip((t[hold] - grabs[k]) / (0.3 * HOLD_S), 0, 1)
        free = (t >= releases[k]) & (t < end)
        tt = t[free] - releases[k]
        x[free] += AMPLITUDE_MM * np.exp(-s * tt) * (np.cos(wd * tt) + s / wd * np.sin(wd * tt))
        x[free] += a2 * np.exp(-z2 * w2 * tt) * np.sin(w2 * math.sqrt(1 - z2**2) * tt)
    return x


def write_run(path: Path, duration: float, rate: float, rng) -> np.ndarray:
    """The run, written by the project's own RunWriter from acquisition documents."""
    from fpse_lab.runs.writer import RunWriter, now_iso

    n = int(duration * rate)
    releases = pluck_times(duration, rng)
    with RunWriter(path) as w:
        w({"kind": "start", "time": now_iso(), "setup_name": "throughput", "setup_text": "name: throughput\n",
           "setup_path": "", "software_version": "bench", "metadata": {"duration_s": duration}})
        w({"kind": "descriptor", "streams": {"channels": {"sample_rate_hz": rate, "attrs": {}, "fields": {
            "x_p": {"units": "mm", "dtype": "float32", "description": "synthetic piston displacement"}}}}})
        for start in range(0, n, CHUNK):
            t = np.arange(start, min(start + CHUNK, n)) / rate
            w({"kind": "block", "stream": "channels", "time": t,
               "data": {"x_p": (signal(t, releases) + NOISE_MM * rng.standard_normal(t.size)).astype(np.float32)}})
        w({"kind": "stop", "status": "complete", "reason": "", "time": now_iso()})
    return releases


# The CLI's own entry point, reporting its peak RSS on the way out: VmHWM of its address space
# (the rusage of a forked child counts the parent's pages from before the exec).
_CLI = """
import atexit, sys
def _peak():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            sys.stderr.write("VMHWM_KB " + line.split()[1] + "\\n")
atexit.register(_peak)
from fpse_lab.cli import main
sys.argv = ["fpse-lab", *sys.argv[1:]]
sys.exit(main())
"""


def cli_env(cache: Path) -> dict:
    """The environment of the CLI runs: with its modules' bytecode cached (in ``cache``, not in
    the source tree), as an installed package runs. This machine sets PYTHONDONTWRITEBYTECODE,
    which would have every call compile fpse_lab again (about 55 ms of start-up)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(cache)
    return env


def run_cli(path: Path, env: dict | None = None) -> tuple[float, dict, float]:
    """Wall time, parsed JSON and peak RSS [MB] of ``fpse-lab identify PATH --json --no-store``
    (the CLI's main in a fresh interpreter, as the installed script runs it)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _CLI, "identify", str(path), "--json", "--no-store"],
                          capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"fpse-lab identify failed ({proc.returncode}): {proc.stderr.strip()}")
    peak = [int(line.split()[1]) for line in proc.stderr.splitlines() if line.startswith("VMHWM_KB ")]
    return elapsed, json.loads(proc.stdout), (peak[-1] / 1024 if peak else math.nan)


def minimal_pipeline(path: Path, releases: np.ndarray) -> tuple[float, list[tuple[float, float]]]:
    """The baseline: known releases, two damped modes + offset per decay by least squares."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    with h5py.File(path, "r") as f:
        ds = f["channels/x_p"]
        fs = float(ds.attrs["sample_rate_hz"])
        x = ds[()].astype(np.float64)
    zeta, fn = PISTON
    wn = 2 * math.pi * fn
    p_true = [zeta * wn, wn * math.sqrt(1 - zeta**2), DISPLACER[1] * 2 * math.pi * DISPLACER[2],
              2 * math.pi * DISPLACER[2] * math.sqrt(1 - DISPLACER[1] ** 2)]
    k = int(fs // (32 * fn))
    out = []
    for r, nxt in zip(releases, np.append(releases[1:], np.inf)):
        i0, i1 = int(math.ceil(r * fs)), int(min((nxt - HOLD_S) * fs, x.size))
        y = x[i0:i1][: (i1 - i0) // k * k].reshape(-1, k).mean(axis=1)
        t = (np.arange(y.size) * k + (k - 1) / 2) / fs

        def resid(p):
            e1, e2 = np.exp(-p[0] * t), np.exp(-p[2] * t)
            A = np.column_stack([np.ones_like(t), e1 * np.cos(p[1] * t), e1 * np.sin(p[1] * t),
                                 e2 * np.cos(p[3] * t), e2 * np.sin(p[3] * t)])
            c, *_ = np.linalg.lstsq(A, y, rcond=None)
            return A @ c - y

        sol = least_squares(resid, p_true, method="lm")
        s, w = sol.x[0], sol.x[1]
        out.append((s / math.hypot(s, w), math.hypot(s, w) / (2 * math.pi)))
    return time.perf_counter() - t0, out


def cpu_loop(n: int = 3_000_000) -> float:
    """Wall time of a fixed single-threaded CPU-bound loop: its loaded / alone ratio is what the
    load costs a program that only computes, on this machine in this minute (with N busy
    processes on C cores a fair scheduler gives each about C / (N + 1) of a core: 1.5x for two
    on two; a virtual machine's cores may share more than that)."""
    t0 = time.perf_counter()
    sum(i * i for i in range(n))
    return time.perf_counter() - t0


def _spin(stop):
    while not stop.is_set():
        sum(i * i for i in range(10_000))


def with_load(n: int, fn, *args):
    if n <= 0:
        return fn(*args)
    stop = mp.Event()
    procs = [mp.Process(target=_spin, args=(stop,), daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    time.sleep(0.5)
    try:
        return fn(*args)
    finally:
        stop.set()
        for p in procs:
            p.join()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=10_000.0)
    ap.add_argument("--load", type=int, default=2, help="busy processes beside the loaded runs")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    rng = np.random.default_rng(2024)
    duration = args.minutes * 60
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "throughput.h5"
        releases = write_run(path, duration, args.rate, rng)
        n = int(duration * args.rate)
        print(f"run: {n} samples ({duration:.0f} s at {args.rate:g} Hz), {releases.size} plucks, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
        env = cli_env(Path(tmp) / "pycache")
        run_cli(path, env)  # warm-up: compiles the bytecode, fills the page cache
        rows = {}
        for label, load in (("alone", 0), (f"{args.load} busy", args.load)):
            best_cli, best_min = math.inf, math.inf
            for _ in range(args.repeat):
                t_cli, result, rss = with_load(load, run_cli, path, env)
                t_min, fits = with_load(load, minimal_pipeline, path, releases)
                best_cli, best_min = min(best_cli, t_cli), min(best_min, t_min)
            rows[label] = (best_cli, best_min, rss, result, fits)
            print(f"{label:>8}: fpse-lab identify {best_cli:.2f} s = {n / best_cli / 1e6:.2f} M samples/s "
                  f"(peak RSS {rss:.0f} MB); minimal pipeline {best_min:.2f} s = {n / best_min / 1e6:.2f} M samples/s; "
                  f"identify / minimal {best_cli / best_min:.2f}")
        (a_cli, a_min, *_), (l_cli, l_min, *_) = rows.values()
        a_loop = min(cpu_loop() for _ in range(3))
        l_loop = min(with_load(args.load, cpu_loop) for _ in range(3))
        print(f"loaded / alone: identify {l_cli / a_cli:.2f}x, minimal pipeline {l_min / a_min:.2f}x, "
              f"a single-threaded CPU loop {l_loop / a_loop:.2f}x (what the load costs a program that only computes)")
        _, _, _, result, fits = rows["alone"]
    ch = result["channels"]["x_p"]
    decays = [s for s in ch["segments"] if s["regime"] == "decay" and s.get("decay")]
    starts = np.array([s["decay"]["release"]["time_s"] for s in decays])
    lag = np.array([np.min(np.abs(starts - r)) for r in releases]) if starts.size else np.full(1, np.inf)
    z = np.array([s["decay"]["zeta"] for s in decays])
    f = np.array([s["decay"]["fn_hz"] for s in decays])
    zm = np.array([v[0] for v in fits])
    print(f"identify: {len(decays)} decays for {releases.size} plucks; release found within "
          f"{np.percentile(lag, 95) * 1e3:.1f} ms (95 %) of the truth; per decay zeta median {np.median(z):.4f} "
          f"(IQR {np.subtract(*np.percentile(z, [75, 25])):.4f}), fn {np.median(f):.4f} Hz; regime {ch['regime']}")
    print(f"minimal:  zeta median {np.median(zm):.4f} (IQR {np.subtract(*np.percentile(zm, [75, 25])):.4f}); "
          f"truth {PISTON[0]}, {PISTON[1]} Hz")
    d = ch["decay"]
    print(f"channel decay: zeta {d['zeta']:.5f} ± {d['zeta_stderr']:.2g}, fn {d['fn_hz']:.5f} ± "
          f"{d['fn_stderr_hz']:.2g} Hz [{d['method']}]")


if __name__ == "__main__":
    main()
