"""System identification of a run: every free decay of every displacement channel.

``identify(channels, events, source)`` returns a plain-JSON dict (no NaN: None where a value
is undefined); ``format_text(result)`` is its human-readable form. Per channel:

1. segmentation (segment.py) on a chunked envelope: decays, limit cycles, growing oscillations;
2. every decay segment is read alone (block-averaged, which leaves frequency and damping
   unchanged, segment.py), started at the release and split at NaN holes; then
   ``analyze_decay`` (methods.py) runs all methods on it and chooses one, giving the reason;
3. the channel's ``decay`` is the inverse-variance weighted mean of the segments' chosen
   estimates when they agree (chi-square test), otherwise the best-determined segment.

Displacement channels are those whose units are a length (m, mm, um, µm, in, mil); if no
channel has such units, every channel is analysed.

Methods (names as in the result, see methods.py): ``least_squares``, ``log_decrement``,
``hilbert``, ``half_power``, ``matrix_pencil``.
"""

from __future__ import annotations

import math
import unicodedata
import warnings
from typing import Iterable, Mapping

import numpy as np
from scipy.special import gammaincc

from fpse_lab import __version__
from fpse_lab.analysis.decay import fit_damped_sinusoids
from fpse_lab.analysis.methods import (
    METHODS, SAMPLES_PER_PERIOD, DecayAnalysis, analyze_decay, averaging_block,
)
from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.modal import finite_or_none as _f
from fpse_lab.analysis.segment import (
    ON, Segment, block_means, find_segments, read_block_means, release_index,
)
from fpse_lab.analysis.spectrum import noise_std, spectral_peak
from fpse_lab.errors import UserError
from fpse_lab.analysis.channel import Channel

LENGTH_UNITS = {"m", "mm", "um", "µm", "μm", "in", "mil"}
MAX_WINDOW_PERIODS = 50  # of a limit cycle or growth, read for its amplitude and frequency
ENVELOPE_BAND_HZ = (0.3, 150.0)  # frequencies the segmentation looks for


class TooShort(NotIdentifiable):
    """Less than one period of the oscillation in a segment."""


class NaNHoleWarning(UserWarning):
    """A channel has NaN samples; it was identified from its clean parts."""


def is_length_unit(units: str) -> bool:
    return unicodedata.normalize("NFC", (units or "").strip()) in LENGTH_UNITS


def displacement_channels(channels: Mapping[str, Channel]) -> dict[str, Channel]:
    """The channels with length units, or all of them if none has."""
    chosen = {k: c for k, c in channels.items() if is_length_unit(c.units)}
    return chosen or dict(channels)


# --------------------------------------------------------------------------- JSON shaping

def decay_dict(a: DecayAnalysis, t0_s: float) -> dict:
    """The result of one decay record as plain JSON; times are channel times (t0_s = start)."""
    chosen = a.chosen
    methods = {name: _method_dict(a, name, t0_s) for name in METHODS}
    amp = a.fit.components[a.primary].amplitude if a.fit else None
    return {
        **chosen.as_dict(),
        "method": a.method,
        "reason": a.reason,
        "methods": methods,
        "start_s": _f(t0_s),
        "duration_s": _f(a.n_samples / a.sample_rate_hz),
        "sample_rate_hz": _f(a.sample_rate_hz),
        "noise_std": _f(a.noise_std),
        "snr_db": _f(20 * math.log10(amp / (math.sqrt(2) * a.noise_std))) if amp and a.noise_std > 0 else None,
    }


def _method_dict(a: DecayAnalysis, name: str, t0_s: float) -> dict:
    mode = a.mode(name)
    if mode is None:
        return {"error": a.errors.get(name, "not run")}
    out = mode.as_dict()
    if name == "least_squares":
        f = a.fit
        out.update(
            offset=_f(f.offset), offset_stderr=_f(f.offset_stderr), residual_std=_f(f.residual_std),
            n_modes=len(f.components), t0_s=_f(t0_s), nfev=f.nfev,
            modes=[{**m.as_dict(), "amplitude": _f(c.amplitude), "amplitude_stderr": _f(se),
                    "phase_rad": _f(c.phase_rad), "sigma_per_s": _f(c.sigma_per_s),
                    "omega_rad_s": _f(c.omega_rad_s)}
                   for c, m, se in zip(f.components, f.modes, f.amplitude_stderr)],
        )
    elif name == "log_decrement":
        ld = a.log_decrement
        out.update(
            decrement=_f(ld.decrement), decrement_stderr=_f(ld.decrement_stderr),
            n_pairs_used=int(ld.used.sum()), n_extrema=int(ld.extrema_t_s.size),
            chi2_dof=_f(ld.chi2_dof), intercept=_f(ld.intercept),
            pairs={"t_s": [_f(t0_s + v) for v in ld.pair_t_s], "height": [_f(v) for v in ld.pair_height],
                   "used": [bool(u) for u in ld.used]},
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
        "half_power_zeta": _f(hp.mode.zeta) if hp else None,
        "half_power_zeta_stderr": _f(hp.mode.zeta_stderr) if hp else None,
        "modes": [{**m.mode.as_dict(), "amplitude": _f(m.amplitude)} for m in a.pencil.modes] if a.pencil else [],
        "segment": segment,
    }


CORE = ("zeta", "fn_hz", "fd_hz")


def combine(decays: list[dict]) -> dict:
    """One decay from several: weighted mean if they agree, else the best-determined one."""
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
    se_mean = math.sqrt(1 / np.sum(w)) * max(1.0, math.sqrt(chi2 / dof))
    return mean, se_mean, chi2 / dof, float(gammaincc(dof / 2, chi2 / 2))  # chi-square survival


# --------------------------------------------------------------------------- channels

def identify(channels: Mapping[str, Channel], events: Iterable = (), source: str = "",
             *, max_modes: int = 3) -> dict:
    """Identify every displacement channel (see module docstring); the ``--json`` contract.

    ``events`` are objects with ``time_s``, ``kind`` ("pluck" ones split decays) and ``detail``.
    Raises UserError for a channel that is all NaN, flat, or too short for one period; warns
    (NaNHoleWarning) for NaN holes and uses the clean parts.
    """
    events = list(events)
    return {
        "source": source,
        "software_version": __version__,
        "channels": {
            name: _identify_channel(name, ch, events, max_modes)
            for name, ch in displacement_channels(channels).items()
        },
    }


def _identify_channel(name: str, ch: Channel, events: list, max_modes: int) -> dict:
    n = len(ch)
    fs = float(ch.sample_rate_hz)
    if n < 16:
        raise UserError(f"channel '{name}': {n} samples are too few to identify anything")
    try:
        env, segments = find_segments(ch, events, band_hz=ENVELOPE_BAND_HZ)
    except NotIdentifiable as exc:
        raise UserError(f"channel '{name}': {exc}") from None
    if env.n_nan == n:
        raise UserError(f"channel '{name}': all {n} samples are NaN")
    if env.maximum == env.minimum:
        raise UserError(f"channel '{name}': the signal is flat (every sample is {env.minimum:g} {ch.units})")
    channel_warnings = []
    if env.n_nan:
        msg = (f"channel '{name}': {env.n_nan} NaN samples in {env.n_holes} hole(s); "
               f"identified from the clean parts")
        warnings.warn(msg, NaNHoleWarning, stacklevel=3)
        channel_warnings.append(msg)
    if not segments:
        active = env.amplitude[env.valid]
        if active.size and active.max() > ON * env.floor:
            raise UserError(f"channel '{name}': the record ({n / fs:.3g} s) is too short for one period "
                            f"of its oscillation")
        channel_warnings.append(f"channel '{name}': no oscillation above the noise floor")
    rows, decays, analyses, too_short = [], [], [], []
    for i, seg in enumerate(segments):
        row = _segment_row(i, seg, fs, ch.t0_s)
        try:
            if seg.regime == "decay":
                parts = _analyze_decay_segment(ch, seg, env.noise_std, max_modes)
                a, t0 = min(parts, key=lambda p: p[0].chosen.zeta_stderr / abs(p[0].chosen.zeta))
                row["decay"] = decay_dict(a, t0)
                row["decay"]["segment"] = i
                row["clean_parts"] = len(parts)
                decays.append(row["decay"])
                analyses.append((i, a))
            else:
                row.update(_oscillation(ch, seg))
        except TooShort as exc:
            row["error"] = str(exc)
            too_short.append(str(exc))
        except NotIdentifiable as exc:
            row["error"] = str(exc)
        rows.append(row)
    if segments and len(too_short) == len(segments):
        raise UserError(f"channel '{name}': the record ({n / fs:.3g} s) is too short for one period "
                        f"({too_short[0]})")
    decay = combine(decays) if decays else None
    if analyses:
        best = min(analyses, key=lambda ia: ia[1].chosen.zeta_stderr / abs(ia[1].chosen.zeta))
        spectrum = spectrum_dict(best[1], best[0])
    else:
        spectrum = _oscillation_spectrum(rows)
    return {
        "units": ch.units,
        "sample_rate_hz": fs,
        "n_samples": int(n),
        "duration_s": n / fs,
        "noise_std": _f(env.noise_std),
        "nan_samples": int(env.n_nan),
        "regime": _regime(segments),
        "decay": decay,
        "oscillation": _main_oscillation(rows),
        "spectrum": spectrum,
        "segments": rows,
        "warnings": channel_warnings,
    }


def _segment_row(i: int, seg: Segment, fs: float, t0: float) -> dict:
    return {
        "index": i,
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


def _read_segment(ch: Channel, start: int, stop: int, f_hint_hz: float, skip: int = 0) -> tuple[np.ndarray, int, float]:
    """Samples [start, stop), block-averaged to >= 20 samples per period of the top of the
    envelope band, and the dominant frequency: the spectral peak of the clean samples after the
    first ``skip`` (a hold before a release is a step that would pull the peak down), or the
    envelope's ``f_hint_hz`` if that is higher. Returns (y, block, frequency)."""
    fs = float(ch.sample_rate_hz)
    q = max(1, int(fs // (20 * ENVELOPE_BAND_HZ[1])))
    y = read_block_means(ch, start, stop, q)
    rest = y[skip // q:]
    clean = rest[~np.isnan(rest)]
    f = f_hint_hz
    if clean.size >= 16:
        try:
            peak = spectral_peak(clean, fs / q, noise_std(clean, 0.0, fs / q), min_hz=ENVELOPE_BAND_HZ[0])
            f = max(f, peak.freq_hz)
        except NotIdentifiable:
            pass
    return y, q, f


def _analyze_decay_segment(ch: Channel, seg: Segment, noise_raw: float, max_modes: int):
    """Read one decay segment, start it at the release, split it at NaN holes and analyse every
    clean part of at least one period. Returns [(DecayAnalysis, t0_s), ...] with t0_s the
    channel time of the analysed record's first sample."""
    fs = float(ch.sample_rate_hz)
    lead = int(min(seg.start, fs / seg.frequency_hz))
    start = seg.start - lead
    y, q, f = _read_segment(ch, start, seg.stop, seg.frequency_hz, skip=lead)
    period = fs / f / q  # samples of y
    noise = noise_raw / math.sqrt(q)  # white noise averaged over blocks of q
    good = ~np.isnan(y)
    if not good.any():
        raise NotIdentifiable("no clean samples")
    release = release_index(np.where(good, y, np.nanmedian(y)), lead / q, period, noise)
    parts = []
    for a, b in _runs(good[release:]):
        a, b = a + release, b + release
        if b - a < period:
            continue
        analysis = analyze_decay(y[a:b], fs / q, noise=noise, frequency_hz=f, max_modes=max_modes)
        t0 = ch.t0_s + (start + a * q + (q - 1) / 2) / fs + analysis.time_offset_s
        parts.append((analysis, t0))
    if not parts:
        raise TooShort(f"less than one clean period ({1 / f:.3g} s) of decay")
    return parts


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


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
    a, b = max(_runs(~np.isnan(y)), key=lambda r: r[1] - r[0], default=(0, 0))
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
    return {
        "amplitude": _f(c.amplitude * math.exp(growth * mid)),
        "amplitude_stderr": _f(fit.amplitude_stderr[0] * math.exp(growth * mid)),
        "frequency_hz": _f(m.fd_hz),
        "frequency_stderr_hz": _f(m.fd_stderr_hz),
        "growth_rate_per_s": _f(growth),
        "growth_rate_stderr_per_s": _f(growth_se),
        "offset": _f(fit.offset),
        "window_s": [_f(ch.t0_s + (start + a * q) / fs), _f(ch.t0_s + (start + b * q) / fs)],
        "spectrum": {"peak_hz": _f(peak.freq_hz), "peak_stderr_hz": _f(peak.stderr_hz),
                     "resolution_hz": _f(peak.resolution_hz), "window": "rectangular"},
    }


def _regime(segments) -> str:
    """The regime covering the most time; 'none' without any oscillation."""
    total: dict[str, int] = {}
    for s in segments:
        total[s.regime] = total.get(s.regime, 0) + (s.stop - s.start)
    return max(total, key=total.get) if total else "none"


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
