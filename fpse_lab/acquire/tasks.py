"""The steps of an experiment that take time, as small state machines the acquisition feeds.

A task is told about every block of probe samples (``on_block(now_s, x_m)``) and every TEC
reading (``on_tec(now_s, reading)``, which may answer with a setpoint to send) until it is
``done``. Tasks hold no clock, no thread and no instrument: the acquisition loop calls them,
whether it runs in a background thread or is driven step by step by the caller, so each can
be tested by feeding it numbers. A task that cannot succeed (a soak that never settles) ends
with ``error`` set; the caller raises it.

``now_s`` is the run's time: seconds of samples since the run began (the DAQ's sample clock).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Reading(Protocol):
    """What a task reads of a TEC poll (``drivers.tec.controller.TECState`` is one)."""

    @property
    def temperature_c(self) -> float: ...

    @property
    def setpoint_c(self) -> float: ...


class NotStableError(RuntimeError):
    """The hot end did not settle within the band in the time allowed.

    Raised by ``lab.tec.wait_stable``; uncaught, it ends the run ``failed`` (heater off).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import fpse_lab as fl
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "soak.h5"
    >>> with fl.Lab.open(fl.load_setup("configs/config2.yaml"), output=out, pace=False) as lab:
    ...     lab.tec.set(315.0)
    ...     try:
    ...         lab.tec.wait_stable(within_c=0.001, for_s=5.0, timeout_s=1.0)
    ...     except fl.NotStableError:
    ...         print("not stable")
    315.0
    not stable
    """


class Task:
    """Base: not done, no error, asks for nothing."""

    done: bool = False
    error: Exception | None = None
    label: str = ""

    def on_block(self, now_s: float, x_m: np.ndarray) -> None:
        """A block of displacement samples ending at ``now_s`` arrived."""

    def on_tec(self, now_s: float, reading: Reading) -> float | None:
        """A TEC reading arrived; return a setpoint (C) to send, or None."""
        return None

    def until_s(self) -> float | None:
        """The run time at which this task ends by itself, if known (lets a caller stop exactly there)."""
        return None


class Hold(Task):
    """Record until the run time ``end_s``."""

    def __init__(self, end_s: float, label: str = "record"):
        self.end_s, self.label = float(end_s), label

    def on_block(self, now_s: float, x_m: np.ndarray) -> None:
        self.done = now_s >= self.end_s - 1e-9

    def until_s(self) -> float:
        return self.end_s


class Ramp(Task):
    """Move the setpoint linearly from ``from_c`` to ``to_c`` at ``rate_c_per_min``, starting at ``start_s``.

    At every TEC reading the setpoint the ramp has reached is sent when it has moved by at
    least the controller's ``resolution_c`` since the last one sent, and the final value
    exactly; the ramp is done once ``to_c`` has been sent.
    """

    def __init__(self, from_c: float, to_c: float, rate_c_per_min: float, start_s: float, resolution_c: float):
        if not (math.isfinite(rate_c_per_min) and rate_c_per_min > 0):
            raise ValueError(f"ramp rate must be a positive number of C per minute, got {rate_c_per_min!r}")
        self.from_c, self.to_c, self.rate_c_per_min = float(from_c), float(to_c), float(rate_c_per_min)
        self.start_s, self.resolution_c = float(start_s), float(resolution_c)
        self.sent_c = self.from_c
        self.label = f"ramp to {self.to_c:g} C"

    @property
    def duration_s(self) -> float:
        return abs(self.to_c - self.from_c) / (self.rate_c_per_min / 60.0)

    def target_c(self, now_s: float) -> float:
        """The setpoint the ramp has reached at ``now_s``."""
        moved = self.rate_c_per_min / 60.0 * max(now_s - self.start_s, 0.0)
        span = self.to_c - self.from_c
        if moved >= abs(span):
            return self.to_c
        return self.from_c + math.copysign(moved, span)

    def on_tec(self, now_s: float, reading: Reading) -> float | None:
        if self.done:
            return None
        target = self.target_c(now_s)
        if target == self.to_c or abs(target - self.sent_c) >= self.resolution_c:
            self.sent_c = target
            self.done = target == self.to_c
            return target
        return None


class Stable(Task):
    """Done once the hot end has stayed within ``within_c`` of the setpoint for ``for_s``.

    Fails (``NotStableError``) if that has not happened ``timeout_s`` after ``start_s``.
    """

    def __init__(self, within_c: float, for_s: float, timeout_s: float, start_s: float):
        for name, value in (("within_c", within_c), ("for_s", for_s), ("timeout_s", timeout_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"wait_stable: {name} must be a positive number, got {value!r}")
        self.within_c, self.for_s, self.timeout_s, self.start_s = float(within_c), float(for_s), float(timeout_s), float(start_s)
        self.since_s: float | None = None
        self.last: Reading | None = None
        self.label = f"soak within {self.within_c:g} C"

    def on_tec(self, now_s: float, reading: Reading) -> None:
        self.last = reading
        if abs(reading.temperature_c - reading.setpoint_c) <= self.within_c:
            self.since_s = now_s if self.since_s is None else self.since_s
            if now_s - self.since_s >= self.for_s:
                self.done = True
                return None
        else:
            self.since_s = None
        if now_s - self.start_s > self.timeout_s:
            self.error = NotStableError(
                f"the hot end was not within {self.within_c:g} C of the setpoint {reading.setpoint_c:g} C for "
                f"{self.for_s:g} s within {self.timeout_s:g} s (last reading {reading.temperature_c:.2f} C)")
            self.done = True
        return None


class NoiseFloor(Hold):
    """Record quietly until ``end_s`` and measure the rms of the displacement about its mean."""

    def __init__(self, end_s: float):
        super().__init__(end_s, label="noise floor")
        self._blocks: list[np.ndarray] = []

    def on_block(self, now_s: float, x_m: np.ndarray) -> None:
        self._blocks.append(np.asarray(x_m, dtype=float))
        super().on_block(now_s, x_m)

    @property
    def rms_m(self) -> float:
        x = np.concatenate(self._blocks) if self._blocks else np.zeros(0)
        x = x[np.isfinite(x)]
        return float(np.std(x)) if x.size > 1 else math.nan


@dataclass(frozen=True)
class DecayEnd:
    """How a recorded decay ended: ``"noise"`` (its envelope reached the noise floor),
    ``"max_s"`` (still above it after the longest allowed record) or ``"no_pluck"``
    (nothing rose above the noise: no pluck seen)."""

    reason: str
    release_s: float | None
    end_s: float


class Decay(Task):
    """Record a free decay until its envelope is down at the noise floor.

    The envelope is the rms of the displacement (about its mean) over the last ``window_s``;
    the decay has died out when that is at most ``factor`` times ``noise_rms_m``, the rms of
    the resting piston measured just before (for a sinusoid of amplitude A in noise sigma,
    rms = sqrt(sigma^2 + A^2 / 2): factor 1.5 means A <= 1.6 sigma). With ``release_s``
    None (a pluck by hand) the decay starts when the envelope first exceeds ``10 * factor``
    times the noise, and ``no_pluck`` ends the wait after ``wait_s``. A decay that has not
    died out ``max_s`` after its start (the engine oscillating by itself) ends with ``max_s``.
    """

    def __init__(self, noise_rms_m: float, sample_rate_hz: float, *, release_s: float | None, start_s: float,
                 max_s: float = 30.0, window_s: float = 1.0, factor: float = 1.5, wait_s: float = 60.0):
        if not (math.isfinite(noise_rms_m) and noise_rms_m > 0):
            raise ValueError(f"decay: the noise floor must be a positive rms displacement, got {noise_rms_m!r}")
        self.noise_rms_m, self.factor, self.max_s, self.wait_s = float(noise_rms_m), factor, float(max_s), float(wait_s)
        self.release_s, self.start_s = release_s, float(start_s)
        self._window: deque[np.ndarray] = deque()
        self._n = 0
        self._window_n = max(2, int(round(window_s * sample_rate_hz)))
        self.end: DecayEnd | None = None
        self.label = "decay"

    def _envelope(self, x_m: np.ndarray) -> float:
        self._window.append(np.asarray(x_m, dtype=float))
        self._n += len(x_m)
        while self._n - len(self._window[0]) >= self._window_n:
            self._n -= len(self._window.popleft())
        x = np.concatenate(self._window)
        x = x[np.isfinite(x)]
        return float(np.std(x)) if x.size > 1 else math.inf

    def on_block(self, now_s: float, x_m: np.ndarray) -> None:
        envelope = self._envelope(x_m)
        if self.release_s is None:
            if envelope > 10 * self.factor * self.noise_rms_m:
                self.release_s, self._window, self._n = now_s, deque(), 0  # a pluck by hand: the decay starts
            elif now_s - self.start_s >= self.wait_s:
                self._finish("no_pluck", now_s)
            return
        if self._n >= self._window_n and envelope <= self.factor * self.noise_rms_m:
            self._finish("noise", now_s)
        elif now_s - self.release_s >= self.max_s:
            self._finish("max_s", now_s)

    def _finish(self, reason: str, now_s: float) -> None:
        self.end = DecayEnd(reason, self.release_s, now_s)
        self.done = True
