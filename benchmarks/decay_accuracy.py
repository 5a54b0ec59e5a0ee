"""Accuracy of ``identify`` against the Cramer-Rao bound and against its peers, on synthetic plucks.

Every record is what a lab pluck gives: the probe's rest offset (random, 0.5-2 mm), the piston
held at its release position for 0.2-0.4 s (random), then released with a random phase into a
free decay of amplitude 1 mm (zeta, f_n of the cell), sampled at 1 kHz for clip(5 decay times,
2 s, 20 s) after the release. Cell options:

* noise: ``white`` Gaussian; ``ar1`` (AR(1), the first-order low-pass with a 50 Hz corner,
  phi = exp(-2 pi 50 / fs)); ``q16`` (white Gaussian, then quantised by a 16-bit ADC over
  +-10 V with the decay's amplitude 0.2 V: step 1.5e-3 of the amplitude). SNR = A^2 / (2 s^2)
  at the release, s the std of the (Gaussian) noise;
* drift: 0 or a linear drift of 5 % of the amplitude over the record (random sign);
* limit cycle: 0, or a sustained oscillation of 10 % of the amplitude at f_n (the frequency
  of an engine at its onset) with a random phase from the release on: a decay into a limit cycle.

Half the trials carry a ``pluck`` event at the release (the simulated rig writes one), half do
not (the release is then found from the signal). The bound is that of the model that made the
record, on the samples from the release: offset (+ drift) + the mode (+ the limit cycle), with
the noise model of the cell (AR(1): its exact inverse covariance; q16: white with the Gaussian
plus the quantisation variance step^2 / 12).

Estimators, on the same records:

* ``fpse``: ``fl.identify`` on an ``ArrayChannel`` where the branch has it, else
  ``fpse_lab.analysis.identify.identify`` (the same path without the application layer), through
  ``identify_record`` below, never ``analyze_decay``; its channel ``decay``;
* ``lmfit``: a plain lmfit fit of ``c + A exp(-sigma t) cos(omega t + phi)`` from the true
  release (what a scientist gets by eye), started from the FFT peak and the first two peaks,
  lmfit's standard errors (scaled by the reduced chi-square);
* ``oracle``: not a peer but the reference for what the bound promises: the maximum-likelihood
  fit of the model that made the record (offset, the drift and limit cycle where the cell has
  them), from the true release, started at the truth, in the cell's noise model (AR(1): exactly
  whitened with the true coefficient), by scipy's ``least_squares``; its errors from the
  Gauss-Newton covariance scaled by the residual variance. Where even the oracle misses the
  RMSE goal the bound is not attainable there (the estimation is far from linear: a decay over
  in a period or two), and the goal line says so. With a limit cycle, also its likelihood-ratio
  test of the cycle at the cycle's true frequency (``lc_missed``: trials where its p-value is
  not below the regime test's ``LIMIT_CYCLE_ALPHA``): where even it misses the cycle in more
  than 1 % of trials, the regime goal is not attainable at that false-alarm rate, and the goal
  line says so;
* ``n4sid``: nfoursid (N4SID, the subspace method of MATLAB's toolbox) from the true release,
  block-averaged to about 20 samples per period, a constant input for the offset, rank 2 (one
  mode; 4 when the cell has a limit cycle); no standard errors.

Printed per cell: bias (% of the truth), RMSE / sqrt(CRB) and 95 % coverage (|error| <= 1.96
stderr) for zeta and f_n, the largest |error| / stderr, wrong regimes (fpse: the channel's
``regime`` against ``decay`` or ``decay_to_limit_cycle``), failures, and the samples of the
decay identify dropped at its start (median; negative: it included hold samples); the cell's
JSON also holds fpse's RMSE over the trials with and without the pluck event
(``zeta_rmse_crb_event``, ``..._no_event``: what finding the release costs). Then the
goals: RMSE <= 1.2 sqrt(CRB) (40-60 dB) or <= 2 (20 dB), coverage 90-98 %, no error beyond
5 stderr, regimes right in >= 99 %, fpse at least as accurate as each peer.

    python benchmarks/decay_accuracy.py [--trials 100] [--jobs 2] [--quick] [--cells 'zeta=0.31,fn=5.6']
        [--out DIR] [--report] [--json out.json]

Each cell's records come from a seed of the cell itself (the same records whatever else runs).
With ``--out DIR`` every finished cell is written to DIR at once and skipped on the next run:
the full grid (54 000 trials) runs in chunks, e.g. ``nice python benchmarks/decay_accuracy.py
--out grid/ --cells zeta=0.005`` and so on, and ``--out grid/ --report`` prints the table.
"""

from __future__ import annotations

import os

# one BLAS thread per worker process: with several processes, threaded BLAS only contends
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
import zlib  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from fpse_lab.analysis.channel import ArrayChannel  # noqa: E402
from fpse_lab.analysis.crb import cramer_rao_bound  # noqa: E402
from fpse_lab.analysis.decay import DampedSinusoid  # noqa: E402
from fpse_lab.analysis.identify import identify  # noqa: E402
from fpse_lab.analysis.methods import LIMIT_CYCLE_ALPHA  # noqa: E402
from fpse_lab.analysis.modal import ModeEstimate  # noqa: E402
from fpse_lab.analysis.noise import ar1_with_corner, white  # noqa: E402

FS = 1000.0
ZETAS = (0.005, 0.05, 0.21, 0.31, 0.5)
FNS = (1.59, 5.6, 24.0)
SNRS = (20, 40, 60)
NOISES = ("white", "ar1", "q16")
DRIFTS = (0.0, 0.05)
LIMIT_CYCLES = (0.0, 0.1)
AR_CORNER_HZ = 50.0
Q_STEP = 20.0 / 2**16 / 0.2  # 16-bit ADC over +-10 V, amplitude 0.2 V: step in amplitudes
ESTIMATORS = ("fpse", "oracle", "lmfit", "n4sid")
PEERS = ("lmfit", "n4sid")


@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict


def identify_record(channels: dict, events: list) -> dict:
    """THE call of the public identify path: ``fl.identify`` (the application layer over
    ``fpse_lab.analysis.identify.identify``) where the branch has it, else that function itself
    on the same ``ArrayChannel``s (the whole identify path minus file reading)."""
    import fpse_lab as fl

    if "identify" in getattr(fl, "_PUBLIC", {}):
        return fl.identify(channels, events=events).to_dict()
    return identify(channels, events)


def decay_duration(zeta: float, fn: float) -> float:
    return float(np.clip(5.0 / (zeta * 2 * math.pi * fn), 2.0, 20.0))


def make_record(cell: dict, rng) -> dict:
    zeta, fn = cell["zeta"], cell["fn"]
    wn = 2 * math.pi * fn
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    hold = rng.uniform(0.2, 0.4)
    dur = decay_duration(zeta, fn)
    n_hold, n = int(round(hold * FS)), int(round((hold + dur) * FS))
    t = np.arange(n) / FS
    tr = n_hold / FS
    tt = t[n_hold:] - tr
    offset = rng.uniform(0.5, 2.0)
    phase = rng.uniform(-math.pi, math.pi)
    mode = DampedSinusoid(1.0, phase, s, wd)
    x = np.empty(n)
    x[n_hold:] = offset + np.exp(-s * tt) * np.cos(wd * tt - phase)
    lc = None
    if cell["lc"]:
        psi = rng.uniform(-math.pi, math.pi)
        lc = DampedSinusoid(cell["lc"], psi, 0.0, wn)
        x[n_hold:] += cell["lc"] * np.cos(wn * tt - psi)
    x[:n_hold] = x[n_hold]
    drift = cell["drift"] * rng.choice([-1.0, 1.0])
    params = [offset, drift / dur, 1.0, phase, s, wd, lc.amplitude if lc else 0.0,
              lc.phase_rad if lc else 0.0, wn]
    x += drift * (t - tr) / dur
    sigma = 1 / math.sqrt(2) / 10 ** (cell["snr"] / 20)
    if cell["noise"] == "ar1":
        model = ar1_with_corner(sigma, AR_CORNER_HZ, FS)
        phi = float(model.coefficients[0])
        e = model.innovation_std * rng.standard_normal(n)
        e[0] = sigma * rng.standard_normal()
        from scipy.signal import lfilter
        w = lfilter([1.0], [1.0, -phi], e)
    else:
        model, phi = white(sigma), 0.0
        w = sigma * rng.standard_normal(n)
    x = x + w
    if cell["noise"] == "q16":
        x = np.round(x / Q_STEP) * Q_STEP
        model = white(math.sqrt(sigma**2 + Q_STEP**2 / 12))
    bound = cramer_rao_bound(tt, offset, [mode], model.std, baseline_order=1 if drift else 0,
                             sustained=lc, noise=model)[0]
    return {"x": x, "n_hold": n_hold, "release_s": tr, "bound": bound, "truth": (zeta, fn),
            "params": params, "ar_phi": phi}


def run_fpse(rec: dict, with_event: bool) -> dict:
    ch = ArrayChannel("x", "mm", FS, rec["x"])
    events = [Event(rec["release_s"], "pluck", {})] if with_event else []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a raw warning escaping identify is a failure here
        out = identify_record({"x": ch}, events)["channels"]["x"]
    d = out.get("decay")
    if not d:
        return {"failed": out.get("error") or "no decay", "regime": out.get("regime")}
    first = next((s["decay"] for s in out["segments"] if s.get("decay")), d)
    return {"zeta": d["zeta"], "zeta_se": d["zeta_stderr"], "fn": d["fn_hz"], "fn_se": d["fn_stderr_hz"],
            "regime": out["regime"], "event": with_event, "discarded": (first["release"]["time_s"] - rec["release_s"]) * FS,
            "searched": first["release"]["from"].startswith("held model")}


def run_lmfit(rec: dict) -> dict:
    import lmfit
    from scipy.signal import find_peaks

    y = rec["x"][rec["n_hold"]:]
    t = np.arange(y.size) / FS
    c0 = float(np.median(y))
    spec = np.abs(np.fft.rfft(y - y.mean()))
    f = np.fft.rfftfreq(y.size, 1 / FS)
    f0 = float(f[1 + np.argmax(spec[1:])])
    peaks, _ = find_peaks(y - c0, distance=max(1, int(0.7 * FS / f0)))
    if peaks.size >= 2 and y[peaks[1]] - c0 > 0 and y[peaks[0]] - c0 > 0:
        delta = math.log((y[peaks[0]] - c0) / (y[peaks[1]] - c0))
        sigma0 = max(delta, 1e-3) / ((peaks[1] - peaks[0]) / FS)
    else:
        sigma0 = 0.1 * 2 * math.pi * f0
    t1 = peaks[0] / FS if peaks.size else 0.0
    a0 = float(y[peaks[0]] - c0) * math.exp(sigma0 * t1) if peaks.size else float(np.ptp(y) / 2)

    def damped(t, c, amp, sigma, omega, phi):
        return c + amp * np.exp(-sigma * t) * np.cos(omega * t + phi)

    m = lmfit.Model(damped)
    p = m.make_params(c=c0, amp=a0, sigma=sigma0, omega=2 * math.pi * f0, phi=-2 * math.pi * f0 * t1)
    try:
        r = m.fit(y, p, t=t)
    except Exception as exc:  # noqa: BLE001 - a peer failing is a result
        return {"failed": str(exc)}
    if r.covar is None:
        return {"failed": "no covariance"}
    names = list(r.var_names)
    i, j = names.index("sigma"), names.index("omega")
    cov = r.covar[np.ix_([i, j], [i, j])]
    me = ModeEstimate.from_sigma_omega(r.params["sigma"].value, abs(r.params["omega"].value), cov)
    return {"zeta": me.zeta, "zeta_se": me.zeta_stderr, "fn": me.fn_hz, "fn_se": me.fn_stderr_hz}


def run_oracle(rec: dict, cell: dict) -> dict:
    from scipy.optimize import least_squares

    y = rec["x"][rec["n_hold"]:]
    t = np.arange(y.size) / FS
    truth = rec["params"]
    phi = rec["ar_phi"]

    def whitened(r):
        if not phi:
            return r
        return np.concatenate([[r[0] * math.sqrt(1 - phi**2)], r[1:] - phi * r[:-1]])

    def model(p):
        c, d, a, ph, s, wd, b, psi, wl = p
        return c + d * t + a * np.exp(-s * t) * np.cos(wd * t - ph) + b * np.cos(wl * t - psi)

    free = [0, 2, 3, 4, 5] + ([1] if truth[1] else []) + ([6, 7, 8] if truth[6] else [])

    def fitted(params, base):
        """least_squares of ``params`` (indices into the parameter vector) from ``base``, the rest held there."""
        def resid(q):
            p = base.copy()
            p[params] = q
            return whitened(y - model(p))
        return least_squares(resid, base[params], method="lm", x_scale="jac")

    p0 = np.array(truth, dtype=float)
    try:
        r = fitted(free, p0)
    except Exception as exc:  # noqa: BLE001 - a failure is a result
        return {"failed": str(exc)}
    dof = max(y.size - len(free), 1)
    cov = np.linalg.pinv(r.jac.T @ r.jac) * float(r.fun @ r.fun) / dof
    i, j = free.index(4), free.index(5)
    me = ModeEstimate.from_sigma_omega(r.x[i], abs(r.x[j]), cov[np.ix_([i, j], [i, j])])
    out = {"zeta": me.zeta, "zeta_se": me.zeta_stderr, "fn": me.fn_hz, "fn_se": me.fn_stderr_hz}
    if truth[6]:
        # The oracle's likelihood-ratio test of the limit cycle at its true frequency (2 dof: its
        # amplitude and phase), the rest fitted from the truth with and without it: no search for
        # the cycle's frequency, no look-elsewhere factor. At the same false-alarm rate, the test
        # to beat.
        try:
            with_cycle = fitted([q for q in free if q != 8], p0).fun
            without = fitted([q for q in free if q not in (6, 7, 8)], np.where(np.arange(p0.size) == 6, 0.0, p0)).fun
        except Exception:  # noqa: BLE001 - no test then: ``lc_missed`` counts the trial as missed
            return out
        rss = float(with_cycle @ with_cycle)
        stat = (float(without @ without) - rss) / (rss / max(y.size - len(free) + 1, 1))
        out["lc_p"] = math.exp(-max(stat, 0.0) / 2)  # chi-square survival function, 2 dof
    return out


def run_n4sid(rec: dict, cell: dict) -> dict:
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    y = rec["x"][rec["n_hold"]:]
    q = max(1, int(FS / (20 * cell["fn"])))
    y = y[: y.size // q * q].reshape(-1, q).mean(axis=1)
    fs = FS / q
    df = pd.DataFrame({"y": y, "u": np.ones(y.size)})
    try:
        sid = NFourSID(df, output_columns=["y"], input_columns=["u"], num_block_rows=10)
        sid.subspace_identification()
        ss, _ = sid.system_identification(rank=4 if cell["lc"] else 2)
        z = np.linalg.eigvals(ss.a)
    except Exception as exc:  # noqa: BLE001
        return {"failed": str(exc)}
    z = z[z.imag > 1e-9]
    if not z.size:
        return {"failed": "no oscillating pole"}
    s = np.log(z) * fs
    # the mode is the most damped oscillating pole (the other, with a limit cycle, is on the unit circle)
    k = int(np.argmax(-s.real)) if cell["lc"] else int(np.argmin(np.abs(np.log(z) * fs - 2j * math.pi * cell["fn"])))
    wn = abs(s[k])
    return {"zeta": float(-s[k].real / wn), "zeta_se": None, "fn": float(wn / (2 * math.pi)), "fn_se": None}


def run_cell(args) -> dict:
    cell, trials, seed = args
    rng = np.random.default_rng(seed)
    rows = {e: [] for e in ESTIMATORS}
    seconds = {e: 0.0 for e in ESTIMATORS}
    bounds = []
    started = time.perf_counter()
    for k in range(trials):
        rec = make_record(cell, rng)
        bounds.append((rec["bound"].zeta_stderr ** 2, rec["bound"].fn_stderr_hz ** 2))
        for e in ESTIMATORS:
            t0 = time.perf_counter()
            if e == "fpse":
                try:
                    row = run_fpse(rec, with_event=k % 2 == 0)
                except Exception as exc:  # noqa: BLE001 - a crash is counted, not hidden
                    row = {"failed": f"{type(exc).__name__}: {exc}"}
            else:
                row = {"lmfit": run_lmfit, "n4sid": run_n4sid, "oracle": run_oracle}[e](*(
                    (rec,) if e == "lmfit" else (rec, cell)))
            seconds[e] += time.perf_counter() - t0
            rows[e].append({**row, "trial": k})
    crb = np.sqrt(np.mean(bounds, axis=0))
    return {**cell, "trials": trials, "seconds": time.perf_counter() - started,
            "seconds_per_trial": {e: v / max(trials, 1) for e, v in seconds.items()},
            "crb_zeta": float(crb[0]), "crb_fn": float(crb[1]),
            "stats": {e: _stats(rows[e], cell, crb) for e in ESTIMATORS},
            "bad_trials": _bad(rows["fpse"], cell)}


def _bad(rows: list[dict], cell: dict, most: int = 10) -> list[dict]:
    """The fpse trials that failed, gave the wrong regime or lie more than 5 stderr off (at most ``most``)."""
    want = "decay_to_limit_cycle" if cell["lc"] else "decay"
    out = []
    for r in rows:
        z = [abs(r[q] - cell[t]) / r[f"{q}_se"] for q, t in (("zeta", "zeta"), ("fn", "fn"))
             if "failed" not in r and r.get(f"{q}_se")]
        if "failed" in r or r.get("regime") != want or (z and max(z) > 5):
            out.append({k: r.get(k) for k in ("trial", "zeta", "zeta_se", "fn", "fn_se", "regime", "failed", "discarded")})
    return out[:most]


def _stats(rows: list[dict], cell: dict, crb) -> dict:
    truth = {"zeta": cell["zeta"], "fn": cell["fn"]}
    ok = [r for r in rows if "failed" not in r]
    out = {"failed": len(rows) - len(ok), "errors": sorted({r["failed"][:120] for r in rows if "failed" in r})[:3]}
    want = "decay_to_limit_cycle" if cell["lc"] else "decay"
    if rows and "regime" in rows[0] or any("regime" in r for r in rows):
        out["wrong_regime"] = sum(1 for r in rows if r.get("regime") != want)
        out["regimes"] = sorted({str(r.get("regime")) for r in rows if r.get("regime") != want})
    lc_p = [r["lc_p"] for r in ok if "lc_p" in r]
    if lc_p:  # the oracle's test of the cycle at the regime test's false-alarm rate (untested trials: missed)
        out["lc_missed"] = len(rows) - sum(1 for p in lc_p if p < LIMIT_CYCLE_ALPHA)
    disc = [r["discarded"] for r in ok if "discarded" in r]
    out["searched"] = sum(1 for r in ok if r.get("searched"))  # releases searched with the rates (identify)
    out["discarded_median"] = float(np.median(disc)) if disc else None
    out["discarded_max"] = float(np.max(np.abs(disc))) if disc else None
    for q, bound in (("zeta", crb[0]), ("fn", crb[1])):
        v = np.array([r[q] for r in ok], dtype=float)
        if v.size < 2:
            out.update({f"{q}_bias_pct": None, f"{q}_rmse_crb": None, f"{q}_rmse_crb_se": None,
                        f"{q}_coverage": None, f"{q}_max_z": None})
            continue
        err = v - truth[q]
        rmse = math.sqrt(np.mean(err**2))
        rmse_se = float(np.std(err**2)) / (2 * rmse * math.sqrt(err.size)) if rmse > 0 else 0.0
        se = np.array([r[f"{q}_se"] if r[f"{q}_se"] is not None else np.nan for r in ok], dtype=float)
        has_se = np.isfinite(se) & (se > 0)
        z = np.abs(err[has_se]) / se[has_se]
        by_event = {}
        for name, flag in (("event", True), ("no_event", False)):
            sel = np.array([r.get("event") is flag for r in ok])
            if sel.any():
                by_event[f"{q}_rmse_crb_{name}"] = math.sqrt(np.mean(err[sel] ** 2)) / bound
        out.update({
            **by_event,
            f"{q}_bias_pct": 100 * float(np.mean(err)) / truth[q],
            f"{q}_rmse_crb": rmse / bound,
            f"{q}_rmse_crb_se": rmse_se / bound,
            f"{q}_coverage": float(np.mean(z <= 1.96)) if has_se.any() else None,
            f"{q}_max_z": float(np.max(z)) if has_se.any() else None,
        })
    return out


def _fmt(v, spec):
    return f"{'-':>{len(format(0.0, spec))}}" if v is None else format(v, spec)


def cell_key(c: dict) -> str:
    return (f"zeta {c['zeta']:g}, fn {c['fn']:g} Hz, {c['snr']} dB, {c['noise']}, "
            f"drift {c['drift']:g}, lc {c['lc']:g}")


def print_table(cells: list[dict]) -> None:
    head = (f"{'cell':<58}{'est':<7}{'zeta bias%':>11}{'RMSE/CRB':>9}{'cov':>6}   {'fn bias%':>10}"
            f"{'RMSE/CRB':>9}{'cov':>6}{'max z':>7}{'fail':>5}{'regime':>7}{'drop':>6}")
    print(head)
    print("-" * len(head))
    for c in cells:
        for e in ESTIMATORS:
            if e not in c["stats"]:
                continue
            s = c["stats"][e]
            print(f"{cell_key(c) if e == 'fpse' else '':<58}{e:<7}{_fmt(s['zeta_bias_pct'], '11.3f')}"
                  f"{_fmt(s['zeta_rmse_crb'], '9.2f')}{_fmt(s['zeta_coverage'], '6.2f')}   "
                  f"{_fmt(s['fn_bias_pct'], '10.4f')}{_fmt(s['fn_rmse_crb'], '9.2f')}{_fmt(s['fn_coverage'], '6.2f')}"
                  f"{_fmt(max(filter(None, [s['zeta_max_z'], s['fn_max_z']]), default=None), '7.1f')}"
                  f"{s['failed']:>5d}{s.get('wrong_regime', 0) if e == 'fpse' else '':>7}"
                  f"{_fmt(s['discarded_median'], '6.0f') if e == 'fpse' else '':>6}")


def goals(cells: list[dict]) -> list[str]:
    """The misses: a goal is MISSED when the estimate is worse than it by more than two Monte
    Carlo standard errors (RMSE) or outside the binomial 95 % band of the coverage goal."""
    lines = []
    for c in cells:
        key = cell_key(c)
        s = c["stats"]["fpse"]
        n = c["trials"] - s["failed"]
        if s["failed"]:
            lines.append(f"MISSED failed in {s['failed']} trial(s) ({'; '.join(s['errors'])}): {key}")
        limit = 2.0 if c["snr"] <= 20 else 1.2
        for q in ("zeta", "fn"):
            r, se = s[f"{q}_rmse_crb"], s[f"{q}_rmse_crb_se"]
            if r is not None and r - 2 * se > limit:
                o = c["stats"].get("oracle", {})
                orr, ose = o.get(f"{q}_rmse_crb"), o.get(f"{q}_rmse_crb_se")
                note = ""
                if orr is not None:
                    note = (f" (the oracle {orr:.2f}: the bound is not attained there)" if orr - 2 * ose > limit
                            else f" (the oracle {orr:.2f})")
                lines.append(f"MISSED {q} RMSE {r:.2f} ± {se:.2f} x sqrt(CRB) > {limit}{note}: {key}")
            cov = s[f"{q}_coverage"]
            if cov is not None and n:
                band = 1.96 * math.sqrt(0.95 * 0.05 / n)
                if cov < 0.90 - band or cov > 0.98 + band:
                    lines.append(f"MISSED {q} coverage {cov:.2f} outside 90-98 % (+- {band:.2f} sampling): {key}")
            mz = s[f"{q}_max_z"]
            if mz is not None and mz > 5:
                lines.append(f"MISSED {q} an answer {mz:.1f} stderr off: {key}")
            for peer in PEERS:
                if peer not in c["stats"]:
                    continue
                p = c["stats"][peer]
                pr, pse = p[f"{q}_rmse_crb"], p[f"{q}_rmse_crb_se"]
                if r is not None and pr is not None and r - 2 * se > pr + 2 * pse:
                    lines.append(f"BEHIND {q} RMSE {r:.2f} x CRB, {peer} {pr:.2f}: {key}")
        if s.get("wrong_regime", 0) > 0.01 * c["trials"]:
            missed = c["stats"].get("oracle", {}).get("lc_missed")
            note = ""
            if missed is not None:
                note = (f" (the oracle's test misses the cycle in {missed}: not attainable at the regime's "
                        f"false-alarm rate)" if missed > 0.01 * c["trials"] else f" (the oracle's test misses {missed})")
            lines.append(f"MISSED wrong regime in {s['wrong_regime']} of {c['trials']} ({', '.join(s['regimes'])})"
                         f"{note}: {key}")
    return lines


def grid(quick: bool, only: str | None) -> list[dict]:
    if quick:
        combos = itertools.product((0.05, 0.31), (5.6,), (20, 40), NOISES, DRIFTS, LIMIT_CYCLES)
    else:
        combos = itertools.product(ZETAS, FNS, SNRS, NOISES, DRIFTS, LIMIT_CYCLES)
    cells = [dict(zeta=z, fn=f, snr=s, noise=n, drift=d, lc=lc) for z, f, s, n, d, lc in combos]
    if only:
        for cond in only.split(","):
            k, v = cond.split("=")
            cells = [c for c in cells if str(c[k]) == v or (not isinstance(c[k], str) and float(v) == c[k])]
    return cells


def cell_seed(cell: dict) -> int:
    """A seed of the cell itself, so that a cell's records do not depend on which others run."""
    return zlib.crc32(cell_key(cell).encode())


def cell_file(out: Path, cell: dict) -> Path:
    safe = "".join(ch if ch.isalnum() or ch in ".-" else "_" for ch in cell_key(cell))
    return out / f"{safe}.json"


def run_and_store(args) -> dict:
    cell, trials, out = args
    result = run_cell((cell, trials, cell_seed(cell)))
    if out is not None:
        path = cell_file(out, cell)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(result))
        tmp.replace(path)  # a cell is either there whole or not at all: the run resumes
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="zeta 0.05 and 0.31, 5.6 Hz, 20 and 40 dB only")
    ap.add_argument("--cells", help="only cells matching e.g. 'zeta=0.31,fn=5.6,noise=ar1'")
    ap.add_argument("--json", help="also write the numbers to this file")
    ap.add_argument("--out", type=Path, help="one JSON file per cell in this folder; cells already there are "
                                            "not run again (a long grid resumes where it stopped)")
    ap.add_argument("--report", action="store_true", help="only print the table of the cells in --out")
    ap.add_argument("--no-peers", action="store_true", help="fpse-lab and the oracle only (no lmfit, N4SID)")
    args = ap.parse_args()
    if args.no_peers:
        global ESTIMATORS
        ESTIMATORS = ("fpse", "oracle")
    cells = grid(args.quick, args.cells)
    started = time.perf_counter()
    results, todo = [], cells
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        done = {c_key: json.loads(p.read_text()) for p in args.out.glob("*.json")
                for c_key in [p.stem]}
        results = [done[cell_file(args.out, c).stem] for c in cells if cell_file(args.out, c).stem in done]
        todo = [] if args.report else [c for c in cells if cell_file(args.out, c).stem not in done]
    if todo:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            results += list(pool.map(run_and_store, [(c, args.trials, args.out) for c in todo]))
    order = {cell_key(c): i for i, c in enumerate(cells)}
    results.sort(key=lambda r: order.get(cell_key(r), 0))
    print_table(results)
    misses = goals(results)
    print()
    trials = sorted({r["trials"] for r in results})
    print(f"{len(results)} cells x {'/'.join(map(str, trials))} trials; {len(todo)} run now in "
          f"{time.perf_counter() - started:.0f} s")
    print("all goals met" if not misses else f"{len(misses)} goal line(s) not met:")
    for line in misses:
        print(line)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cells": results, "misses": misses}, f, indent=1)


if __name__ == "__main__":
    main()
