"""System identification of a run: every free decay of every displacement channel.

``identify(channels, events, source)`` returns a plain-JSON dict (no NaN: None where a value
is undefined). It never raises for what is in the data: a channel that cannot be identified
(too short, flat, all NaN, no decay found) gets ``{"error": "channel 'x': <why>", ...}`` and the
others their results; no Python warning escapes (they are the ``warnings`` of their channel).
Per channel:

1. segmentation (segment.py) on a chunked envelope: decays, limit cycles, growing
   oscillations; NaN holes of at most BRIDGE_MAX samples are bridged by interpolation and
   reported, longer ones end a segment (each part is identified on its own);
2. every decay starts at its release (``_release``): the change point between the hold (or
   nothing) and the decay's model extrapolated back from after the release, in the pluck
   event's window if the signal agrees with it, so the first swing belongs to the decay;
   where the decay from there is refused, least squares cannot be chosen, or its first swing
   is left out (a heavy decay at low SNR, over before a model can be fitted after the release
   for sure), the release where the held model of one mode fits with its rates profiled too
   (``_searched``);
3. the decay record (block-averaged, which leaves frequency and damping unchanged) gets its
   model (``methods.decay_model``: drift, limit cycle, modes and noise colour chosen by score
   and Wald tests) and ``analyze_decay`` (methods.py) the method and its reason; the other
   methods run on the channel's best-determined decay; a decay that settles into a
   significant limit cycle becomes a ``decay`` row and a ``limit_cycle`` row;
4. the channel's ``decay`` is the inverse-variance weighted mean of the segments' chosen
   estimates when they agree (chi-square test), otherwise the best-determined segment; its
   ``regime`` names the transition (``decay_to_limit_cycle``, ``growth_to_limit_cycle``, ...).

Displacement channels are those whose units are a length (m, mm, um, µm, in, mil); if no
channel has such units, every channel is analysed.

Methods (names as in the result, see methods.py): ``least_squares``, ``log_decrement``,
``hilbert``, ``half_power``, ``matrix_pencil``.
"""

from __future__ import annotations

import math
import unicodedata
import warnings
from dataclasses import replace
from typing import Iterable, Mapping

import numpy as np

from fpse_lab import __version__
from fpse_lab.analysis.channel import Channel
from fpse_lab.analysis.dsp import chi2_sf, detrended, median, robust_std, runs
from fpse_lab.analysis.decay import fit_damped_sinusoids
from fpse_lab.analysis.hold import held_release, release_search
from fpse_lab.analysis.methods import (
    METHODS, SAMPLES_PER_PERIOD, DecayAnalysis, analyze_decay, averaging_block, decay_model,
    limit_cycle_significant, limit_cycle_test, refit_model, unaveraged_beta, with_secondary,
)
from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.modal import finite_or_none as _f
from fpse_lab.analysis.segment import (
    BRIDGE_MAX, ON, Segment, block_gain, block_means, find_segments, read_block_means, release_changepoint,
    release_index,
)
from fpse_lab.analysis.spectrum import loud_part, noise_std, spectral_peak
from fpse_lab.analysis.threads import small_blas

LENGTH_UNITS = {"m", "mm", "um", "µm", "μm", "in", "mil"}
MAX_WINDOW_PERIODS = 50  # of a limit cycle or growth, read for its amplitude and frequency
ENVELOPE_BAND_HZ = (0.3, 150.0)  # frequencies the segmentation looks for
MIN_SAMPLES = 16
MAX_DECAY_TIME_CONSTANTS = 10  # of the envelope: how long a decay record is read at most ...
MAX_DECAY_PERIODS = 60  # ... or this many periods, whichever is longer
RELEASE_PASSES = 3
RELEASE_TOLERANCE = 0.01  # of a period: where the release stops being looked for again
HOLD_PASSES = 10  # of the held model: a release far off moves a few samples a pass (the rates refitted between)
HOLD_REACH = 0.5  # of a period: how far the held model may move the change point's release
HOLD_WINDOW = 3.0  # periods after the release the held model is fitted on
HOLD_HEAD = 16  # samples a hold lasts at least (``_hold_end``)
PROMINENCE = 20.0  # noise powers a spectral peak stands above its bin (white noise: probability e^-20 a bin)
HOLD_GAIN = 3.84  # the held model's likelihood ratio for a move: its 5 % point for one parameter
HOLD_NOISE = 1.5  # of the innovations' std: how much worse the model from a moved release may fit (``_as_good``)
MOVING_BEFORE = 1.25  # spread before a release over that after it that means a swing was left out
SEARCH_GAIN = 10.83  # the searched release's likelihood ratio over the change point's: its 0.1 % point, one dof
HELD_EARLIER = 0.125  # of a period: the held model's best release that far before the one found


class TooShort(NotIdentifiable):
    """Less than one period of the oscillation in a segment."""


def is_length_unit(units: str) -> bool:
    return unicodedata.normalize("NFC", (units or "").strip()) in LENGTH_UNITS


def displacement_channels(channels: Mapping[str, Channel]) -> dict[str, Channel]:
    """The channels with length units, or all of them if none has."""
    chosen = {k: c for k, c in channels.items() if is_length_unit(c.units)}
    return chosen or dict(channels)


# --------------------------------------------------------------------------- JSON shaping

def decay_dict(a: DecayAnalysis, t0_s: float) -> dict:
    """The result of one decay record as plain JSON; times are channel times (t0_s = start)."""
    methods = {name: _method_dict(a, name, t0_s) for name in METHODS}
    fit = a.raw_fit
    amp = fit.amplitude(a.primary)[0] if fit else None
    out = {
        **a.chosen.as_dict(),
        "method": a.method,
        "reason": a.reason,
        "methods": methods,
        "start_s": _f(t0_s),
        "duration_s": _f(a.n_samples / a.sample_rate_hz),
        "sample_rate_hz": _f(a.sample_rate_hz),
        "noise_std": _f(a.noise.std),
        "noise": a.noise.as_dict(),
        "snr_db": _f(20 * math.log10(amp / (math.sqrt(2) * a.noise.std))) if amp and a.noise.std > 0 else None,
        "model": fit.structure.describe() if fit else None,
        "baseline": _baseline_dict(a) if fit else None,
        "limit_cycle": {**_limit_cycle_dict(a), "significant": limit_cycle_significant(a)}
        if fit and fit.structure.sustained else None,
        "peak_region_hz": [_f(v) for v in a.peak_region_hz],
        "models_tried": [{"model": c["structure"], "noise": c["noise"], "bic": _f(c["bic"])} for c in a.candidates],
        "tests": [test.as_dict() for test in a.tests],
        "warnings": list(a.warnings) + (
            [f"a sustained oscillation of {out_lc['amplitude']:.3g} ± {out_lc['amplitude_stderr']:.2g} at "
             f"{out_lc['frequency_hz']:.4g} Hz is in the model but too weak to call a limit cycle "
             f"(p = {_lc_p(a):.2g}); the decay's errors include it"]
            if (out_lc := (_limit_cycle_dict(a) if fit and fit.structure.sustained else None))
            and not limit_cycle_significant(a) else []),
    }
    return out


def _lc_p(a: DecayAnalysis) -> float:
    test = limit_cycle_test(a)
    return test.p_value if test is not None else math.nan


def _baseline_dict(a: DecayAnalysis) -> dict:
    fit = a.fit
    t = np.array([0.0, (a.n_samples - 1) / a.sample_rate_hz])
    b = fit.baseline(t)
    order = fit.structure.baseline_order
    return {"order": order, "offset": _f(b[0]), "change": _f(b[1] - b[0]),
            "drift_per_s": _f((b[1] - b[0]) / t[1]) if t[1] > 0 else None,
            "chosen_by": "BIC"}


def _limit_cycle_dict(a: DecayAnalysis) -> dict:
    fit = a.raw_fit
    amp, amp_se, phase = fit.amplitude(fit.structure.n_modes)
    w, w_se = fit.omega_lc()
    return {"amplitude": _f(amp), "amplitude_stderr": _f(amp_se), "frequency_hz": _f(w / (2 * math.pi)),
            "frequency_stderr_hz": _f(w_se / (2 * math.pi)), "phase_rad": _f(phase)}


def _method_dict(a: DecayAnalysis, name: str, t0_s: float) -> dict:
    mode = a.mode(name)
    if mode is None:
        return {"error": a.errors.get(name, "not run")}
    out = mode.as_dict()
    if name == "least_squares":
        f = a.raw_fit
        st = f.structure
        base = f.baseline(np.zeros(1))[0]
        off_se = math.sqrt(max(f.cov[0, 0], 0.0)) if st.baseline_order == 0 else None
        resid = float(np.sqrt(np.mean(f.residual**2)))
        modes = []
        for i in range(st.n_modes):
            amp, se, phase = f.amplitude(i)
            m = f.mode(i)
            modes.append({**m.as_dict(), "amplitude": _f(amp), "amplitude_stderr": _f(se), "phase_rad": _f(phase),
                          "sigma_per_s": _f(f.theta[2 * i]), "omega_rad_s": _f(f.theta[2 * i + 1])})
        out.update(
            offset=_f(base), offset_stderr=_f(off_se), residual_std=_f(resid),
            n_modes=st.n_modes, t0_s=_f(t0_s), nfev=f.nfev, model=st.describe(),
            covariance=f.covariance_kind, whitened_residual_ljung_box_p=_f(f.whitened_ljung_box_p),
            modes=modes,
        )
    elif name == "log_decrement":
        ld = a.log_decrement
        out.update(
            decrement=_f(ld.decrement), decrement_stderr=_f(ld.decrement_stderr),
            n_pairs_used=int(ld.used.sum()), n_extrema=int(ld.extrema_t_s.size),
            chi2_dof=_f(ld.chi2_dof), intercept=_f(ld.intercept),
            pairs={"t_s": [_f(t0_s + v) for v in ld.pair_t_s.tolist()], "height": [_f(v) for v in ld.pair_height.tolist()],
                   "used": ld.used.tolist()},
        )
    elif name == "hilbert":
        bb = a.backbone
        out.update(usable_s=_f(bb.usable_s), backbone={
            k: [_f(v) for v in getattr(bb, k)]
            for k in ("amplitude", "fn_hz", "fn_stderr_hz", "zeta", "zeta_stderr")
        })
    elif name == "half_power":
        hp = a.half_power
        out.update(f1_hz=_f(hp.f1_hz), f2_hz=_f(hp.f2_hz), peak_hz=_f(hp.peak_hz))
    elif name == "matrix_pencil":
        p = a.pencil
        out.update(order=p.order, offset=_f(p.offset), stderr="cramer_rao_bound_at_estimate",
                   modes=[{**m.mode.as_dict(), "amplitude": _f(m.amplitude)} for m in p.modes])
    return out


def spectrum_dict(a: DecayAnalysis, segment: int) -> dict:
    hp = a.half_power
    return {
        "peak_hz": _f(a.peak.freq_hz),
        "peak_stderr_hz": _f(a.peak.stderr_hz),
        "resolution_hz": _f(a.peak.resolution_hz),
        "window": "rectangular",
        "peak_region_hz": [_f(v) for v in a.peak_region_hz],
        "half_power_zeta": _f(hp.mode.zeta) if hp else None,
        "half_power_zeta_stderr": _f(hp.mode.zeta_stderr) if hp else None,
        "modes": [{**m.mode.as_dict(), "amplitude": _f(m.amplitude)} for m in a.pencil.modes] if a.pencil else [],
        "segment": segment,
    }


CORE = ("zeta", "fn_hz", "fd_hz")


def combine(decays: list[dict]) -> dict:
    """One decay from several: weighted mean if they agree, else the best-determined one. Only
    the decays that least squares identified count when there are any (a fallback method's
    error leaves out its bias: one such decay, found in the noise, must not outweigh them)."""
    fitted = [d for d in decays if d.get("method") in ("least_squares", "combined")]
    if fitted:
        decays = fitted
    if len(decays) == 1:
        return {**decays[0], "n_decays": 1}
    best = min(decays, key=lambda d: d["zeta_stderr"] / abs(d["zeta"]))
    stats = {k: _weighted_mean([(d[k], d[_stderr_key(k)]) for d in decays]) for k in CORE}
    disagree = [k for k in ("zeta", "fn_hz") if stats[k][3] < 1e-3]
    if disagree:
        k = disagree[0]
        reason = (f"the {len(decays)} decays disagree ({k} chi2/dof = {stats[k][2]:.1f}; damping depends "
                  f"on amplitude or conditions changed between plucks); this is the best-determined "
                  f"decay (segment {best['segment']}). Its method: {best['reason']}")
        return {**best, "reason": reason, "n_decays": len(decays), "combined": False}
    out = dict(best)
    for k in CORE:
        mean, se, _, _ = stats[k]
        out[k] = _f(mean)
        out[_stderr_key(k)] = _f(se)
    methods = {}
    for name in METHODS:
        valid = [d["methods"][name] for d in decays if d["methods"][name].get("zeta_stderr")]
        if not valid:
            methods[name] = {"error": "no segment gave this method"}
            continue
        m = {}
        for k in CORE:
            mean, se, _, _ = _weighted_mean([(v[k], v[_stderr_key(k)]) for v in valid])
            m[k], m[_stderr_key(k)] = _f(mean), _f(se)
        m["n_decays"] = len(valid)
        methods[name] = m
    chosen = {d["method"] for d in decays}
    out.update(
        method=best["method"] if len(chosen) == 1 else "combined",
        methods=methods,
        reason=(f"weighted mean of {len(decays)} decays that agree (zeta chi2/dof = {stats['zeta'][2]:.2f}); "
                f"per decay: {best['reason']}"),
        n_decays=len(decays),
        combined=True,
    )
    return out


def _stderr_key(k: str) -> str:
    return "zeta_stderr" if k == "zeta" else k.replace("_hz", "_stderr_hz")


def _weighted_mean(pairs) -> tuple[float, float, float, float]:
    """Mean, stderr (scaled by sqrt(chi2/dof) when above 1), chi2/dof and p-value."""
    v = np.array([p[0] for p in pairs], dtype=float)
    se = np.array([p[1] for p in pairs], dtype=float)
    w = 1 / se**2
    mean = float(np.sum(w * v) / np.sum(w))
    chi2 = float(np.sum(w * (v - mean) ** 2))
    dof = v.size - 1
    if dof == 0:
        return mean, float(se[0]), math.nan, 1.0
    se_mean = math.sqrt(1 / np.sum(w)) * max(1.0, math.sqrt(chi2 / dof))
    return mean, se_mean, chi2 / dof, chi2_sf(chi2, dof)


# --------------------------------------------------------------------------- channels

def identify(channels: Mapping[str, Channel], events: Iterable = (), source: str = "",
             *, max_modes: int = 3) -> dict:
    """Identify every displacement channel (see module docstring); the ``--json`` contract.

    Parameters
    ----------
    channels : mapping of name to Channel
        The channels of a run or a CSV file (analysis.channel.Channel protocol).
    events : iterable
        Objects with ``time_s``, ``kind`` and ``detail``; those of kind "pluck" mark releases.
    source : str
        Where the channels came from (kept in the result).
    max_modes : int
        Most damped modes in one decay's model.

    Returns
    -------
    dict
        ``{"source", "software_version", "channels": {name: {...}}}``, plain JSON. A channel
        that cannot be identified has an ``"error"`` (one line naming the channel).

    Examples
    --------
    >>> import numpy as np
    >>> from fpse_lab.analysis.channel import ArrayChannel
    >>> t = np.arange(4000) / 1000.0
    >>> x = 1.0 + np.exp(-1.76 * t) * np.cos(35.1 * t) + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    >>> r = identify({"x_p": ArrayChannel("x_p", "mm", 1000.0, x)})
    >>> round(r["channels"]["x_p"]["decay"]["zeta"], 2)
    0.05
    """
    events = list(events)
    out = {}
    for name, ch in displacement_channels(channels).items():
        with warnings.catch_warnings(record=True) as caught, small_blas():
            warnings.simplefilter("always")
            try:
                res = _identify_channel(name, ch, events, max_modes)
            except ChannelError as exc:
                res = _error_entry(ch, str(exc))
            except (NotIdentifiable, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                res = _error_entry(ch, f"channel '{name}': could not be identified ({exc})")
            except Exception as exc:  # noqa: BLE001 - a bug must not sink the other channels either
                res = _error_entry(ch, f"channel '{name}': internal error in identify "
                                       f"({type(exc).__name__}: {exc}); please report it")
        res["warnings"] = res.get("warnings", []) + [f"channel '{name}': {w.message}" for w in caught]
        out[name] = res
    return {"source": source, "software_version": __version__, "channels": out}


class ChannelError(Exception):
    """A channel that cannot be identified; the message names it."""


def _error_entry(ch: Channel, message: str) -> dict:
    n = len(ch)
    fs = float(ch.sample_rate_hz)
    return {"error": message, "units": ch.units, "sample_rate_hz": fs, "n_samples": int(n),
            "duration_s": n / fs if fs > 0 else None, "noise_std": None, "nan_samples": None,
            "regime": "none", "decay": None, "oscillation": None, "spectrum": None, "segments": [],
            "warnings": []}


def _identify_channel(name: str, ch: Channel, events: list, max_modes: int) -> dict:
    n = len(ch)
    fs = float(ch.sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise ChannelError(f"channel '{name}': sample rate {fs!r} Hz is not a positive number")
    if n < MIN_SAMPLES:
        raise ChannelError(f"channel '{name}': {n} samples are too few to identify anything (need {MIN_SAMPLES})")
    try:
        env, segments = find_segments(ch, events, band_hz=ENVELOPE_BAND_HZ)
    except NotIdentifiable as exc:
        raise ChannelError(f"channel '{name}': {exc}") from None
    if env.n_nan == n:
        raise ChannelError(f"channel '{name}': all {n} samples are NaN")
    if env.maximum == env.minimum:
        raise ChannelError(f"channel '{name}': the signal is flat (every sample is {env.minimum:g} {ch.units})")
    channel_warnings = []
    long_nan = env.n_nan - env.bridged_samples
    if env.bridged_holes:
        channel_warnings.append(
            f"channel '{name}': {env.bridged_holes} short NaN hole(s) ({env.bridged_samples} samples, at most "
            f"{BRIDGE_MAX} each) bridged by linear interpolation")
    if long_nan:
        channel_warnings.append(
            f"channel '{name}': {long_nan} NaN samples in {env.n_holes - env.bridged_holes} longer hole(s); "
            f"the record is split there and each part identified on its own")
    if not segments:
        active = env.amplitude[env.valid]
        if active.size and active.max() > ON * env.floor:
            raise ChannelError(f"channel '{name}': the record ({n / fs:.3g} s) is too short for one period "
                               f"of its oscillation")
        # A quiet channel is not a failure (a scope's spare input, a run before the pluck): regime "none".
        channel_warnings.append(f"channel '{name}': no oscillation above the noise floor "
                                f"({env.noise_std:.3g} {ch.units} rms)")
    rows, decays, analyses, errors = [], [], [], []
    previous = None  # the last decay's model: the first model of the next (plucks of one rig repeat)
    segments, k = list(segments), 0
    while k < len(segments):
        seg = segments[k]
        k += 1
        row = _segment_row(seg, fs, ch.t0_s)
        extra = []
        try:
            if seg.regime == "decay":
                parts = _analyze_decay_segment(ch, seg, env.noise_std, events, max_modes, previous)
                a, t0, release = _best_part(parts)
                n_rec = _recovery(segments[k:], seg.stop, a, ch, events)
                if n_rec:  # the limit cycle coming back after the decay cancelled it: the decay's record
                    seg = replace(seg, stop=segments[k + n_rec - 1].stop)
                    k += n_rec
                    row = _segment_row(seg, fs, ch.t0_s)
                    parts = _analyze_decay_segment(ch, seg, env.noise_std, events, max_modes, a.fit)
                    a, t0, release = _best_part(parts)
                row["decay"] = decay_dict(a, t0)
                row["decay"]["release"] = release
                if release["time_s"] is not None and release["time_s"] < row["start_s"]:
                    row["start_s"], row["start_index"] = release["time_s"], release["index"]
                row["clean_parts"] = len(parts)
                decays.append(row)
                analyses.append((row, a, t0))
                previous = a.fit or previous
                extra = _limit_cycle_row(ch, seg, a, t0, row)
            else:
                row.update(_oscillation(ch, seg))
        except NotIdentifiable as exc:
            row["error"] = str(exc)
            errors.append(str(exc))
        rows.append(row)
        rows += extra
    if analyses:  # every method on the best-determined decay (the others' least squares held)
        i_best = min(range(len(analyses)), key=lambda i: analyses[i][1].chosen.zeta_stderr / abs(analyses[i][1].chosen.zeta))
        row, a, t0 = analyses[i_best]
        full = with_secondary(a)
        if full is not a:
            row["decay"] = {**decay_dict(full, t0), "release": row["decay"]["release"]}
            analyses[i_best] = (row, full, t0)
    rows = _drop_pluck_rises(rows)
    for i, r in enumerate(rows):
        r["index"] = i
        if r.get("decay"):
            r["decay"]["segment"] = i
            channel_warnings += [f"channel '{name}' segment {i}: {w}" for w in r["decay"]["warnings"]]
    if segments and len(errors) == len(segments):
        raise ChannelError(f"channel '{name}': no segment could be identified ({errors[0]})")
    decay = combine([r["decay"] for r in decays]) if decays else None
    if analyses:
        best = analyses[i_best]
        spectrum = spectrum_dict(best[1], best[0]["index"])
        noise = best[1].noise.as_dict()
    else:
        spectrum = _oscillation_spectrum(rows)
        noise = None
    return {
        "units": ch.units,
        "sample_rate_hz": fs,
        "n_samples": int(n),
        "duration_s": n / fs,
        "noise_std": _f(env.noise_std),
        "noise": noise,
        "nan_samples": int(env.n_nan),
        "bridged_holes": int(env.bridged_holes),
        "bridged_samples": int(env.bridged_samples),
        "regime": _regime(rows),
        "decay": decay,
        "oscillation": _main_oscillation(rows),
        "spectrum": spectrum,
        "segments": rows,
        "warnings": channel_warnings,
    }


def _best_part(parts: list) -> tuple:
    """Of a decay's parts (analysis, t0, release), the best-determined (smallest relative error of zeta)."""
    return min(parts, key=lambda p: p[0].chosen.zeta_stderr / abs(p[0].chosen.zeta))


def _recovery(following: list[Segment], after: int, a: DecayAnalysis, ch: Channel, events: list) -> int:
    """How many of the segments ``following`` a decay are its limit cycle coming back: a decay
    that cancels a limit cycle of its frequency (|u e^(-s t) + c| with u and c in opposite
    phase) dips to the noise and recovers at the decay's rate, so the segmentation ends the
    decay at the dip and calls the rest a growth. Those are the growing and limit-cycle pieces
    that come before any other decay or pluck event (after raw sample ``after``, the
    decay's end) and oscillate at the decay's significant
    limit cycle (``_same_cycle``); the decay's record is all of them (the cycle after the dip
    is most of what determines the cycle, and through it the decay)."""
    fit = a.raw_fit
    if fit is None or not fit.structure.sustained or not limit_cycle_significant(a):
        return 0
    lc = _limit_cycle_dict(a)
    n = 0
    for seg in following:
        if (seg.regime not in ("growing", "limit_cycle") or _pluck_near(events, ch, after, seg.stop) is not None
                or not _same_cycle(lc["frequency_hz"], lc["amplitude"], seg.frequency_hz, seg.amplitude)):
            break
        n += 1
    return n


def _same_cycle(f0: float, a0: float, f1: float, a1: float) -> bool:
    """Whether an oscillation at ``f1`` of amplitude ``a1`` is the limit cycle of frequency ``f0``
    and amplitude ``a0`` coming back (within 3 % of its frequency, at most 1.5 x its amplitude)."""
    return abs(f1 - f0) <= 0.03 * f0 and a1 <= 1.5 * a0


def _drop_pluck_rises(rows: list[dict]) -> list[dict]:
    """A ``growing`` row that a decay's release falls inside is the hand moving the piston,
    not self-excitation: it is cut at the release, and dropped if less than three periods of
    it remain."""
    out = []
    for i, r in enumerate(rows):
        nxt = rows[i + 1] if i + 1 < len(rows) else None
        rel = (nxt or {}).get("decay") and nxt["decay"].get("release", {}).get("time_s")
        if r["regime"] == "growing" and rel is not None and rel < r["stop_s"]:
            f = r.get("frequency_hz") or r.get("envelope_frequency_hz") or 0.0
            if (rel - r["start_s"]) * f < 3:
                continue
            r = {**r, "stop_s": float(rel)}
        out.append(r)
    return out


def _segment_row(seg: Segment, fs: float, t0: float) -> dict:
    return {
        "index": 0,
        "regime": seg.regime,
        "start_s": float(t0 + seg.start / fs),
        "stop_s": float(t0 + seg.stop / fs),
        "start_index": int(seg.start),
        "stop_index": int(seg.stop),
        "onset": seg.onset,
        "envelope_amplitude": _f(seg.amplitude),
        "envelope_rate_per_s": _f(seg.rate_per_s),
        "envelope_frequency_hz": _f(seg.frequency_hz),
        "decay": None,
    }


def _read_segment(ch: Channel, start: int, stop: int, f_hint_hz: float, skip: int = 0,
                  noise: float = 0.0) -> tuple[np.ndarray, int, float]:
    """Samples [start, stop), block-averaged to >= 20 samples per period of the top of the
    envelope band, and the dominant frequency: the spectral peak of the clean samples after the
    first ``skip`` (a hold before a release is a step that would pull the peak down), or the
    envelope's ``f_hint_hz`` if that is higher. Where the samples start on a hold that ends
    before ``skip`` (the envelope's segment may start after the first swing of a heavily damped
    decay, whose frequency it then misses), also the peak after the hold, if it is
    ``_prominent`` and higher (``noise``: the raw samples' white-noise std). Returns (y, block,
    frequency)."""
    fs = float(ch.sample_rate_hz)
    q = max(1, int(fs // (20 * ENVELOPE_BAND_HZ[1])))
    y = read_block_means(ch, start, stop, q)
    starts = [skip // q]
    head = y[:starts[0]]
    moved = None
    if noise > 0 and head.size > 2 * HOLD_HEAD and not np.isnan(head).any():
        # the hold's own spread where the noise is coloured (a white-noise std reads it low)
        moved = _hold_end(y, 0, starts[0], HOLD_HEAD, max(noise / math.sqrt(q), robust_std(head)))
    if moved is not None:
        starts.append(moved)
    f = f_hint_hz
    # the peak on block means at 8 per period of 25 Hz or of four times the hint (a heavily damped
    # decay's envelope is mostly its hold's step, and its frequency low)
    k = max(1, int(fs / q // (8 * max(25.0, 4 * f_hint_hz))))
    for i in starts:
        rest = y[i:]
        clean = rest[~np.isnan(rest)]
        if clean.size < 16 * k:
            continue
        means = detrended(block_means(clean, k))
        x = loud_part(means, 16)
        try:
            peak = spectral_peak(x, fs / q / k, 1.0, min_hz=max(ENVELOPE_BAND_HZ[0], fs / q / x.size / k * 2),
                                 stderr=False)
        except NotIdentifiable:
            continue
        if i == starts[0] or _prominent(x, peak, means):  # from the hold's end, no peak the noise could make
            f = max(f, peak.freq_hz)
    return y, q, f


def _pluck_near(events: list, ch: Channel, lo: int, hi: int) -> int | None:
    """Raw index of the pluck event in [lo, hi), the latest one if several."""
    fs = float(ch.sample_rate_hz)
    idx = [int(round((e.time_s - ch.t0_s) * fs)) for e in events if getattr(e, "kind", None) == "pluck"]
    idx = [i for i in idx if lo <= i < hi]
    return max(idx) if idx else None


def _analyze_decay_segment(ch: Channel, seg: Segment, noise_raw: float, events: list, max_modes: int,
                           previous=None):
    """Find the release of one decay segment, split the decay from there at long NaN holes and
    analyse every clean part of at least one period. The segment is read once, in blocks of a
    few raw samples (``_read_segment``), at most MAX_DECAY_TIME_CONSTANTS envelope time
    constants or MAX_DECAY_PERIODS periods after its start, whichever is longer (a limit cycle
    that follows needs no more to be measured). Returns [(DecayAnalysis, t0_s, release dict),
    ...] with t0_s the channel time of the analysed record's first sample."""
    fs = float(ch.sample_rate_hz)
    period_raw = fs / seg.frequency_hz
    lead = int(min(seg.start, 1.5 * period_raw))
    start = seg.start - lead
    tau = -1.0 / seg.rate_per_s if seg.rate_per_s < 0 else math.inf
    longest = max(MAX_DECAY_TIME_CONSTANTS * tau if math.isfinite(tau) else 0.0, MAX_DECAY_PERIODS / seg.frequency_hz)
    stop = int(min(seg.stop, seg.start + longest * fs))
    y, q, f = _read_segment(ch, start, stop, seg.frequency_hz, skip=lead, noise=noise_raw)
    period = fs / f / q  # samples of y
    noise = noise_raw / math.sqrt(q)  # white noise averaged over blocks of q
    good = ~np.isnan(y)
    if not good.any():
        raise NotIdentifiable("no clean samples")
    filled = y if good.all() else np.where(good, y, np.nanmedian(y))
    event = _pluck_near(events, ch, start, seg.start + int(period_raw))
    # after the release for sure: the end of the first swing, not before the envelope's peak
    # and not more than a margin after it (at low SNR the first swing's end is vague), plus
    # the margin: a quarter period, or half the envelope's time constant if shorter (a heavy
    # decay loses 40 % of its amplitude in a quarter period)
    first_swing = release_index(filled, lead / q, period, noise)
    margin = min(period / 4, 0.5 * tau * fs / q) if math.isfinite(tau) else period / 4
    safe = int(min(y.size - 1, max(min(first_swing, lead / q + margin), lead / q) + margin))
    around = (event - start) / q if event is not None else None
    release = model = None
    if around is not None and safe - 2 * period <= around <= safe + period / 4:
        lo, hi = int(max(0, around - period / 4)), int(min(y.size, around + period / 4))
        release, model, unmoved = _release(y, filled, good, lo, hi, period, f, fs / q, noise, max_modes, previous)
        how = "pluck event, refined by the change point"
        if release >= hi - 1:  # the decay starts after the window: the event marks the grab
            release = model = None
    if release is None:
        # the first swing's end, plus the margin or a quarter of it, is after the release too
        ends = [safe] + [e for e in (int(first_swing + margin), int(first_swing + margin / 4)) if e < safe]
        release, model, unmoved = _release_before(y, filled, good, ends, period, f, fs / q, noise, max_modes,
                                                  previous)
        how = "change point of the signal" + (f" (the pluck event at {ch.t0_s + event / fs:.4g} s does not mark "
                                              f"the release: a grab?)" if event is not None else "")
    def analysed(release, model, how):
        raw_release = start + release * q
        parts = []
        for a, b in runs(good[release:]):
            if b - a < period:
                continue
            part = analyze_decay(y[release + a:release + b], fs / q, noise=noise, frequency_hz=f,
                                 max_modes=max_modes, model=model if a == 0 else None, secondary=False)
            t0 = ch.t0_s + (raw_release + a * q + (q - 1) / 2) / fs + part.time_offset_s
            info = {"index": int(raw_release + a * q), "time_s": _f(ch.t0_s + (raw_release + a * q) / fs),
                    "from": how if a == 0 else "end of a NaN hole",
                    "event_s": _f(ch.t0_s + event / fs) if event is not None else None}
            parts.append((part, t0, info))
        if not parts:
            raise TooShort(f"less than one clean period ({1 / f:.3g} s) of decay")
        return parts

    against = None
    try:
        parts, error = analysed(release, model, how), None
        if parts[0][0].method == "least_squares":
            fd = parts[0][0].chosen.fd_hz
            if not (fd > 0 and (_moving_before(filled, release, fs / q / fd)
                                or _held_earlier(unmoved, release, fs / q / fd))):
                return parts
            against = release  # the searched release only where it fits better
    except NotIdentifiable as exc:
        parts, error = None, exc
    # a heavy decay at low SNR, over by the time a model can be fitted after the release for
    # sure (no decay found, not one least squares could be chosen for, or one whose record
    # leaves out a first swing): the release where the held model fits with its rates
    # profiled too (either frequency may be the noise's: the window is the longer period's)
    longest = max(period, fs / seg.frequency_hz / q)
    lo = _after_the_hold(filled, max(0, int(min(first_swing, safe) - 1.5 * longest)), safe, period, noise)
    found = _searched(y, filled, good, lo, safe, longest, fs / q, noise, max_modes, against)
    try:
        searched = found and analysed(*found[:2], "held model over the first swing, its rates profiled")
    except NotIdentifiable:
        searched = None
    if searched and searched[0][0].method == "least_squares":
        return searched  # (only a model least squares holds: the search always finds something)
    if parts is None:
        raise error
    return parts


def _searched(y, filled, good, first: int, last: int, period: float, fs: float, noise: float, max_modes: int,
              against: int | None = None):
    """(release, model, unmoved) from the release in [first, last] where the held model of one damped
    mode fits best with its rates profiled (``hold.release_search`` over the envelope's band,
    on the window from half a ``period`` before to HOLD_WINDOW periods after), the
    model selected from there (started from those rates) and the release moved where that
    model's held model fits (``_held``); None if there is no such release or no model, or if
    it fits no better than the release ``against`` (its rates profiled there) by SEARCH_GAIN."""
    lo, hi = int(max(0, first - period / 2)), int(min(y.size, last + HOLD_WINDOW * period))
    if not good[lo:hi].all():
        return None
    found = release_search(filled, lo, hi, first, last, fs, ENVELOPE_BAND_HZ)
    if found is None:
        return None
    if against is not None:
        there = release_search(filled, lo, hi, against, against, fs, ENVELOPE_BAND_HZ)
        if there is not None and found.gain(there) < SEARCH_GAIN:
            return None
    f = found.omega_d / (2 * math.pi)
    return _release(y, filled, good, found.index, found.index, fs / f, f, fs, noise, max_modes,
                    seed=(found.sigma, found.omega_d))


def _release_before(y, filled, good, ends: list[int], period: float, f_hz: float, fs: float, noise: float,
                    max_modes: int, previous=None):
    """The release in the 1.25 periods before the first of ``ends`` (decreasing; ``_release``),
    or, if the model from there explains nothing before it (the release at the window's end),
    before the next end that brackets it: the envelope's peak lags a decay that is over in a period
    or two, and from a safe start after it such a decay may have faded into a limit cycle of its
    frequency. Without one that brackets it, the first."""
    first = None
    for hi in ends:
        found = _release(y, filled, good, int(max(0, hi - 1.25 * period)), hi, period, f_hz, fs, noise, max_modes,
                         previous)
        first = first or found
        if found[0] < hi - 1:
            return found
    return first


def _release(y: np.ndarray, filled: np.ndarray, good: np.ndarray, lo: int, hi: int, period: float, f_hz: float,
             fs: float, noise: float, max_modes: int, previous=None, seed=None):
    """The release in y[lo:hi] (blocks of a few raw samples at rate ``fs``), and the decay's model
    from there (a ``methods.DecayModel``, or None to make it anew). The model (``decay_model``:
    drift, limit cycle, modes, noise; its first model ``previous``, the last decay's, if given:
    plucks of one rig repeat) is selected on the record from ``hi`` on, after the release for
    sure, extrapolated back, and the release is the change point between "not explained" (or
    the hold) and that model (``segment.release_changepoint``, with the model's prediction error
    where it is extrapolated: ``_prediction_var``); the model's structure is fitted
    again from there and the change point found again (from half a period before to a quarter after,
    inside the first window) until it moves by less than RELEASE_TOLERANCE of a period
    (RELEASE_PASSES at most); then moved to where the held model fits best (``_held``: the
    change point's costs take the noise as white and the model as fixed, and under coloured
    noise put the release a few samples early). One round of the selection then checks the
    model on the record from the release (the whole selection, when the model was the last
    decay's, or when that round changes it: then the held model's release again). ``seed``
    (sigma, omega_d): the release is ``hi`` already (``_searched``'s), its model selected from
    there started from those rates, and only the held model moves it. Returns (release, model,
    unmoved): ``unmoved`` as ``_held`` gives it (None where no held model ran)."""
    def model_from(i, start=None, refit=False, rounds=None):
        clean = runs(good[i:])
        stop = i + clean[0][1] if clean and clean[0][0] == 0 else i
        if stop - i < max(8, period):
            return None
        try:
            dm = refit_model(start, y[i:stop]) if refit else decay_model(
                y[i:stop], fs, noise=noise, frequency_hz=f_hz, max_modes=max_modes, start=start, rounds=rounds)
        except NotIdentifiable:
            return None
        return dm if dm.fit is not None else None

    if seed is not None:
        dm = model_from(hi, seed)
        return (hi, None, None) if dm is None else _checked(y, good, hi, dm, period, fs, model_from, max_modes, True)
    if hi - lo < 3:
        return (hi if hi <= lo else lo), None, None
    lo = _after_the_hold(filled, lo, hi, period, noise)
    # the last decay's model, fitted as it is (its selection runs once, on the record from the
    # release), else one selected here
    dm = previous is not None and model_from(hi, previous, rounds=0)
    selected = not dm
    dm, at = dm or model_from(hi), hi
    if dm is None:
        return hi, None, None
    lo0, hi0 = lo, hi
    seen = {at}
    for _ in range(RELEASE_PASSES):
        k = dm.block
        t = (np.arange(lo, hi) - at - (k - 1) / 2) / fs  # the model's t = 0 is the centre of its first block
        resid = float(np.std(dm.fit.residual)) * math.sqrt(k)
        terms = dm.fit.terms(t)  # shared by the prediction and its variance (the raw fit's theta is the fit's)
        pred_var = _prediction_var(dm.fit, terms) * k
        predicted = terms.basis() @ unaveraged_beta(dm.fit, k, 1 / fs)
        release = release_changepoint(filled, lo, hi, predicted, resid, pred_var)
        if abs(release - at) <= max(1.0, RELEASE_TOLERANCE * period):
            break
        back = release in seen  # two models that point at each other: the latest one's verdict
        seen.add(release)
        new = model_from(release, dm, refit=True)
        if new is None:
            break
        dm, at = new, release
        lo, hi = int(max(lo0, release - period / 2)), int(min(hi0, release + period / 4))
        if back:
            break
    return _checked(y, good, at, dm, period, fs, model_from, max_modes, selected)


def _checked(y: np.ndarray, good: np.ndarray, at: int, dm, period: float, fs: float, model_from, max_modes: int,
             selected: bool):
    """(release, model, unmoved): ``at`` moved where the held model fits best (``_held``, whose
    ``unmoved`` it passes on), and the model's selection checked on the record from there
    (``_release``)."""
    dm, at, unmoved = _held(y, good, at, dm, period, fs, model_from)
    try:  # the model's selection checked on the record from the release (one round: the first
        # swing may show a weak second mode or a drift the shorter record did not)
        checked = decay_model(None, fs, max_modes=max_modes, start=dm, rounds=1 if selected else None)
        if selected and checked.fit is not None and checked.fit.structure != dm.fit.structure:
            # it changed: the whole selection, and the release where that model holds
            checked = decay_model(None, fs, max_modes=max_modes, start=checked)
            if checked.fit is not None:
                moved, to, unmoved = _held(y, good, at, checked, period, fs, model_from)
                if to != at:  # a refit: its components tested again on its record (the regime's test)
                    again = decay_model(None, fs, max_modes=max_modes, start=moved, rounds=1)
                    moved = again if again.fit is not None and again.fit.structure == moved.fit.structure else \
                        replace(moved, tests=checked.tests)
                checked, at = moved, to
        return at, checked, unmoved
    except NotIdentifiable:
        return at, dm, unmoved


def _held(y: np.ndarray, good: np.ndarray, at: int, dm, period: float, fs: float, model_from):
    """The release ``at`` (the change point's) moved to where the held model fits best
    (``hold.held_release``, within HOLD_REACH periods, on the window from there to HOLD_WINDOW
    periods after) if it fits significantly better there (its likelihood ratio, the profile
    cost's drop in noise variances, above HOLD_GAIN) and the model refitted from there fits its
    record about as well (``_as_good``); again until it moves by less than RELEASE_TOLERANCE of
    a period (HOLD_PASSES at most). Unchanged where the window holds no hold or a NaN. Returns
    (model, release, unmoved): ``unmoved`` the held model's best release where it fit better
    than at the release found but not significantly, else None (``_held_earlier``)."""
    reach = int(max(4, HOLD_REACH * period))
    unmoved = None
    for _ in range(HOLD_PASSES):
        lo, hi = max(0, at - reach - 1), int(min(y.size, at + reach + HOLD_WINDOW * period))
        if dm.fit is None or not good[lo:hi].all():
            break
        try:
            held = held_release(y, at, dm.raw_fit, dm.block, fs, lo, hi, reach)
        except np.linalg.LinAlgError:  # a model too far from a hold to profile: the change point's
            held = None
        if held is None or held.index == at or held.gain < HOLD_GAIN:
            unmoved = held.index if held is not None and held.index != at else None
            break
        # the model refitted from there, or selected again if the refit fails
        refit = model_from(held.index, dm, refit=True) or model_from(held.index, dm.fit)
        if refit is None or not _as_good(refit.fit, dm.fit):
            break  # the model from there explains its record worse: the hold's premise fails (a jump)
        moved = abs(held.index - at)
        dm, at = refit, held.index
        if moved <= RELEASE_TOLERANCE * period:
            break  # as the change point: looked for again only where it moved by more
    return dm, at, unmoved


def _held_earlier(unmoved: int | None, release: int, period: float) -> bool:
    """Whether the held model's best release (``_held``'s ``unmoved``) lies more than
    HELD_EARLIER of a ``period`` before ``release``, though not significantly better: a heavy
    decay's release found late, its model from there the limit cycle that follows (one trial at
    zeta 0.5, 5.6 Hz, 20 dB, AR(1): 30 samples late, the held model's best one sample from the
    truth with a likelihood ratio of 3.81, and zeta 0.012 +- 0.002 reported), where the release
    is searched with the rates profiled (``_searched``), which must then fit better by SEARCH_GAIN."""
    return unmoved is not None and unmoved < release - HELD_EARLIER * period


def _as_good(fit, before) -> bool:
    """Whether ``fit`` (the model from a moved release) leaves innovations no larger than
    HOLD_NOISE times those of ``before`` (the model from where it was): a release moved into
    samples the decay does not explain (a step before it, where the premise of a hold, a
    continuous position, fails) makes them larger."""
    return fit.noise.innovation_std <= HOLD_NOISE * before.noise.innovation_std


def _moving_before(y: np.ndarray, release: int, period: float) -> bool:
    """Whether the half period before ``release`` spreads MOVING_BEFORE times more than the
    period after it: a first swing left out of the decay (a heavy decay whose release was
    found late, its model from there the limit cycle that follows it). A hold before a
    release spreads by the noise only, a piston plucked while it swings about as much as after."""
    lo, hi = int(max(0, release - period / 2)), int(min(y.size, release + period))
    if release - lo < 4 or hi - release < 4:
        return False
    return bool(np.std(y[lo:release]) > MOVING_BEFORE * np.std(y[release:hi]))


def _after_the_hold(y: np.ndarray, lo: int, hi: int, period: float, noise: float) -> int:
    """The earliest release the signal allows in y[lo:hi]: a window that starts on a hold (the
    first samples level within the noise) cannot release more than a quarter period before the
    signal first leaves that level by 5 noise std. Let go from rest, a piston is about one amplitude
    away after a quarter period, so this never cuts a decay above the noise; it stops the change
    point of a heavily damped decay, whose model extrapolated back is vague, from taking the
    hold for its first swing."""
    away = _hold_end(y, lo, hi, max(3, int(period / 16)), noise)
    return lo if away is None else int(max(lo, away - period / 4))


def _prominent(x: np.ndarray, peak, means: np.ndarray) -> bool:
    """Whether the periodogram of ``x`` at ``peak`` stands PROMINENCE times above what the noise
    of ``means`` (the robust spread of its last quarter, where the decay is over) puts in a bin."""
    spread = robust_std(means[-max(4, means.size // 4):])
    b = int(np.clip(round(peak.freq_hz / peak.resolution_hz), 1, x.size // 2))
    power = abs(np.fft.rfft(x - x.mean())[b]) ** 2
    return power > PROMINENCE * x.size * spread**2


def _hold_end(y: np.ndarray, lo: int, hi: int, head: int, noise: float) -> int | None:
    """Where y[lo:hi] first leaves, by 5 noise std, the level of its first ``head`` samples, if
    they are a hold (level within that); None if they are not, or it never leaves."""
    if hi - lo <= 2 * head or not noise > 0:
        return None
    level = median(y[lo:lo + head])
    if np.any(np.abs(y[lo:lo + head] - level) > 5 * noise):
        return None  # not a hold: moving from the start
    away = np.flatnonzero(np.abs(y[lo:hi] - level) > 5 * noise)
    return int(lo + away[0]) if away.size else None


def _prediction_var(fit, terms) -> np.ndarray:
    """Variance of the fit's prediction at the times of ``terms`` (``fit.terms(t)``) from its
    parameters' covariance (first order, the local curvature's: not one widened for a limit
    cycle at the decay's frequency): what extrapolating it back from where it was fitted leaves
    uncertain."""
    J = terms.jacobian(fit.beta)
    return np.maximum(np.einsum("ij,ij->i", J @ fit.curvature_cov, J), 0.0)  # diag(J C J^T)


def _limit_cycle_row(ch: Channel, seg: Segment, a: DecayAnalysis, t0: float, row: dict) -> list[dict]:
    """A decay whose model settled into a sustained oscillation: the decay row ends where the
    decaying mode falls below the limit cycle, and a ``limit_cycle`` row follows with the
    sustained component's amplitude and frequency (and, over a window of at least five periods
    after the switch, its own growth rate)."""
    fit = a.raw_fit
    if fit is None or not fit.structure.sustained or not limit_cycle_significant(a):
        return []
    main = a.primary
    amp0 = fit.amplitude(main)[0]
    lc = _limit_cycle_dict(a)
    sigma = fit.theta[2 * main]
    end_s = row["stop_s"]
    switch = t0 + (math.log(amp0 / lc["amplitude"]) / sigma if amp0 > lc["amplitude"] and sigma > 0 else 0.0)
    switch = min(max(switch, t0), end_s)
    row["stop_s"] = float(switch)
    fs = float(ch.sample_rate_hz)
    row["stop_index"] = int(round((switch - ch.t0_s) * fs))
    lc_row = {
        "index": 0, "regime": "limit_cycle", "start_s": float(switch), "stop_s": end_s,
        "start_index": row["stop_index"], "stop_index": int(seg.stop), "onset": "decay",
        "envelope_amplitude": lc["amplitude"], "envelope_rate_per_s": None,
        "envelope_frequency_hz": lc["frequency_hz"], "decay": None,
        "amplitude": lc["amplitude"], "amplitude_stderr": lc["amplitude_stderr"],
        "frequency_hz": lc["frequency_hz"], "frequency_stderr_hz": lc["frequency_stderr_hz"],
        "growth_rate_per_s": None, "growth_rate_stderr_per_s": None,
        "from": "the sustained component of the decay's model",
    }
    if (end_s - switch) * lc["frequency_hz"] >= 5:
        tail = Segment(row["stop_index"], int(seg.stop), "limit_cycle", lc["amplitude"], 0.0, 0.0,
                       lc["frequency_hz"], "decay")
        try:
            own = _oscillation(ch, tail)
            lc_row["growth_rate_per_s"] = own["growth_rate_per_s"]
            lc_row["growth_rate_stderr_per_s"] = own["growth_rate_stderr_per_s"]
        except NotIdentifiable:
            pass
    return [lc_row]


def _oscillation(ch: Channel, seg: Segment) -> dict:
    """Amplitude, frequency and growth rate of a limit cycle or a growth, from a least-squares
    fit of one mode plus offset to a window of at most MAX_WINDOW_PERIODS periods (the middle of
    a limit cycle, the end of a growth)."""
    fs = float(ch.sample_rate_hz)
    length = min(seg.stop - seg.start, int(MAX_WINDOW_PERIODS * fs / seg.frequency_hz))
    if seg.regime == "limit_cycle":
        start = seg.start + (seg.stop - seg.start - length) // 2
    else:
        start = seg.stop - length
    y, q, f = _read_segment(ch, start, start + length, seg.frequency_hz)
    a, b = max(runs(~np.isnan(y)), key=lambda r: r[1] - r[0], default=(0, 0))
    k = averaging_block(fs / q, f)
    y = block_means(y[a:b], k)
    a, b, q = a // k, b // k, q * k
    fs_y = fs / q
    if y.size < SAMPLES_PER_PERIOD:
        raise TooShort("less than one clean period")
    noise = noise_std(y, 0.0, fs_y)
    peak = spectral_peak(y, fs_y, noise)
    t = np.arange(y.size) / fs_y
    fit = fit_damped_sinusoids(t, y, [(-seg.rate_per_s, 2 * math.pi * peak.freq_hz)])
    c, m = fit.components[0], fit.modes[0]
    growth, growth_se = -c.sigma_per_s, math.sqrt(fit.cov[3, 3])
    mid = (y.size - 1) / 2 / fs_y
    gain = abs(block_gain(complex(-c.sigma_per_s, c.omega_rad_s), q, 1 / fs))  # of the block means
    return {
        "amplitude": _f(c.amplitude * math.exp(growth * mid) / gain),
        "amplitude_stderr": _f(fit.amplitude_stderr[0] * math.exp(growth * mid) / gain),
        "frequency_hz": _f(m.fd_hz),
        "frequency_stderr_hz": _f(m.fd_stderr_hz),
        "growth_rate_per_s": _f(growth),
        "growth_rate_stderr_per_s": _f(growth_se),
        "offset": _f(fit.offset),
        "window_s": [_f(ch.t0_s + (start + a * q) / fs), _f(ch.t0_s + (start + b * q) / fs)],
        "spectrum": {"peak_hz": _f(peak.freq_hz), "peak_stderr_hz": _f(peak.stderr_hz),
                     "resolution_hz": _f(peak.resolution_hz), "window": "rectangular"},
    }


TRANSITION_NAMES = {"growing": "growth", "decay": "decay", "limit_cycle": "limit_cycle"}


def _regime(rows: list[dict]) -> str:
    """The channel's regime: the one regime of its segments (``decay``, ``limit_cycle``,
    ``growing``), or the transition they show when that is one kind throughout
    (``decay_to_limit_cycle``, ``growth_to_limit_cycle``, ``limit_cycle_to_decay``, ...: plucks
    on a running engine repeat it; decays of which fewer than half settle into a limit cycle are
    a ``decay``), else the regime covering the most time; ``none``. A ``growing`` row that is a
    limit cycle recovering from a decay that cancelled it (``_recovers``) counts as the limit
    cycle."""
    ordered = [r for r in sorted(rows, key=lambda r: r["start_s"]) if "error" not in r]
    seq = [r["regime"] for r in ordered]
    for i in range(1, len(seq)):
        if seq[i] == "growing" and seq[i - 1] == "limit_cycle" and _recovers(ordered[i - 1], ordered[i]):
            seq[i] = "limit_cycle"
    if not seq:
        return "none"
    collapsed = [s for i, s in enumerate(seq) if i == 0 or s != seq[i - 1]]
    if len(collapsed) == 1:
        return collapsed[0]
    pairs = {(a, b) for a, b in zip(collapsed[:-1], collapsed[1:])}
    if len(pairs) == 1:
        a, b = pairs.pop()
        return f"{TRANSITION_NAMES[a]}_to_{TRANSITION_NAMES[b]}"
    if pairs == {("decay", "limit_cycle"), ("limit_cycle", "decay")} and collapsed[0] == "decay":
        # plucks on a running engine, each decaying back to the limit cycle: if most of them do
        n_decay, n_cycle = seq.count("decay"), seq.count("limit_cycle")
        return "decay_to_limit_cycle" if 2 * n_cycle >= n_decay else "decay"
    total: dict[str, float] = {}
    for r in rows:
        if "error" not in r:
            total[r["regime"]] = total.get(r["regime"], 0.0) + (r["stop_s"] - r["start_s"])
    return max(total, key=total.get)


def _recovers(cycle: dict, growing: dict) -> bool:
    """Whether a ``growing`` row right after a ``limit_cycle`` row is that cycle coming back: a
    decay that cancelled a limit cycle of its frequency leaves a dip in the envelope from which
    the cycle recovers at the decay's rate (at the same frequency, to no more than its
    amplitude); no regime of its own."""
    f0, f1 = cycle.get("frequency_hz"), growing.get("frequency_hz")
    a0, a1 = cycle.get("amplitude"), growing.get("amplitude")
    if not (f0 and f1 and a0 and a1):
        return False
    return growing["start_s"] - cycle["stop_s"] <= 3.0 / f0 and _same_cycle(f0, a0, f1, a1)


def _main_oscillation(rows: list[dict]) -> dict | None:
    osc = [r for r in rows if r["regime"] != "decay" and "frequency_hz" in r]
    if not osc:
        return None
    r = max(osc, key=lambda r: r["stop_s"] - r["start_s"])
    keys = ("regime", "amplitude", "amplitude_stderr", "frequency_hz", "frequency_stderr_hz",
            "growth_rate_per_s", "growth_rate_stderr_per_s")
    return {**{k: r[k] for k in keys}, "segment": r["index"]}


def _oscillation_spectrum(rows: list[dict]) -> dict | None:
    osc = [r for r in rows if "spectrum" in r]
    if not osc:
        return None
    r = max(osc, key=lambda r: r["stop_s"] - r["start_s"])
    return {**r["spectrum"], "segment": r["index"]}


# --------------------------------------------------------------------------- text

def format_text(result: dict) -> str:
    """The human-readable printout of an ``identify`` result."""
    lines = [f"source: {result.get('source', '')}"]
    for name, ch in result["channels"].items():
        lines.append("")
        lines.append(f"{name} [{ch['units']}]: regime {ch['regime']}, {len(ch['segments'])} segment(s), "
                     f"{ch['duration_s']:.4g} s at {ch['sample_rate_hz']:g} Hz, noise {_num(ch['noise_std'])} {ch['units']}")
        lines += [f"  warning: {w}" for w in ch["warnings"]]
        d = ch["decay"]
        if d:
            lines.append(f"  zeta = {_pm(d['zeta'], d['zeta_stderr'])}   fn = {_pm(d['fn_hz'], d['fn_stderr_hz'])} Hz   "
                         f"fd = {_pm(d['fd_hz'], d.get('fd_stderr_hz'))} Hz   [{d['method']}]")
            lines.append(f"  why: {d['reason']}")
            lines.append(f"  {'method':<15}{'zeta':>24}{'fn [Hz]':>26}{'fd [Hz]':>26}")
            for m, v in d["methods"].items():
                if "error" in v:
                    lines.append(f"  {m:<15}  ({v['error']})")
                else:
                    lines.append(f"  {m:<15}{_pm(v['zeta'], v['zeta_stderr']):>24}{_pm(v['fn_hz'], v['fn_stderr_hz']):>26}"
                                 f"{_pm(v['fd_hz'], v.get('fd_stderr_hz')):>26}")
        o = ch["oscillation"]
        if o:
            lines.append(f"  {o['regime']}: amplitude {_pm(o['amplitude'], o['amplitude_stderr'])} {ch['units']}, "
                         f"frequency {_pm(o['frequency_hz'], o['frequency_stderr_hz'])} Hz, "
                         f"growth rate {_pm(o['growth_rate_per_s'], o['growth_rate_stderr_per_s'])} 1/s")
        s = ch["spectrum"]
        if s:
            modes = ", ".join(f"{_num(m['fn_hz'])} Hz (zeta {_num(m['zeta'])})" for m in s.get("modes", []))
            lines.append(f"  spectrum: peak {_pm(s['peak_hz'], s['peak_stderr_hz'])} Hz"
                         + (f"; half-power zeta {_pm(s['half_power_zeta'], s['half_power_zeta_stderr'])}"
                            if s.get("half_power_zeta") is not None else "")
                         + (f"; modes {modes}" if modes else ""))
        if ch["segments"]:
            lines.append(f"  {'#':>3} {'start [s]':>10} {'stop [s]':>10}  {'regime':<12}{'zeta':>22}{'fn [Hz]':>24}  method")
            for r in ch["segments"]:
                sd = r.get("decay")
                if sd:
                    lines.append(f"  {r['index']:>3} {r['start_s']:>10.4f} {r['stop_s']:>10.4f}  {r['regime']:<12}"
                                 f"{_pm(sd['zeta'], sd['zeta_stderr']):>22}{_pm(sd['fn_hz'], sd['fn_stderr_hz']):>24}  {sd['method']}")
                else:
                    extra = r.get("error") or (f"amplitude {_num(r.get('amplitude'))}, {_num(r.get('frequency_hz'))} Hz, "
                                               f"growth {_num(r.get('growth_rate_per_s'))} 1/s")
                    lines.append(f"  {r['index']:>3} {r['start_s']:>10.4f} {r['stop_s']:>10.4f}  {r['regime']:<12}  {extra}")
    return "\n".join(lines)


def _num(v) -> str:
    return "n/a" if v is None else f"{v:.5g}"


def _pm(v, se) -> str:
    if v is None:
        return "n/a"
    if se is None:
        return f"{v:.5g}"
    return f"{v:.5g} ± {se:.2g}"
