"""``fl.fit_engine``: fit the magnetic-spring engine model to every free decay of an identified run.

For every decay of the identify result (``result.channels[NAME].decays[i]``, its ``t_start_s``,
``t_end_s``, ``fn_hz`` and ``zeta``; the channel's ``units``):

- the channel must be a displacement (a length unit, converted to metres); anything else (volts
  of an uncalibrated probe, say) is refused with a one-line ``UserError``;
- the window starts at the pluck release nearest to the decay's start (within 0.5 s: the
  displacer is at rest there) and ends once the decay has sunk into the noise (block std over a
  period below 4 x the noise, plus 1 s), never past the decay's end or where the signal rises
  again; at most ``max_window_s``;
- the start estimate is identify's (fn, zeta) if it agrees with the window's own damped-sinusoid
  fit, else the own one; the model, method and uncertainties are ``analysis.fit``'s.

Each decay is fitted alone (``channels[NAME].decays``); each channel's ``joint`` fit shares the
engine parameters between its decays (one start state and offset per decay). The result's
top-level numbers are the joint fit of the first channel. ``identifiability`` says which free
parameters the decays determine, which only poorly, and which not at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..analysis import fit
from ..errors import UserError
from ..jsonio import plain
from ..model import engine
from .text import pm, with_unit
from ..model.engine import EngineParams
from ..parameters import PARAMETERS

MAX_WINDOW_S = 10.0
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "in": 0.0254, "mil": 2.54e-5}
MODEL = "engine.simulate (eq. 4.2-4.3) from (0, 0, x_p0, v_p0), plus a probe offset"


@dataclass(frozen=True)
class ParameterEstimate:
    """A fitted engine parameter and what the decays say about it."""

    name: str
    value: float | None  # None when the decays cannot separate it (see ``reason``)
    stderr: float | None
    start: float
    setup_value: float
    unit: str
    description: str
    status: str  # "determined", "poorly determined", "not separable"
    relative_stderr: float | None  # stderr / max(|value|, the size at which it matters to the decay)
    variance_inflation: float | None  # how many times the other parameters inflate its variance
    reason: str | None = None

    @property
    def separable(self) -> bool:
        return self.status != "not separable"

    @property
    def poorly_determined(self) -> bool:
        return self.status == "poorly determined"

    def to_dict(self) -> dict:
        out = {"value": self.value, "stderr": self.stderr, "start": self.start, "setup_value": self.setup_value,
               "unit": self.unit, "description": self.description, "separable": self.separable,
               "poorly_determined": self.poorly_determined}
        if self.reason is not None:
            out["reason"] = self.reason
        return out


@dataclass(frozen=True)
class FitCurve:
    """One decay window: channel times (s), the data and the fitted model (m)."""

    label: str
    t_s: np.ndarray
    data_m: np.ndarray
    model_m: np.ndarray

    @property
    def residual_m(self) -> np.ndarray:
        return self.data_m - self.model_m


@dataclass(frozen=True)
class DecayFit:
    """A fit of the engine to one decay (or jointly to a channel's decays)."""

    label: str
    result: fit.FitResult
    parameters: Mapping[str, ParameterEstimate]
    setup_params: EngineParams
    measured: Mapping[str, float | None] | None
    curves: tuple[FitCurve, ...]
    window_s: tuple[float, float] | None = None
    noise_std: float | None = None
    start_estimate: Mapping[str, Any] | None = None
    own_estimate: Mapping[str, float] | None = None

    @property
    def r2(self) -> float:
        return self.result.r2

    @property
    def residual_rms(self) -> float:
        """RMS of the residuals, m."""
        return self.result.residual_rms

    @property
    def identifiability(self) -> dict:
        """Which free parameters the decays determine, only poorly, or not at all, and why."""
        groups: dict[str, list[str]] = {"determined": [], "poorly determined": [], "not separable": []}
        for name, e in self.parameters.items():
            groups[e.status].append(name)
        fr = self.result
        k = len(self.parameters)
        note = ("a decay of a linear oscillator carries two numbers (natural frequency and damping ratio): "
                "beyond one stiffness and one damping parameter only the decay's amplitude dependence can "
                "separate more")
        return {
            "determined": groups["determined"],
            "poorly_determined": groups["poorly determined"],
            "not_separable": groups["not separable"],
            "parameters": {n: {"status": e.status, "relative_stderr": e.relative_stderr,
                               "variance_inflation": e.variance_inflation} for n, e in self.parameters.items()},
            "engine_relative_singular_values": [float(v) for v in fr.engine_singular_values],
            "condition_number": (float(1.0 / fr.engine_singular_values[-1])
                                 if k and fr.engine_singular_values[-1] > 0 else None),
            "note": note,
        }

    def to_dict(self) -> dict:
        fr = self.result
        free = list(self.parameters)
        state = {n: {"value": float(fr.values[i]), "stderr": float(fr.stderr[i])}
                 for i, n in enumerate(fr.names[len(free):], start=len(free))}
        out = {
            "r2": fr.r2, "residual_rms": fr.residual_rms, "residual_std": fr.residual_std, "n_samples": fr.n_samples,
            "params": {n: e.to_dict() for n, e in self.parameters.items()},
            "state": state,
            "correlation": {"names": fr.names, "matrix": fr.correlation.tolist()},
            "not_separable": [{"parameter": k, "reason": v} for k, v in fr.not_separable.items()],
            "combinations": fr.combinations,
            "relative_singular_values": [float(v) for v in fr.singular_values],
            "model_before": _mode_dict(self.setup_params),
            "model_after": _mode_dict(fr.params),
            "measured": dict(self.measured) if self.measured is not None else None,
            "decays": fr.per_decay,
            "success": fr.success,
            "message": fr.message,
            "simulations": fr.nfev,
            "identifiability": self.identifiability,
        }
        if self.window_s is not None:
            out.update(label=self.label, window_s=list(self.window_s), noise_std=self.noise_std,
                       start_estimate=dict(self.start_estimate or {}), own_estimate=dict(self.own_estimate or {}))
        return out


@dataclass(frozen=True)
class ChannelFit:
    """The fits of one channel: each decay alone, and all of them jointly."""

    decays: tuple[DecayFit, ...]
    joint: DecayFit

    def to_dict(self) -> dict:
        return {"decays": [d.to_dict() for d in self.decays], "joint": self.joint.to_dict()}


@dataclass(frozen=True)
class EngineFit:
    """The result of :func:`fit_engine`; ``to_dict()`` is the ``fit`` of ``identify --fit --json``.

    Attributes
    ----------
    parameters : mapping of str to ParameterEstimate
        The first channel's joint fit: value, stderr, status of every free parameter.
    r2, residual_rms : float
        Of that fit (residual RMS in m).
    channels : mapping of str to ChannelFit
        Every channel's single-decay and joint fits.

    Examples
    --------
    See :func:`fit_engine`; ``fit.parameters["linear_damping"].value``, ``fit.r2``,
    ``fit.to_dict()`` and ``fit.text()`` (what ``identify --fit`` prints).
    """

    run: str | None
    setup: str  # where the setup came from
    setup_name: str
    free: tuple[str, ...]
    channels: Mapping[str, ChannelFit]
    hot_end_c: float  # the model's hot-end temperature (the setup's T_h), degC

    @property
    def joint(self) -> DecayFit:
        return next(iter(self.channels.values())).joint

    @property
    def parameters(self) -> Mapping[str, ParameterEstimate]:
        return self.joint.parameters

    @property
    def r2(self) -> float:
        return self.joint.r2

    @property
    def residual_rms(self) -> float:
        return self.joint.residual_rms

    def to_dict(self) -> dict:
        out = self.joint.to_dict()
        out.update({"setup": self.setup, "free": list(self.free),
                    "channels": {n: c.to_dict() for n, c in self.channels.items()}, "model": MODEL})
        return plain(out)

    def text(self) -> str:
        """A short text: the joint fit's parameters, what the decays determine, the piston mode."""
        j = self.joint
        lines = [f"fit of the engine model (setup {self.setup}): R^2 = {_g(j.r2, '.5f')}, "
                 f"residual rms {_g(j.residual_rms * 1e3, '.3g')} mm"]
        for n, e in j.parameters.items():
            if e.value is None:
                lines.append(f"  {n:26s} not separable: {e.reason or ''}")
            else:
                flag = "  (poorly determined)" if e.poorly_determined else ""
                lines.append(f"  {n:26s} {with_unit(pm(e.value, e.stderr), e.unit)}  "
                             f"(start {_g(e.start)}, setup {_g(e.setup_value)}){flag}")
        for c in j.result.combinations:
            if c.get("value") is not None:
                lines.append(f"  {c['name']:26s} {pm(c['value'], c.get('stderr'))}  ({c['description']})")
        ident = j.identifiability
        parts = []
        for key, label in (("determined", "determined"), ("poorly_determined", "poorly determined"),
                           ("not_separable", "not separable")):
            if ident[key]:
                parts.append(f"{label}: " + ", ".join(
                    _determined(n, j.parameters[n]) if key != "not_separable" else n for n in ident[key]))
        lines.append("  what the decays determine: " + "; ".join(parts))
        b, a, m = _mode_dict(j.setup_params), _mode_dict(j.result.params), j.measured or {}
        if b and a:
            lines.append(f"  piston mode: setup {_g(b['fn_hz'])} Hz / zeta {_g(b['zeta'])}; fitted {_g(a['fn_hz'])} Hz / "
                         f"zeta {_g(a['zeta'])}; measured {_g(m.get('fn_hz'))} Hz / zeta {_g(m.get('zeta'))}")
        return "\n".join(lines)


def _g(v, spec: str = ".4g") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _mode_dict(p: EngineParams) -> dict | None:
    m = fit.piston_mode(p)
    if m is None:
        return None
    return {"fn_hz": m.natural_frequency_hz, "zeta": m.damping_ratio, "fd_hz": m.damped_frequency_hz,
            "oscillatory": m.oscillatory}


def _estimates(fr: fit.FitResult, free: Sequence[str], params: Mapping[str, fit.Parameter],
               p_setup: EngineParams) -> dict[str, ParameterEstimate]:
    out = {}
    for i, n in enumerate(free):
        par = params[n]
        value, se = float(fr.values[i]), float(fr.stderr[i])
        rel = fr.relative_stderr(i)
        if n in fr.not_separable:
            status, reason, value_out, se_out = "not separable", fr.not_separable[n], None, None
        else:
            status = "poorly determined" if rel > fit.POORLY else "determined"
            reason, value_out, se_out = None, value, se
        out[n] = ParameterEstimate(n, value_out, se_out, float(fr.start[i]), float(par.get(p_setup)), par.unit,
                                   par.description, status, rel if math.isfinite(rel) and value_out is not None else None,
                                   float(fr.variance_inflation[i]), reason)
    return out


def _determined(name: str, e) -> str:
    """``name (relative stderr 0.17 %)``; for a parameter fitted near zero (judged by the size at
    which it matters to the decays, not by its ratio to zero) what that size is."""
    rel = e.relative_stderr
    if rel is None or e.stderr is None or e.value is None:
        return name
    size = e.stderr / rel if rel > 0 else None
    if size is not None and size > 1.01 * abs(e.value):
        return f"{name} (stderr {rel * 100:.2g} % of {with_unit(f'{size:.2g}', e.unit)}, the size at which it matters)"
    return f"{name} (relative stderr {rel * 100:.2g} %)"


# --- inputs --------------------------------------------------------------------------------------

def _run_name(run) -> str:
    return str(getattr(run, "path", None) or getattr(run, "name", None) or "run")


def _setup_for(run, setup):
    from ..setupfile import Setup, load_setup, parse_setup
    if isinstance(setup, Setup):
        return setup, setup.name
    if setup is not None:
        return load_setup(setup)[0], str(setup)
    text = getattr(run, "setup_text", None)
    if not text:
        raise UserError(f"{_run_name(run)}: fitting the engine needs a setup, and this input stores none "
                        f"(give the setup file)")
    where = f"{_run_name(run)}:/setup"
    return parse_setup(text, where), where


def _setup_value(section, key: Sequence[str]) -> float:
    """The value at a registry key path under a setup's ``engine`` section."""
    for part in key:
        section = getattr(section, part)
    return float(section)


def _scale_to_metres(name: str, units: str, run) -> float:
    u = (units or "").strip()
    if u not in LENGTH_UNITS:
        raise UserError(f"{_run_name(run)}: channel '{name}' is in {u or 'no unit'!r}, not a displacement: the engine "
                        f"model is fitted to a displacement in metres (calibrate the probe channel first)")
    return LENGTH_UNITS[u]


@dataclass(frozen=True)
class _Window:
    decay: fit.Decay
    t0_s: float  # channel time of the window's first sample
    measured: dict
    start_estimate: dict
    own_estimate: dict
    noise_std: float


def _windows(run, name: str, ch_result, max_window_s: float) -> list[_Window]:
    """Each free decay of one channel as a fit window: from its release to where it sinks into the noise."""
    ch = run.channels[name]
    scale = _scale_to_metres(name, getattr(ch_result, "units", getattr(ch, "units", "")), run)
    fs = float(ch.sample_rate_hz)
    t0 = float(getattr(ch, "t0_s", 0.0))
    plucks = [float(e.time_s) for e in getattr(run, "events", None) or () if getattr(e, "kind", "") == "pluck"]
    out = []
    for i, dec in enumerate(ch_result.decays):
        i0 = max(0, int(math.ceil((dec.t_start_s - t0) * fs - 1e-9)))
        # A pluck released within half a second of that start is where the decay really starts:
        # the finger held the piston (and nothing had moved the displacer) until then.
        near = [int(math.ceil((tp - t0) * fs - 1e-9)) for tp in plucks if abs((tp - t0) * fs - i0) < 0.5 * fs]
        if near:
            i0 = max(0, min(near, key=lambda k: abs(k - i0)))
        end = len(ch) if dec.t_end_s is None else int(round((dec.t_end_s - t0) * fs))
        i1 = min(end, i0 + int(max_window_s * fs), len(ch))
        if i1 - i0 < 16:
            continue
        x = np.asarray(ch.read(i0, i1), dtype=float) * scale
        noise = fit.window_noise(x, fs)
        x = x[:fit.window_end(x, fs, noise)]
        if x.size < 16:
            continue
        t = np.arange(x.size) / fs
        fn_own, zeta_own = fit.damped_sinusoid(t, x)
        fn, zeta, source_of = dec.fn_hz, dec.zeta, "identify's decay estimate"
        ok = (fn is not None and zeta is not None and math.isfinite(fn_own) and abs(fn / fn_own - 1) < 0.2
              and abs(zeta - zeta_own) < 0.3 * abs(zeta_own) + 0.02)
        if not ok and math.isfinite(fn_own):
            fn, zeta = fn_own, zeta_own
            source_of = ("own damped-sinusoid fit (identify's estimate disagreed)" if dec.fn_hz is not None
                         else "own damped-sinusoid fit")
        if fn is None or not math.isfinite(fn):
            continue
        label = f"{name} decay {i} ({t0 + i0 / fs:.3f} s)"
        x_p0, v_p0, off = fit.sinusoid_state(t, x, fn, zeta)
        measured = {"zeta": dec.zeta, "zeta_stderr": getattr(dec, "zeta_stderr", None), "fn_hz": dec.fn_hz,
                    "fn_stderr_hz": getattr(dec, "fn_stderr_hz", None)}
        out.append(_Window(fit.Decay(t, x, label, x_p0, v_p0, off), t0 + i0 / fs, measured,
                           {"fn_hz": fn, "zeta": zeta, "from": source_of}, {"fn_hz": fn_own, "zeta": zeta_own}, noise))
    return out


def _curves(fr: fit.FitResult, windows: Sequence[_Window]) -> tuple[FitCurve, ...]:
    return tuple(FitCurve(w.decay.label, w.t0_s + w.decay.t, w.decay.x, m) for w, m in zip(windows, fr.model))


def fit_engine(run, result, setup=None, channels: Sequence[str] | None = None,
               max_window_s: float = MAX_WINDOW_S) -> EngineFit:
    """Fit the engine model to every free decay of an identified run.

    Parameters
    ----------
    run : Run or path
        The run (``fl.open_run(...)``: its ``channels``, ``events`` and stored setup), or its path.
    result : identify result
        ``fl.identify(run)``; this reads ``result.channels[NAME].decays[i].t_start_s``, ``.t_end_s``,
        ``.fn_hz``, ``.zeta`` and ``result.channels[NAME].units``.
    setup : Setup or path, optional
        The setup whose engine is fitted (default: the one stored in the run). Its ``fit.free``
        lists the fitted parameters.
    channels : sequence of str, optional
        Channels to fit (default: every channel with decays).
    max_window_s : float
        Longest window fitted per decay, s.

    Returns
    -------
    EngineFit
        Parameters with standard errors, R^2, residual RMS, identifiability; ``to_dict()``.

    Raises
    ------
    UserError
        No setup, a channel that is not a displacement, or no free decay to fit.

    Examples
    --------
    A decay made by config2's engine itself, and a stand-in for the identify result:

    >>> import numpy as np, fpse_lab as fl
    >>> from types import SimpleNamespace as NS
    >>> from fpse_lab.analysis.channel import ArrayChannel
    >>> from fpse_lab.model import engine
    >>> from fpse_lab.setupfile import load_setup
    >>> setup, text = load_setup("configs/config2.yaml")
    >>> t = np.arange(1200) / 400.0
    >>> x = engine.simulate(engine.engine_params(setup.engine), t, (0.0, 0.0, 2e-3, 0.0))[2]
    >>> run = NS(channels={"x_p": ArrayChannel("x_p", "m", 400.0, x)}, events=[], setup_text=text)
    >>> decay = NS(t_start_s=0.0, t_end_s=3.0, fn_hz=5.6, zeta=0.21)
    >>> fit = fl.fit_engine(run, NS(channels={"x_p": NS(units="m", decays=[decay])}))
    >>> round(fit.parameters["gas_stiffness_factor"].value, 4), fit.r2 > 0.9999
    (0.295, True)
    """
    if isinstance(run, (str, Path)):
        from ..runs.source import open_source
        with open_source(run) as source:
            return fit_engine(source, result, setup, channels, max_window_s)
    setup_obj, where = _setup_for(run, setup)
    p_setup = engine.engine_params(setup_obj.engine)
    factors = {n: _setup_value(setup_obj.engine, reg.key) for n, reg in PARAMETERS.items() if reg.mapping == "factor"}
    params = fit.parameters(p_setup, factors)
    free = list(setup_obj.fit.free)
    names = list(result.channels) if channels is None else list(channels)
    fits: dict[str, ChannelFit] = {}
    for name in names:
        ch_result = result.channels.get(name) if hasattr(result.channels, "get") else result.channels[name]
        if ch_result is None:
            raise UserError(f"{_run_name(run)}: no channel '{name}' in the identify result")
        if not ch_result.decays:
            continue
        windows = _windows(run, name, ch_result, max_window_s)
        if not windows:
            continue
        singles = []
        for w in windows:
            start = fit.start_values(p_setup, free, params, w.start_estimate["fn_hz"], w.start_estimate["zeta"])
            fr = fit.fit_decays(p_setup, [w.decay], free, params, start)
            singles.append(DecayFit(w.decay.label, fr, _estimates(fr, free, params, p_setup), p_setup, w.measured,
                                    _curves(fr, [w]), (w.t0_s, w.t0_s + w.decay.t.size / run.channels[name].sample_rate_hz),
                                    w.noise_std, w.start_estimate, w.own_estimate))
        if len(windows) > 1:  # joint fit, started from the best single fit
            best = max(singles, key=lambda d: d.r2).result
            decs = [fit.Decay(w.decay.t, w.decay.x, w.decay.label, *(s.result.values[len(free) + k] for k in range(3)))
                    for w, s in zip(windows, singles)]
            fr = fit.fit_decays(p_setup, decs, free, params, best.params)
            meas = [w.measured for w in windows]
            measured = {k: float(np.mean([m[k] for m in meas])) if all(m.get(k) is not None for m in meas) else None
                        for k in ("zeta", "fn_hz")}
            joint = DecayFit(f"{name} joint", fr, _estimates(fr, free, params, p_setup), p_setup, measured,
                             _curves(fr, windows))
        else:
            joint = singles[0]
        fits[name] = ChannelFit(tuple(singles), joint)
    if not fits:
        raise UserError(f"{_run_name(run)}: no free decay to fit the engine model to (identify found none)")
    return EngineFit(_run_name(run), where, setup_obj.name, tuple(free), fits, p_setup.t_h - 273.15)
