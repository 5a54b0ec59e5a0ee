"""Where the linearised engine starts to self-oscillate: Hopf scans over one parameter.

Each scan evaluates the engine's linearisation (``linear``) over a range of one parameter and
finds the Hopf crossings with the one crossing finder (``hopf.find_crossings``):

- :func:`hot_temperature_scan`: T_k < T_h <= T_k + DT_MAX_K, geometric in T_h - T_k;
- :func:`load_damping_scan`: f_l from 0 to 10 times the setup's (at least 10 N s/m);
- :func:`rod_diameter_scan`: a displacer rod of 0 to ROD_MAX_M diameter, beyond the printed
  model (the A_r term of eq. 2.30 couples the displacer to the piston's pressure swing).

A scan also gives the intervals of the parameter in which an eigenvalue pair grows. A real
eigenvalue crossing zero (the piston's total stiffness turning negative) is a static
instability, not a Hopf point: :func:`static_instability` reports it separately.
:func:`onset_temperature` is the lowest hot-end temperature at which the linearised engine
self-oscillates, within a given upper limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.optimize import brentq

from . import engine, linear
from .engine import EngineParams
from .hopf import NEUTRAL, find_crossings

DT_MAX_K = 1.0e4  # hot-end scan: T_k < T_h <= T_k + DT_MAX_K
ROD_MAX_M = 0.02  # rod-diameter scan: 0 ... 20 mm


@dataclass(frozen=True)
class EngineCrossing:
    """A Hopf crossing of the engine as ``parameter`` passes ``value``."""

    parameter: str
    value: float
    frequency_hz: float
    mode: str  # the named mode ("displacer" or "piston") that crosses
    onset: str  # "above" (self-oscillates for larger values) or "below"
    static_unstable: bool  # a real eigenvalue is positive there too (not a clean Hopf point)
    speed_per_s: float  # d Re(lambda) / d parameter, 1/s per unit


@dataclass(frozen=True)
class Scan:
    """A scan of one parameter: its values, the engine at a value, crossings and unstable intervals."""

    parameter: str
    values: np.ndarray
    make: Callable[[float], EngineParams]
    crossings: tuple[EngineCrossing, ...]
    intervals: tuple[tuple[float | None, float | None], ...]  # self-oscillating [lo, hi]; None: open end

    def first(self, onset: str) -> EngineCrossing | None:
        """The first crossing along the scan with this ``onset`` ("above" or "below")."""
        return next((c for c in self.crossings if c.onset == onset), None)


def engine_crossings(make: Callable[[float], EngineParams], values, parameter: str) -> list[EngineCrossing]:
    """Hopf crossings of the engine ``make(value)`` between consecutive ``values``, with the mode named."""
    out = []
    for c in find_crossings(lambda v: linear.jacobian(make(v)), values):
        mds = linear.modes(make(c.value))
        mode = min((m for m in mds if m.oscillatory), key=lambda m: abs(m.growth_rate)).name
        static = any(not m.oscillatory and m.growth_rate > 0 for m in mds)
        out.append(EngineCrossing(parameter, c.value, c.omega / (2 * math.pi), mode, c.onset, static, c.speed))
    return out


def intervals(values: np.ndarray, crossings, make) -> tuple[tuple[float | None, float | None], ...]:
    """[lo, hi] ranges of the scanned parameter in which an eigenvalue pair grows (None: open end)."""
    spans: list[tuple[float | None, float | None]] = []
    lo = float(values[0]) if linear.growth_rate(make(values[0])) > 0 else None
    for c in sorted(crossings, key=lambda c: c.value):
        if c.onset == "above":
            lo = c.value
        elif lo is not None or not spans:
            spans.append((lo, c.value))
            lo = None
    if lo is not None:
        spans.append((lo, None))
    return tuple(spans)


def _scan(parameter: str, values: np.ndarray, make) -> Scan:
    crossings = tuple(engine_crossings(make, values, parameter))
    return Scan(parameter, values, make, crossings, intervals(values, crossings, make))


def hot_temperature_scan(p: EngineParams, n: int = 240, dt_max_k: float = DT_MAX_K) -> Scan:
    """Hopf scan over the hot-end temperature, T_h - T_k geometric from 0.1 K to ``dt_max_k``."""
    def make(t_h):
        return p.with_hot_temperature(float(t_h))

    return _scan("hot_temperature_k", p.t_k + np.geomspace(0.1, dt_max_k, n), make)


def load_damping_scan(p: EngineParams, n: int = 200) -> Scan:
    """Hopf scan over the load damping f_l: 0 and 1e-7 ... 1 of max(10 f_l, 10 N s/m), geometric."""
    top = max(10.0 * p.f_l, 10.0)

    def make(f_l):
        return replace(p, f_l=float(f_l))

    return _scan("linear_damping", np.concatenate(([0.0], np.geomspace(1e-7 * top, top, n))), make)


def rod_diameter_scan(p: EngineParams, n: int = 200) -> Scan:
    """Hopf scan over a displacer rod's diameter: 0 and 10 um ... ROD_MAX_M, geometric."""
    def make(d):
        return replace(p, a_r=math.pi * float(d) ** 2 / 4.0)

    return _scan("rod_diameter", np.concatenate(([0.0], np.geomspace(1e-5, ROD_MAX_M, n))), make)


def rod_diameter(p: EngineParams) -> float:
    """The engine's displacer rod diameter (m) from its area."""
    return math.sqrt(4 * p.a_r / math.pi)


@dataclass(frozen=True)
class StaticInstability:
    """Hot-end temperatures at which a real eigenvalue is positive (no restoring force)."""

    unstable_at_lowest: bool
    unstable_at_highest: bool
    edges_k: tuple[float, ...]  # T_h where the piston's total stiffness changes sign


def static_instability(p: EngineParams, n: int = 240, dt_max_k: float = DT_MAX_K) -> StaticInstability | None:
    """Where, over T_k < T_h <= T_k + ``dt_max_k``, a real eigenvalue is positive; None if nowhere."""
    dts = np.geomspace(0.1, dt_max_k, n)
    unstable = []
    for dt in dts:
        w = np.linalg.eigvals(linear.jacobian(p.with_hot_temperature(p.t_k + dt)))
        real = w[np.abs(w.imag) <= NEUTRAL * np.abs(w)]
        unstable.append(bool(real.size and real.max() > 0))
    if not any(unstable):
        return None

    def det(t_h):
        return -float(np.linalg.det(engine.linear_stiffness(p.with_hot_temperature(t_h))))

    edges = []
    for i in range(len(dts) - 1):
        if unstable[i] != unstable[i + 1]:
            try:
                edges.append(brentq(det, p.t_k + dts[i], p.t_k + dts[i + 1]))
            except ValueError:
                edges.append(p.t_k + 0.5 * (dts[i] + dts[i + 1]))
    return StaticInstability(unstable[0], unstable[-1], tuple(float(e) for e in edges))


def onset_temperature(scan: Scan, t_max_k: float) -> float | None:
    """The lowest hot-end temperature (K) of a :func:`hot_temperature_scan` at which the engine
    self-oscillates, if it is at most ``t_max_k``; None if it does not self-oscillate below it.

    An engine that self-oscillates from the scan's lowest temperature gives that temperature.
    """
    for lo, _ in scan.intervals:
        start = float(scan.values[0]) if lo is None else lo
        return start if start <= t_max_k else None
    return None
