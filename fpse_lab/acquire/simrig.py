"""The physics behind the simulated rig: the engine integrated block by block as a DAQ samples it.

``EngineSource`` holds the engine's state between blocks. The simulated probe asks it for the
power piston's displacement at each block of sample times; it integrates the two-DOF engine
(``fpse_lab.model.engine``) across the block with the hot-end temperature the simulated TEC
holds at that moment, and keeps both pistons' true displacements as ground truth.

A pluck is what a finger does: it moves the piston smoothly to ``amplitude_m`` (a raised-cosine
ramp over the first 40 % of ``hold_s``), holds it there and lets go at ``time_s``. The finger is
a stiff, critically damped spring towards that target (its own mode is 10 times the piston's
frequency), so the piston is at rest at the amplitude when released. The integration is split
at every release so the force step is resolved exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..model import engine
from ..setupfile import MAX_STEPS_PER_SIMULATED_S


@dataclass(frozen=True)
class Finger:
    """Force of a finger that takes the piston to ``amplitude_m`` and releases it at ``release_s``."""

    release_s: float
    hold_s: float
    amplitude_m: float
    stiffness_n_per_m: float
    damping_n_s_per_m: float

    def target(self, t: float) -> float:
        ramp = 0.4 * self.hold_s
        s = min(1.0, (t - (self.release_s - self.hold_s)) / ramp)
        return self.amplitude_m * 0.5 * (1.0 - math.cos(math.pi * s))

    def __call__(self, t: float, y) -> float:
        if t < self.release_s - self.hold_s or t >= self.release_s:
            return 0.0
        return self.stiffness_n_per_m * (self.target(t) - y[2]) - self.damping_n_s_per_m * y[3]


class EngineSource:
    """Integrates the engine as a simulated DAQ samples it; remembers the true displacements."""

    def __init__(self, params: engine.EngineParams, plucks: Sequence = (), hot_temperature_k: Callable[[], float] | None = None):
        self.params = params
        self.hot_temperature_k = hot_temperature_k or (lambda: params.t_h)
        self._k_finger = 100.0 * abs(engine.linear_stiffness(params)[1, 1])
        self._c_finger = 2.0 * math.sqrt(self._k_finger * params.m_p)
        self.plucks: list[Finger] = []
        for p in plucks:
            if p.time_s > 0:
                self.add_pluck(p.time_s - min(p.hold_s, p.time_s), p.amplitude_m, min(p.hold_s, p.time_s))
        self.state = np.zeros(4)
        self.t = 0.0
        self.last_truth: np.ndarray = np.zeros((4, 0))
        self.released: list[tuple[float, float]] = []  # (time_s, displacement at release) of each pluck let go so far

    def add_pluck(self, start_s: float, amplitude_m: float, hold_s: float) -> None:
        """Schedule a pluck: the finger engages at ``start_s`` and releases at ``start_s + hold_s``."""
        self.plucks.append(Finger(start_s + hold_s, hold_s, amplitude_m, self._k_finger, self._c_finger))

    def take_releases(self) -> list[tuple[float, float]]:
        """The plucks released since the last call: (time_s, displacement at release in m)."""
        out, self.released = self.released, []
        return out

    def _step_budget(self, start: float, stop: float) -> int:
        """Integration steps allowed for ``[start, stop]``: twice what a setup may need
        (``setupfile.MAX_STEPS_PER_SIMULATED_S``, checked before a run), ten times more while a
        finger holds the piston (its spring is 100 times stiffer: 10 times the frequency). A
        setup that needs more ends the run with ``IntegrationError`` instead of a hang."""
        holding = any(p.release_s - p.hold_s < stop and p.release_s > start for p in self.plucks)
        return int(1000 + 2 * MAX_STEPS_PER_SIMULATED_S * (stop - start) * (10 if holding else 1))

    def _force(self, t: float, y) -> float:
        return sum(p(t, y) for p in self.plucks)

    def displacement(self, t: np.ndarray) -> np.ndarray:
        """Power-piston displacement (m) at the sample times ``t`` (a block following the previous one)."""
        t = np.asarray(t, dtype=float)
        params = self.params.with_hot_temperature(self.hot_temperature_k())
        out = np.empty((4, t.size))
        releases = sorted({p.release_s for p in self.plucks if self.t < p.release_s <= t[-1]})
        start = self.t
        for stop in sorted({*releases, float(t[-1])}):  # a release on the block's last sample is one stop, not two
            inside = (t >= start) & (t <= stop) if start == self.t else (t > start) & (t <= stop)
            grid = np.unique(np.concatenate(([start], t[inside], [stop])))
            y = engine.simulate(params, grid, self.state, force=self._force, max_steps=self._step_budget(start, stop))
            out[:, inside] = y[:, np.searchsorted(grid, t[inside])]
            self.state, start = y[:, -1].copy(), stop
            if stop in releases:
                self.released.append((stop, float(self.state[2])))
        self.t = float(t[-1])
        self.plucks = [p for p in self.plucks if p.release_s > self.t]  # a finger that has let go pushes no more
        self.last_truth = out
        return out[2]
