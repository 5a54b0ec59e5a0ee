"""``fl.stability``: the engine model's modes, Hopf points and onset of self-oscillation for a setup.

What it computes (the model's pure parts do the work; this module picks, names and words it):

1. **Equilibrium** (eq. 4.4-4.5): each magnet gap carries its piston's weight at P = P_m; the
   residual of the full equations at rest is reported as a check.
2. **Linearisation and modes** (``model.linear``): Jacobian, eigenvalues, each mode's natural
   frequency, damping ratio and growth-rate budget (own losses + gas drive).
3. **Hopf points** (``model.scans``, with the one crossing finder ``model.hopf``) in the hot-end
   temperature, the load damping and the diameter of a displacer rod (beyond the printed model).
   A block-triangular Jacobian (turbulent friction, no rod) has none, and the report says why.
4. **First Lyapunov coefficient** at each Hopf point (``model.lyapunov``) and the cycle
   amplitudes its normal form predicts.
5. **Onset**: ``onset_c``, the lowest hot-end temperature (degC) at which the linearised model
   self-oscillates, or None when it does not between the cold-end temperature and
   ``VALID_HOT_MAX_C`` (the range the model is valid for, see below).
6. **Sweeps** (:class:`Sweep`): the modes and Hopf points over one parameter (a root locus).

The model is valid up to ``VALID_HOT_MAX_C`` = 800 C: the lab rig's cylinder is borosilicate
glass, which softens at about 820 C, and above that the air properties of the model (Martini's
viscosity correlation, an ideal gas at the rig's pressure) are extrapolated. The Hopf scan itself
runs to T_k + 10^4 K, so that ``hopf.hot_temperature_k`` still says whether a Hopf point exists at
all; ``onset_c`` only counts the valid range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import UserError
from ..jsonio import plain
from ..model import engine, linear, lyapunov, magnetic, scans
from ..model.engine import EngineParams
from ..model.hopf import NEUTRAL
from ..model.linear import Mode
from ..parameters import PARAMETERS

CELSIUS = 273.15
VALID_HOT_MAX_C = 800.0  # the highest hot-end temperature the model is valid for (module docstring)
SWEEP_MAX_POINTS = 10000


# --- sweeps ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sweep:
    """One parameter swept over ``n`` values from ``lo`` to ``hi`` (linear, or geometric with ``log``).

    ``parameter`` is a name of the parameter registry (``fpse_lab.parameters.PARAMETERS``, e.g.
    ``hot_temperature_k``, ``linear_damping``), a setup key path under ``engine`` (e.g.
    ``engine.load.linear_damping_n_s_per_m``) or a bare setup key that occurs once under
    ``engine``. :meth:`parse` reads the command line's ``PARAM=LO:HI:N[:log]``.

    Parameters
    ----------
    parameter : str
        What to sweep.
    lo, hi : float
        First and last value, in the parameter's unit.
    n : int
        Number of values, 2 to 10000.
    log : bool
        Geometric spacing (lo, hi > 0).
    text : str, optional
        How the sweep was written (default ``PARAM=LO:HI:N``); error messages quote it.
    source : str
        Who gave it, for error messages (``"--sweep"`` on the command line).

    Raises
    ------
    UserError
        An unknown parameter, non-finite or equal ends, n out of range, a log sweep through 0.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> s = fl.Sweep("hot_temperature_k", 300.0, 700.0, 9)
    >>> s.values[:3].tolist(), s.key
    ([300.0, 350.0, 400.0], 'engine.hot_temperature_k')
    >>> fl.Sweep.parse("linear_damping=0.1:10:3:log").values.tolist()
    [0.1, 1.0, 10.0]
    """

    parameter: str
    lo: float
    hi: float
    n: int
    log: bool = False
    text: str = field(default="", compare=False)
    source: str = field(default="sweep", compare=False, repr=False)
    path: tuple[str, ...] = field(default=(), init=False, compare=False, repr=False)  # setup key under engine

    def __post_init__(self) -> None:
        if not self.text:
            object.__setattr__(self, "text", f"{self.parameter}={self.lo:g}:{self.hi:g}:{self.n}"
                                             + (":log" if self.log else ""))
        lo, hi = float(self.lo), float(self.hi)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
            raise UserError(f"{self.label}: LO and HI must be finite and different")
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or not 2 <= self.n <= SWEEP_MAX_POINTS:
            raise UserError(f"{self.label}: N must be a whole number between 2 and {SWEEP_MAX_POINTS}, got {self.n!r}")
        if self.log and (lo <= 0 or hi <= 0):
            raise UserError(f"{self.label}: a log sweep needs LO and HI > 0")
        if not self.parameter:
            raise UserError(f"{self.label}: no parameter name")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "path", _resolve(self.parameter, self.label))

    @property
    def label(self) -> str:
        """How error messages name this sweep, e.g. ``--sweep 'x=1:2:3'``."""
        return f"{self.source} {self.text!r}"

    @property
    def values(self) -> np.ndarray:
        """The swept values."""
        return np.geomspace(self.lo, self.hi, self.n) if self.log else np.linspace(self.lo, self.hi, self.n)

    @property
    def key(self) -> str:
        """The setup key it sets (``engine.…``), or the registry's description of a derived name."""
        if self.path:
            return "engine." + ".".join(self.path)
        return "hot_temperature_k = cold_temperature_k + value"  # temperature_difference_k, the one derived name

    @classmethod
    def parse(cls, text: str, source: str = "sweep") -> "Sweep":
        """A sweep from ``PARAM=LO:HI:N`` or ``PARAM=LO:HI:N:log``; UserError naming ``source`` and the text."""
        where = f"{source} {text!r}"
        if not isinstance(text, str) or text.count("=") != 1:
            raise UserError(f"{where}: expected PARAM=LO:HI:N, e.g. hot_temperature_k=300:900:61")
        name, spec = (s.strip() for s in text.split("="))
        parts = spec.split(":")
        log = len(parts) == 4 and parts[3].strip().lower() == "log"
        if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
            raise UserError(f"{where}: expected PARAM=LO:HI:N (or PARAM=LO:HI:N:log)")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise UserError(f"{where}: LO and HI must be numbers") from None
        try:
            n = int(parts[2])
        except ValueError:
            raise UserError(f"{where}: N must be a whole number, got {parts[2]!r}") from None
        return cls(name, lo, hi, n, log, text=text, source=source)


def _engine_fields():
    from ..setupfile import Engine
    return Engine


def _float_paths(model, prefix=()):
    for key, fld in model.model_fields.items():
        ann = fld.annotation
        if hasattr(ann, "model_fields"):
            yield from _float_paths(ann, prefix + (key,))
        elif ann is float or "float" in str(ann):
            yield prefix + (key,)


def _resolve(name: str, label: str) -> tuple[str, ...]:
    """The setup key path under ``engine`` of a sweep's parameter (() for a derived name)."""
    if name in PARAMETERS:
        return PARAMETERS[name].key
    paths = list(_float_paths(_engine_fields()))
    parts = tuple(name.split("."))
    if parts and parts[0] == "engine":
        parts = parts[1:]
    if parts in paths:
        return parts
    hits = [path for path in paths if path[-1] == name]
    if len(hits) == 1:
        return hits[0]
    known = ", ".join(PARAMETERS)
    raise UserError(f"{label}: unknown parameter {name!r} (one of {known}, or a setup key such as "
                    f"engine.load.linear_damping_n_s_per_m)")


class _SetupEngine:
    """EngineParams of a setup with one engine key changed, validated like the setup file."""

    def __init__(self, setup):
        self.setup = setup
        self.base = setup.engine.model_dump()

    def params(self, sweep: Sweep | None = None, value: float = 0.0) -> EngineParams:
        from pydantic import ValidationError
        if sweep is None:
            return engine.engine_params(self.setup.engine)
        data = _deep_copy(self.base)
        if sweep.parameter == "temperature_difference_k":
            data["hot_temperature_k"] = data["cold_temperature_k"] + float(value)
        else:
            node = data
            for key in sweep.path[:-1]:
                node = node[key]
            node[sweep.path[-1]] = float(value)
        try:
            cfg = _engine_fields().model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err["loc"])
            raise UserError(f"{sweep.label}: engine.{where} = {float(value)!r}: {err['msg']}") from None
        return engine.engine_params(cfg)


def _deep_copy(d):
    return {k: _deep_copy(v) if isinstance(v, dict) else (list(v) if isinstance(v, list) else v) for k, v in d.items()}


# --- result objects ------------------------------------------------------------------------------

def _c(z: complex) -> dict:
    return {"re": float(z.real), "im": float(z.imag)}


def _mode_dict(m: Mode) -> dict:
    return {
        "name": m.name,
        "oscillatory": m.oscillatory,
        "eigenvalue": _c(m.eigenvalue),
        "natural_frequency_hz": m.natural_frequency_hz,
        "damped_frequency_hz": m.damped_frequency_hz,
        "damping_ratio": m.damping_ratio,
        "growth_rate_per_s": m.growth_rate,
        "displacer_share": m.displacer_share,
        "growth_budget_per_s": m.budget,
    }


@dataclass(frozen=True)
class Equilibrium:
    """The rest state (eq. 4.4-4.5) and the linear forces about it."""

    displacer_gap_m: float
    piston_gap_m: float
    pressure_pa: float
    schmidt_a_per_m: float
    schmidt_b_per_m: float
    residual_m_s2: float  # largest acceleration of the full equations at rest (a check: ~0)
    stiffness_n_per_m: Mapping[str, float]  # displacer_magnet, displacer_total, piston_magnet, piston_gas, ...
    coupling: Mapping[str, float]
    damping_n_s_per_m: Mapping[str, float]

    @classmethod
    def of(cls, p: EngineParams) -> "Equilibrium":
        k = engine.linear_stiffness(p)
        a, b = p.schmidt_ab()
        c = linear.linear_damping(p)
        return cls(
            p.z_d0, p.z_p0, p.p_m, a, b, float(np.max(np.abs(engine.make_rhs(p)(0.0, np.zeros(4))))),
            {"displacer_magnet": magnetic.pair_stiffness(p.z_d0, p.c_mag_d, p.t_mag_d),
             "displacer_total": float(k[0, 0]),
             "piston_magnet": magnetic.pair_stiffness(p.z_p0, p.c_mag_p, p.t_mag_p),
             "piston_gas": p.phi * p.a_p * p.p_m * a,
             "piston_extra": p.k_x,
             "piston_total": float(k[1, 1])},
            {"displacer_to_piston_n_per_m": float(-k[1, 0]),  # force on the piston per m of displacer
             "piston_to_displacer_n_per_m": float(-k[0, 1]),  # rod: force on the displacer per m of piston
             "piston_to_displacer_n_s_per_m": float(-c[0, 1])},  # laminar loss: per m/s of piston
            {"displacer": float(c[0, 0]), "piston": float(c[1, 1])},
        )

    def to_dict(self) -> dict:
        return {"displacer_gap_m": self.displacer_gap_m, "piston_gap_m": self.piston_gap_m,
                "pressure_pa": self.pressure_pa, "schmidt_a_per_m": self.schmidt_a_per_m,
                "schmidt_b_per_m": self.schmidt_b_per_m, "residual_m_s2": self.residual_m_s2,
                "stiffness_n_per_m": dict(self.stiffness_n_per_m), "coupling": dict(self.coupling),
                "damping_n_s_per_m": dict(self.damping_n_s_per_m)}


@dataclass(frozen=True)
class LyapunovResult:
    """The first Lyapunov coefficient at a Hopf point and the cycle its normal form predicts."""

    l1: float
    l1_units: str
    omega_rad_s: float
    nonsmooth_coefficient: float
    nonsmooth_exponent: float
    normal_form: str
    onset: str  # "supercritical", "subcritical" or "degenerate"
    amplitude_ratio_piston_to_displacer: float | None
    reference_growth_rate_per_s: float
    reference_parameter_distance: float | None
    cycle_amplitude_past_onset_m: float | None
    threshold_amplitude_before_onset_m: float | None
    local_validity_m: float
    explanation: str

    def to_dict(self) -> dict:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


def _lyapunov(p: EngineParams, slope: float | None = None, value: float | None = None) -> LyapunovResult | dict:
    """l1, the non-smooth term and what they predict for the cycle near the Hopf point.

    The cycle amplitudes are evaluated 1 % of the parameter (``value``, whose growth rate
    changes at ``slope`` per unit) past and before the Hopf point.
    """
    try:
        ly = lyapunov.engine_lyapunov(p)
    except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
        return {"error": str(exc)}
    big = "displacer" if abs(ly.q[0]) >= abs(ly.q[2]) else "piston"
    w, k, e, l1 = ly.omega, ly.nonsmooth, ly.nonsmooth_exponent or 2.0, ly.l1
    sigma = abs(slope * 0.01 * value) if slope and value else 1e-3 * w
    valid = 0.1 * lyapunov.length_scale(p)  # amplitudes beyond this are outside the local analysis
    past = [(2 * r, st) for r, st in lyapunov.cycles(sigma, k, e, w * l1)]
    before = [(2 * r, st) for r, st in lyapunov.cycles(-sigma, k, e, w * l1)]
    stable_past = next((a for a, st in past if st), None)
    threshold = next((a for a, st in before if not st), None)
    where = f" 1 % past it (sigma = {sigma:.2g} 1/s)" if slope and value else f" at sigma = {sigma:.2g} 1/s past it"
    lead = (f"K = {k:.3g} (head loss, order rho^{e:.2g})" if k else "no non-smooth term") + f", l1 = {l1:.3g}"
    if ly.onset == "supercritical":
        txt = f"{lead}: a small stable cycle"
        if stable_past is not None:
            txt += f" of {stable_past:.2g} m{where}"
        if k < 0 and l1 > 0:
            rf = -k / (2 * w * l1)
            txt += (f"; it folds at {2 * rf:.2g} m ({k * k / (4 * w * l1):.2g} 1/s past the onset), "
                    f"beyond which the engine jumps to a large oscillation")
    elif ly.onset == "subcritical":
        txt = f"{lead}: no small stable cycle, the rest state loses stability to a jump"
        if threshold is not None:
            txt += f"; a pluck larger than {threshold:.2g} m already grows{where.replace('past', 'before')}"
        if k > 0 and l1 < 0:
            txt += f"; it jumps to a cycle of about {2 * k / (w * -l1):.2g} m (the cubic term saturates it)"
    else:
        txt = f"{lead}: degenerate (higher-order terms decide)"
    if (stable_past or 0) > valid or (threshold or 0) > valid:
        txt += f" (amplitudes above {valid:.2g} m are beyond this local analysis: the forces are no longer weakly nonlinear)"
    return LyapunovResult(
        l1, f"1/m^2, eigenvector normalised so that 2 rho is the {big}'s amplitude in m", w, k,
        ly.nonsmooth_exponent, "d rho/dt = sigma rho + K rho^e + w l1 rho^3, 2 rho = amplitude of the " + big,
        ly.onset, float(abs(ly.q[2]) / abs(ly.q[0])) if abs(ly.q[0]) else None, sigma,
        sigma / abs(slope) if slope else None, stable_past, threshold, valid, txt)


@dataclass(frozen=True)
class HopfResult:
    """The Hopf point of one scan (hot-end temperature, load damping or rod diameter), or why none."""

    parameter: str
    found: bool
    reason: str = ""  # why none was found
    value: float = math.nan  # the fields up to static_instability_there are set when found
    frequency_hz: float = math.nan
    mode: str = ""
    unstable: str = ""  # "above" or "below" the value
    growth_rate_slope: float = math.nan
    static_instability_there: bool = False
    temperature_difference_k: float | None = None  # hot-end scan only
    tec_max_k: float | None = None
    within_tec_limit: bool | None = None
    lyapunov: LyapunovResult | dict | None = None
    setup_value: float | None = None
    self_oscillating_intervals: tuple[tuple[float | None, float | None], ...] | None = None
    note: str | None = None
    growth_rate_at_max_per_s: float | None = None  # hot-end scan, none found
    growth_rate_without_load_per_s: float | None = None  # damping scan, none found

    def to_dict(self) -> dict:
        if not self.found:
            out: dict[str, Any] = {"found": False, "reason": self.reason}
            for key in ("growth_rate_at_max_per_s", "growth_rate_without_load_per_s"):
                if getattr(self, key) is not None:
                    out[key] = getattr(self, key)
            if self.self_oscillating_intervals is not None:
                out["self_oscillating_intervals"] = [list(s) for s in self.self_oscillating_intervals]
            return out
        out = {"found": True, "parameter": self.parameter, "value": self.value, "frequency_hz": self.frequency_hz,
               "mode": self.mode, "unstable": self.unstable, "growth_rate_slope": self.growth_rate_slope,
               "static_instability_there": self.static_instability_there}
        if self.temperature_difference_k is not None:
            out["temperature_difference_k"] = self.temperature_difference_k
            if self.tec_max_k is not None:
                out["tec_max_k"] = self.tec_max_k
                out["within_tec_limit"] = self.within_tec_limit
        out["lyapunov"] = plain(self.lyapunov)
        if self.setup_value is not None:
            out["setup_value"] = self.setup_value
        if self.self_oscillating_intervals is not None:
            out["self_oscillating_intervals"] = [list(s) for s in self.self_oscillating_intervals]
        if self.note is not None:
            out["note"] = self.note
        return out


def _found(c: scans.EngineCrossing, p_at: EngineParams, **extra) -> HopfResult:
    return HopfResult(c.parameter, True, value=c.value, frequency_hz=c.frequency_hz, mode=c.mode, unstable=c.onset,
                      growth_rate_slope=c.speed_per_s, static_instability_there=c.static_unstable,
                      lyapunov=_lyapunov(p_at, c.speed_per_s, c.value), **extra)


@dataclass(frozen=True)
class SweepHopf:
    """A Hopf point found between two values of a sweep."""

    value: float
    frequency_hz: float
    mode: str
    unstable: str
    lyapunov: LyapunovResult | dict

    def to_dict(self) -> dict:
        return {"value": self.value, "frequency_hz": self.frequency_hz, "mode": self.mode, "unstable": self.unstable,
                "lyapunov": plain(self.lyapunov)}


@dataclass(frozen=True)
class ModeCurves:
    """The named modes over the values of one parameter (NaN where a mode is not oscillatory)."""

    parameter: str
    unit: str
    values: np.ndarray
    natural_frequency_hz: Mapping[str, np.ndarray]  # mode name -> per value
    damping_ratio: Mapping[str, np.ndarray]
    growth_rate_per_s: Mapping[str, np.ndarray]

    @classmethod
    def of(cls, parameter: str, unit: str, values, modes_at) -> "ModeCurves":
        """From ``modes_at(value) -> modes`` at each of ``values``."""
        values = np.asarray(values, dtype=float)
        out: dict[str, dict[str, list]] = {k: {"displacer": [], "piston": []} for k in ("fn", "zeta", "rate")}
        for v in values:
            mds = {m.name: m for m in modes_at(v) if m.oscillatory}
            for name in ("displacer", "piston"):
                m = mds.get(name)
                out["fn"][name].append(m.natural_frequency_hz if m else np.nan)
                out["zeta"][name].append(m.damping_ratio if m else np.nan)
                out["rate"][name].append(m.growth_rate if m else np.nan)
        arr = {k: {n: np.array(v) for n, v in d.items()} for k, d in out.items()}
        return cls(parameter, unit, values, arr["fn"], arr["zeta"], arr["rate"])


@dataclass(frozen=True)
class SweepResult:
    """Modes and Hopf points over one :class:`Sweep` (a root locus)."""

    sweep: Sweep
    modes: tuple[tuple[Mode, ...], ...]  # per value
    eigenvalues: tuple[tuple[complex, ...], ...]  # per value, all four, sorted by -Im then Re
    hopf_points: tuple[SweepHopf, ...]

    @property
    def values(self) -> np.ndarray:
        return self.sweep.values

    @property
    def max_growth_rate_per_s(self) -> np.ndarray:
        return np.array([max(m.growth_rate for m in mds) for mds in self.modes])

    @property
    def curves(self) -> ModeCurves:
        """Each named mode over the sweep's values."""
        unit = PARAMETERS[self.sweep.parameter].unit if self.sweep.parameter in PARAMETERS else ""
        by_value = dict(zip(self.values.tolist(), self.modes))
        return ModeCurves.of(self.sweep.parameter, unit, self.values, lambda v: by_value[float(v)])

    def to_dict(self) -> dict:
        return {
            "text": self.sweep.text,
            "parameter": self.sweep.parameter,
            "key": self.sweep.key,
            "values": self.values.tolist(),
            "eigenvalues": [[_c(z) for z in zs] for zs in self.eigenvalues],
            "max_growth_rate_per_s": self.max_growth_rate_per_s.tolist(),
            "natural_frequency_hz": [[{"mode": m.name, "oscillatory": m.oscillatory, "hz": m.natural_frequency_hz}
                                      for m in mds] for mds in self.modes],
            "damping_ratio": [[{"mode": m.name, "oscillatory": m.oscillatory, "zeta": m.damping_ratio} for m in mds]
                              for mds in self.modes],
            "hopf_points": [h.to_dict() for h in self.hopf_points],
        }


def _sweep(model: _SetupEngine, sw: Sweep) -> SweepResult:
    def make(v):
        return model.params(sw, v)

    mds, eig = [], []
    for v in sw.values:
        p = make(v)
        mds.append(tuple(linear.modes(p)))
        w = np.linalg.eigvals(linear.jacobian(p))
        eig.append(tuple(complex(z) for z in sorted(w, key=lambda z: (-z.imag, z.real))))
    hopf = tuple(SweepHopf(c.value, c.frequency_hz, c.mode, c.onset, _lyapunov(make(c.value), c.speed_per_s, c.value))
                 for c in scans.engine_crossings(make, sw.values, sw.parameter))
    return SweepResult(sw, tuple(mds), tuple(eig), hopf)


@dataclass(frozen=True)
class StabilityResult:
    """Everything ``fpse-lab stability`` prints; ``to_dict()`` is its ``--json``.

    Attributes
    ----------
    setup : str
        The setup's name.
    params : EngineParams
        The engine analysed.
    onset_c : float or None
        The lowest hot-end temperature (degC) at which the linearised model self-oscillates;
        None when it does not in ``onset_range_c``, the range the model is valid for.
    modes : tuple of Mode
        The linearised engine's modes at the setup's hot-end temperature.
    hopf : mapping of str to HopfResult
        Hopf points in ``hot_temperature_k``, ``linear_damping`` and ``rod_diameter``.
    sweeps : tuple of SweepResult
    curves : mapping of str to ModeCurves
        The modes over the hot-end temperature (degC, over the range that matters: cold end to
        the TEC's limit, the onset or the setup's T_h) and the load damping, for the figure.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> study = fl.stability(fl.load_setup("configs/config2.yaml"))
    >>> study.onset_c is None, [(m.name, round(m.natural_frequency_hz, 2)) for m in study.modes if m.oscillatory]
    (True, [('piston', 5.6), ('displacer', 3.11)])
    """

    setup: str
    params: EngineParams
    magnet_convention: str
    tec_max_k: float | None
    equilibrium: Equilibrium
    jacobian: np.ndarray
    modes: tuple[Mode, ...]
    verdict: str
    reasons: tuple[str, ...]
    hopf: Mapping[str, HopfResult]
    static_instability: scans.StaticInstability | None
    sweeps: tuple[SweepResult, ...]
    onset_c: float | None
    onset_range_c: tuple[float, float]
    curves: Mapping[str, ModeCurves]
    plot: str | None = None

    @property
    def hot_temperature_k(self) -> float:
        return self.params.t_h

    @property
    def cold_temperature_k(self) -> float:
        return self.params.t_k

    @property
    def hot_end_c(self) -> float:
        """The setup's hot-end temperature, degC."""
        return self.params.t_h - CELSIUS

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.jacobian)

    @property
    def block_triangular(self) -> bool:
        return linear.is_block_triangular(self.params)

    @property
    def max_growth_rate_per_s(self) -> float:
        return max(m.growth_rate for m in self.modes)

    @property
    def _lam_abs(self) -> float:
        return max(abs(m.eigenvalue) for m in self.modes)

    @property
    def stable(self) -> bool:
        """Every free motion decays."""
        return bool(self.max_growth_rate_per_s < -NEUTRAL * self._lam_abs)

    @property
    def self_oscillates(self) -> bool:
        """An eigenvalue pair grows: the rest state is unstable to an oscillation."""
        g = max((m.growth_rate for m in self.modes if m.oscillatory), default=-math.inf)
        return bool(g > NEUTRAL * self._lam_abs)

    def to_dict(self) -> dict:
        """Plain JSON values: what ``fpse-lab stability --json`` prints."""
        p = self.params
        out = {
            "setup": self.setup,
            "model": {
                "equations": "thesis eq. 4.2-4.3 with F = 1 - a x_p + b x_d of deviations from mid-stroke (eq. 2.24)",
                "friction_model": p.friction_model,
                "magnet_convention": self.magnet_convention,
                "hot_temperature_k": p.t_h,
                "cold_temperature_k": p.t_k,
                "temperature_difference_k": p.t_h - p.t_k,
                "tec_max_k": self.tec_max_k,
                "block_triangular": self.block_triangular,
            },
            "equilibrium": self.equilibrium.to_dict(),
            "jacobian": self.jacobian.tolist(),
            "eigenvalues": [_c(complex(z)) for z in self.eigenvalues],
            "modes": [_mode_dict(m) for m in self.modes],
            "max_growth_rate_per_s": self.max_growth_rate_per_s,
            "stable": self.stable,
            "self_oscillates": self.self_oscillates,
            "verdict": self.verdict,
            "hopf": {k: h.to_dict() for k, h in self.hopf.items()},
            "reasons": list(self.reasons),
            "sweeps": [s.to_dict() for s in self.sweeps],
            "plot": self.plot,
            "onset_c": self.onset_c,
            "onset_range_c": list(self.onset_range_c),
        }
        if self.static_instability is not None:
            s = self.static_instability
            out["static_instability"] = {"unstable_at_lowest": s.unstable_at_lowest,
                                         "unstable_at_highest": s.unstable_at_highest, "edges_k": list(s.edges_k)}
        return plain(out)

    def text(self) -> str:
        """The result as a short, readable text (``fpse-lab stability`` without --json)."""
        p, eq = self.params, self.equilibrium
        k = eq.stiffness_n_per_m
        lines = [f"stability of {self.setup}: T_h = {p.t_h:.1f} K, T_k = {p.t_k:.1f} K "
                 f"(dT = {p.t_h - p.t_k:.1f} K), friction {p.friction_model}",
                 f"equilibrium: magnet gaps displacer {eq.displacer_gap_m * 1e3:.2f} mm, piston "
                 f"{eq.piston_gap_m * 1e3:.2f} mm at P = P_m = {eq.pressure_pa:.0f} Pa (residual {eq.residual_m_s2:.1e} m/s^2)",
                 f"stiffness (N/m): displacer {k['displacer_total']:.4g} (magnet {k['displacer_magnet']:.4g}); piston "
                 f"{k['piston_total']:.4g} = magnet {k['piston_magnet']:.4g} + gas {k['piston_gas']:.4g} + extra "
                 f"{k['piston_extra']:.4g}",
                 "modes:"]
        for m in self.modes:
            lam = m.eigenvalue
            lines.append(f"  {m.name:9s} lambda = {lam.real:+.4g} {lam.imag:+.4g}i 1/s   f_n = "
                         f"{m.natural_frequency_hz:.4g} Hz  zeta = {m.damping_ratio:.4g}")
        lines.append(f"verdict: {self.verdict}")
        lines += [f"  - {r}" for r in self.reasons]
        lo, hi = self.onset_range_c
        if self.onset_c is not None:
            lines.append(f"onset of self-oscillation (linearised model): hot end at {self.onset_c:.1f} C")
        else:
            lines.append(f"onset of self-oscillation (linearised model): none for a hot end from {lo:.0f} C to "
                         f"{hi:.0f} C (the range the model is valid for)")
        units = {"hot_temperature_k": "K", "linear_damping": "N s/m", "rod_diameter": "m"}
        labels = {"hot_temperature_k": "hot-end temperature", "linear_damping": "load damping",
                  "rod_diameter": "rod diameter"}
        for key, h in self.hopf.items():
            if h.found:
                ly = h.lyapunov
                onset = ly.onset if isinstance(ly, LyapunovResult) else None
                why = ly.explanation if isinstance(ly, LyapunovResult) else ly.get("error") if ly else None
                lines.append(f"Hopf point in {labels[key]}: {h.value:.5g} {units[key]}, {h.frequency_hz:.4g} Hz "
                             f"({h.mode} mode); onset {onset}: {why}")
            else:
                lines.append(f"Hopf point in {labels[key]}: none ({h.reason})")
        for sw in self.sweeps:
            g = sw.max_growth_rate_per_s
            lines.append(f"sweep {sw.sweep.text}: max growth rate {g.min():.4g} ... {g.max():.4g} 1/s; "
                         + (", ".join(f"Hopf at {h.value:.5g} ({h.unstable})" for h in sw.hopf_points)
                            or "no Hopf point"))
        if self.plot:
            lines.append(f"plot: {self.plot}")
        return "\n".join(lines)


# --- the analysis --------------------------------------------------------------------------------

def _hopf_analysis(p: EngineParams, tec_max_k: float | None) -> tuple[dict[str, HopfResult], scans.Scan | None]:
    """Hopf points in hot-end temperature, load damping and rod diameter, and the hot-end scan."""
    out: dict[str, HopfResult] = {}
    hot_scan = None
    if linear.is_block_triangular(p):
        reason = ("the displacer is not coupled back: with turbulent friction (dP ~ u|u|^0.8, eq. 2.33-2.35, as "
                  "printed) the pressure loss has no linear part and the pressure acts on both faces of the "
                  "displacer equally (no rod), so the Jacobian is block-triangular; the displacer's pair is fixed "
                  "by its magnet alone at every T_h and load damping, and no Hopf point exists"
                  if p.friction_model == "turbulent" else
                  "nothing couples the piston back to the displacer (no laminar loss, no rod)")
        out["hot_temperature_k"] = HopfResult("hot_temperature_k", False, reason)
        out["linear_damping"] = HopfResult("linear_damping", False, reason)
    else:
        hot_scan = scans.hot_temperature_scan(p)
        first = hot_scan.first("above")
        if first is not None:
            extra = {"temperature_difference_k": first.value - p.t_k, "self_oscillating_intervals": hot_scan.intervals}
            if tec_max_k is not None:
                extra.update(tec_max_k=tec_max_k, within_tec_limit=bool(first.value <= tec_max_k))
            out["hot_temperature_k"] = _found(first, hot_scan.make(first.value), **extra)
        else:
            top = float(hot_scan.values[-1])
            p_inf = hot_scan.make(top)
            g_inf = linear.growth_rate(p_inf)
            slow = max((m for m in linear.modes(p_inf) if m.oscillatory), key=lambda m: m.growth_rate)
            reason = (f"no Hopf point for T_k < T_h <= T_k + {scans.DT_MAX_K:.0f} K: the largest oscillatory growth "
                      f"rate stays {'negative' if g_inf < 0 else 'positive'} ({g_inf:.3g} 1/s at T_h = "
                      f"{top:.0f} K, where the {slow.name} mode's gas drive {slow.budget['gas_drive']:.3g} "
                      f"1/s is {abs(slow.budget['gas_drive'] / slow.budget['own_losses']):.2g} of its own losses)"
                      if slow.budget["own_losses"] else f"{top:.0f} K)")
            out["hot_temperature_k"] = HopfResult("hot_temperature_k", False, reason, growth_rate_at_max_per_s=g_inf)
        damp = scans.load_damping_scan(p)
        if damp.crossings:
            # The boundary nearest to the setup's damping: how much less (or more) would have let it.
            c = min(damp.crossings, key=lambda c: abs(math.log(max(c.value, 1e-300) / max(p.f_l, 1e-300))))
            out["linear_damping"] = _found(c, damp.make(c.value), setup_value=p.f_l,
                                           self_oscillating_intervals=damp.intervals)
        else:
            g0 = linear.growth_rate(damp.make(0.0))
            reason = (f"no Hopf point for load damping >= 0: even without load the largest oscillatory growth "
                      f"rate is {g0:.3g} 1/s" if g0 < 0 else
                      f"self-oscillates at every load damping up to {damp.values[-1]:.3g} N s/m")
            out["linear_damping"] = HopfResult("linear_damping", False, reason, growth_rate_without_load_per_s=g0,
                                               self_oscillating_intervals=damp.intervals)
    rod = scans.rod_diameter_scan(p)
    first = rod.first("above")
    if first is not None:
        out["rod_diameter"] = _found(first, rod.make(first.value), setup_value=scans.rod_diameter(p),
                                     self_oscillating_intervals=rod.intervals,
                                     note="beyond the printed model: a displacer rod (eq. 2.25-2.30) at the setup's T_h")
    else:
        out["rod_diameter"] = HopfResult("rod_diameter", False,
                                         f"no Hopf point for rod diameters up to {scans.ROD_MAX_M * 1e3:.0f} mm")
    return out, hot_scan


def _verdict(mds: Sequence[Mode]) -> str:
    lam_abs = max(abs(m.eigenvalue) for m in mds)
    osc = max((m.growth_rate for m in mds if m.oscillatory), default=-math.inf)
    if osc > NEUTRAL * lam_abs:
        return "self-oscillates: an eigenvalue pair has a positive real part (the rest state is unstable)"
    if any(not m.oscillatory and m.growth_rate > NEUTRAL * lam_abs for m in mds):
        return "statically unstable: a real eigenvalue is positive (the piston has no restoring force)"
    if osc >= -NEUTRAL * lam_abs:
        return ("marginal: an eigenvalue pair lies on the imaginary axis; the linearisation cannot decide, "
                "the nonlinear loss damps free oscillations slowly")
    return "stable: every free oscillation decays; it does not self-oscillate"


def _reasons(p: EngineParams, mds: Sequence[Mode], hopf: Mapping[str, HopfResult], tec_max_k: float | None,
             static: scans.StaticInstability | None) -> list[str]:
    out = []
    block = linear.is_block_triangular(p)
    if block:
        out.append(f"{hopf['hot_temperature_k'].reason}.")
    for m in (m for m in mds if m.oscillatory):
        b = m.budget
        drive, losses = b["gas_drive"], b["own_losses"]
        parts = [f"{label} {b[key]:+.3g}" for key, label in (("load_damping", "load"), ("cooler_loss", "cooler loss"),
                                                           ("displacer_friction", "friction")) if b[key]]
        budget = (f"growth rate {m.growth_rate:+.3g} 1/s = own losses {losses:+.3g} ({', '.join(parts) or 'none'}) "
                  f"+ gas drive {drive:+.3g}")
        if m.growth_rate < -NEUTRAL * abs(m.eigenvalue):
            if drive > 0 and losses < 0:
                why = f"the losses exceed the gas drive {-losses / drive:.3g} times"
            elif drive <= 0:
                why = "the gas coupling damps this mode instead of driving it"
            else:
                why = "damped"
        elif m.growth_rate > NEUTRAL * abs(m.eigenvalue):
            why = "the gas drive exceeds the losses: it self-oscillates"
        else:
            why = "undamped: on the imaginary axis"
        out.append(f"{m.name} mode ({m.natural_frequency_hz:.3g} Hz): {budget}: {why}")
    hot = hopf["hot_temperature_k"]
    if hot.found:
        txt = (f"it would self-oscillate above T_h = {hot.value:.0f} K (dT = {hot.temperature_difference_k:.0f} K, "
               f"{hot.mode} mode at {hot.frequency_hz:.3g} Hz)")
        if tec_max_k is not None and not hot.within_tec_limit:
            txt += f", beyond the TEC's limit max_c = {tec_max_k - CELSIUS:.0f} C (dT = {tec_max_k - p.t_k:.0f} K)"
        out.append(txt)
    elif not block:
        out.append(hot.reason)
    lin = hopf["linear_damping"]
    if lin.found:
        spans = ", ".join(f"{a if a is not None else 0:.3g} to {b:.3g}" if b is not None else f"above {a:.3g}"
                          for a, b in lin.self_oscillating_intervals or ())
        if lin.value < p.f_l:
            out.append(f"it would self-oscillate with load damping below {lin.value:.3g} N s/m (the setup has "
                       f"{p.f_l:.3g}, {p.f_l / lin.value:.3g} times more; self-oscillating for {spans} N s/m)")
        else:
            out.append(f"it would self-oscillate with load damping of {spans} N s/m (the setup has {p.f_l:.3g})")
    elif not block:
        out.append(lin.reason)
    rod = hopf["rod_diameter"]
    if rod.found and (rod.setup_value or 0) < rod.value:
        txt = (f"a displacer rod of {rod.value * 1e3:.3g} mm or more (eq. 2.30, beyond the printed model) "
               f"would let it self-oscillate at the setup's T_h")
        if p.c_d == 0:
            c = linear.linear_damping(p)
            txt += (f" (the displacer's only damping here is the cooler's laminar loss, {c[0, 0]:.2g} N s/m: "
                    f"any rod friction raises that diameter)")
        out.append(txt)
    if static and static.edges_k:
        edges = static.edges_k
        if len(edges) == 1:
            side = "below" if static.unstable_at_lowest else "above"
            where = f"{side} T_h = {edges[0]:.0f} K"
        else:
            where = "between the hot-end temperatures " + ", ".join(f"{e:.0f} K" for e in edges)
        out.append(f"a real eigenvalue is positive {where}: the piston's total stiffness is negative "
                   f"there (a static instability, not an oscillation)")
    return out


def _curves(p: EngineParams, tec_max_k: float | None, onset_c: float | None, hot_c_max: float,
            hopf: Mapping[str, HopfResult]) -> dict[str, ModeCurves]:
    """The modes over the range of hot-end temperature and load damping that matters (for the figure):
    from the cold end to the TEC's limit, the setup's T_h or past the onset; load damping from a
    thousandth of the setup's (or below its Hopf point) to ten times it."""
    lo_c = p.t_k - CELSIUS
    hi_c = max(p.t_h - CELSIUS, (tec_max_k - CELSIUS) if tec_max_k is not None else -math.inf)
    if onset_c is not None:
        hi_c = max(hi_c, onset_c + 0.15 * (onset_c - lo_c))
    hi_c = min(max(hi_c, lo_c + 10.0) * 1.05, hot_c_max)  # a margin: no marker on the frame
    temps_c = np.linspace(lo_c + 0.5, hi_c, 121)
    out = {"hot_temperature_c": ModeCurves.of("hot_temperature_c", "C", temps_c,
                                              lambda t: linear.modes(p.with_hot_temperature(float(t) + CELSIUS)))}
    top = 10.0 * p.f_l if p.f_l > 0 else 10.0
    low = 1e-4 * top
    damp = hopf.get("linear_damping")
    if damp is not None and damp.found and damp.value:
        low = min(low, damp.value / 3.0)
    values = np.geomspace(max(low, 1e-9), top, 121)
    out["linear_damping"] = ModeCurves.of("linear_damping", "N s/m", values,
                                          lambda f: linear.modes(replace(p, f_l=float(f))))
    return out


def _setup_of(setup):
    """A validated setup from a Setup object, a path or setup text."""
    from ..setupfile import Setup, load_setup
    if isinstance(setup, Setup):
        return setup
    if isinstance(setup, (str, Path)):
        return load_setup(setup)[0]
    raise UserError(f"stability needs a setup (fl.load_setup(...) or a path), got {type(setup).__name__}")


def stability(setup, sweeps: Sequence[Sweep | str] = (), plot: str | Path | None = None) -> StabilityResult:
    """The engine model's modes, Hopf points and onset of self-oscillation for a setup.

    Parameters
    ----------
    setup : Setup or path
        A setup (``fl.load_setup(...)``) or the path of a setup file.
    sweeps : sequence of Sweep or str
        Parameters to sweep (a ``Sweep``, or its ``PARAM=LO:HI:N`` text).
    plot : path, optional
        Also write the stability figure there (PNG, PDF or SVG, by the suffix).

    Returns
    -------
    StabilityResult
        Frozen; ``to_dict()`` is what ``fpse-lab stability --json`` prints.

    Raises
    ------
    UserError
        A bad setup, sweep, sweep value (validated like the setup file) or figure path.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> study = fl.stability("configs/config2.yaml", sweeps=[fl.Sweep("hot_temperature_k", 300.0, 700.0, 9)])
    >>> print(study.onset_c)  # the linearised config2 never self-oscillates up to 800 C
    None
    >>> piston = next(m for m in study.modes if m.name == "piston")
    >>> round(piston.natural_frequency_hz, 2), round(piston.damping_ratio, 3)
    (5.6, 0.21)
    """
    from .figures import check_figure_path, save_figure
    setup = _setup_of(setup)
    parsed = tuple(s if isinstance(s, Sweep) else Sweep.parse(s) for s in sweeps)
    if plot is not None:
        check_figure_path(plot)
    model = _SetupEngine(setup)
    for sw in parsed:  # every value valid before any work
        for v in (sw.lo, sw.hi):
            model.params(sw, v)
    p = model.params()
    tec = getattr(setup, "tec", None)
    tec_max_k = tec.limits.max_c + CELSIUS if tec is not None else None
    mds = tuple(linear.modes(p))
    hopf, hot_scan = _hopf_analysis(p, tec_max_k)
    hot_max_c = max(VALID_HOT_MAX_C, p.t_k - CELSIUS)
    onset_k = scans.onset_temperature(hot_scan, hot_max_c + CELSIUS) if hot_scan is not None else None
    onset_c = None if onset_k is None else onset_k - CELSIUS
    static = scans.static_instability(p)
    result = StabilityResult(
        setup=setup.name, params=p, magnet_convention=setup.engine.piston.magnet.convention, tec_max_k=tec_max_k,
        equilibrium=Equilibrium.of(p), jacobian=linear.jacobian(p), modes=mds, verdict=_verdict(mds),
        reasons=tuple(_reasons(p, mds, hopf, tec_max_k, static)), hopf=hopf, static_instability=static,
        sweeps=tuple(_sweep(model, sw) for sw in parsed), onset_c=onset_c,
        onset_range_c=(p.t_k - CELSIUS, hot_max_c), curves=_curves(p, tec_max_k, onset_c, hot_max_c, hopf))
    if plot is not None:
        from ..plots.stability import stability_figure
        path = save_figure(stability_figure(result), plot)
        result = replace(result, plot=str(path))
    return result
