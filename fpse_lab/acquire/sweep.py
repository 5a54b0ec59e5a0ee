"""Temperature sweeps: at each hot-end temperature ramp, soak, then pluck and record each decay until it dies out.

``run_sweep(lab, ...)`` is ``Lab.sweep`` (and the ``sweep`` profile step, and ``fpse-lab sweep``):
a thin use of the Lab's own calls (``tec.ramp``, ``tec.wait_stable``, ``pluck``) and of two
tasks (``NoiseFloor``, ``Decay`` in ``fpse_lab.acquire.tasks``) that decide from the signal
when the piston is at rest and when a decay has died out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..defaults import SWEEP_MAX_DECAY_S, SWEEP_RATE_C_PER_MIN, SWEEP_SETTLE_FOR_S, SWEEP_SETTLE_WITHIN_C, SWEEP_TIMEOUT_S
from .tasks import Decay, DecayEnd, NoiseFloor

NOISE_FLOOR_S = 1.0  # a sweep measures the resting piston this long before its plucks


@dataclass(frozen=True)
class SweepPoint:
    """One temperature of a sweep: when it was stable, the noise floor, and how each decay ended."""

    index: int
    setpoint_c: float
    stable_s: float  # run time at which the hot end was stable (the ``sweep_point`` event)
    noise_rms_m: float  # rms displacement of the resting piston just before the plucks
    decays: tuple[DecayEnd, ...]

    def to_dict(self) -> dict:
        return {"index": self.index, "setpoint_c": self.setpoint_c, "stable_s": self.stable_s,
                "noise_rms_m": self.noise_rms_m,
                "decays": [{"reason": d.reason, "release_s": d.release_s, "end_s": d.end_s} for d in self.decays]}


def run_sweep(lab, temperatures_c: Sequence[float], *, plucks: int = 3, settle_within_c: float = SWEEP_SETTLE_WITHIN_C,
              settle_for_s: float = SWEEP_SETTLE_FOR_S, rate_c_per_min: float = SWEEP_RATE_C_PER_MIN,
              timeout_s: float = SWEEP_TIMEOUT_S, amplitude_m: float = 0.002, hold_s: float = 0.3,
              max_decay_s: float = SWEEP_MAX_DECAY_S) -> tuple[SweepPoint, ...]:
    """A temperature sweep: at each temperature ramp, soak until stable, then pluck and record each decay.

    At each point: ``tec.ramp(T, rate_c_per_min)``, ``tec.wait_stable(settle_within_c,
    settle_for_s, timeout_s)``, a ``sweep_point`` event ``{"index", "setpoint_c", "plucks"}``,
    ``NOISE_FLOOR_S`` of the resting piston (its rms is the noise floor), then ``plucks``
    times: ``pluck(amplitude_m, hold_s)`` and record until the decay's envelope (rms over 1 s)
    is down at 1.5 times the noise floor, or ``max_decay_s`` (a ``decay_end`` event says
    which). Every temperature is checked against the limits before the first ramp.

    Parameters
    ----------
    lab : Lab
        The open session.
    temperatures_c : sequence of float
        Hot-end temperatures, C, in the order visited.
    plucks : int
        Decays recorded at each temperature.
    settle_within_c, settle_for_s, timeout_s : float
        ``tec.wait_stable``'s band (C), time in it (s) and time limit (s).
    rate_c_per_min : float
        Ramp rate between temperatures.
    amplitude_m, hold_s : float
        The pluck (simulated rig).
    max_decay_s : float
        Longest record of one decay (one that never dies out ends there).

    Returns
    -------
    tuple of SweepPoint

    Raises
    ------
    ValueError
        No temperatures, one outside the setup's limits, or a bad count of plucks.
    NotStableError, RunFailed
        A point that never settled; a run that failed on the way.
    """
    temps = [float(t) for t in temperatures_c]
    if not temps:
        raise ValueError("sweep: no temperatures")
    if isinstance(plucks, bool) or int(plucks) != plucks or plucks < 1:
        raise ValueError(f"sweep: plucks must be a whole number >= 1, got {plucks!r}")
    for t in temps:
        lab._check_setpoint(t)
    points, outer = [], lab._context
    try:
        for i, target in enumerate(temps):
            lab._context = f"point {i + 1}/{len(temps)} ({target:g} C)" if outer is None else \
                f"{outer}, point {i + 1}/{len(temps)} ({target:g} C)"
            lab.tec.ramp(target, rate_c_per_min)
            lab.tec.wait_stable(settle_within_c, settle_for_s, timeout_s)
            stable_s = lab.time_s
            lab._event("sweep_point", {"index": i, "setpoint_c": target, "plucks": int(plucks)})
            floor = NoiseFloor(lab.time_s + NOISE_FLOOR_S)
            lab._wait(floor)
            noise = max(floor.rms_m, 1e-12) if math.isfinite(floor.rms_m) else 1e-12
            decays = []
            for k in range(int(plucks)):
                release = lab.pluck(amplitude_m, hold_s)
                decay = Decay(noise, lab._core.fs, release_s=release, start_s=lab.time_s, max_s=max_decay_s)
                lab._wait(decay)
                end = decay.end or DecayEnd("max_s", release, lab.time_s)
                decays.append(end)
                lab._event("decay_end", {"index": i, "pluck": k, "reason": end.reason, "release_s": end.release_s,
                                          "noise_rms_m": noise})
            points.append(SweepPoint(i, target, stable_s, noise, tuple(decays)))
    finally:
        lab._context = outer
    return tuple(points)
