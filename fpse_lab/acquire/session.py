"""A recording session: the rig, the acquisition core and the run file, driven by experiment calls.

``Session`` is what ``fpse_lab.Lab`` is made of (the public class adds ``Lab.open``, which
checks its arguments); the command line, setup profiles and sweeps all use its calls, so each
thing is done one way: ``tec.set / ramp / wait_stable / off``, ``pluck``, ``record``,
``mark``, ``sweep``, ``run_profile``. A call that takes time registers a task
(``fpse_lab.acquire.tasks``) with the acquisition and waits for it: with ``pace=False`` (the
simulated rig only) by stepping the acquisition itself, so simulated time passes only inside
such calls; with ``pace=True`` a background thread acquires for the whole session and the call
waits on a condition, in slices of 0.1 s so that Ctrl-C is never blocked.

Ending: leaving the ``with`` block (or ``close()``) ends the run 'complete'; an exception
'failed' with its reason; ``KeyboardInterrupt`` (Ctrl-C, SIGTERM) 'aborted'. Every ending
switches the heater off and reads it back; a heater that does not read back off makes the
run 'failed' whatever else happened. The safe path is armed before the first instrument
command (``_begin``), signals are deferred while the run ends (``SignalGuard``), and an
``atexit`` hook ends a session the program forgot to close.
"""

from __future__ import annotations

import atexit
import math
import re
import traceback
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Callable, Self, Sequence

from drivers.tec.controller import TECState

from ..runs.writer import RunWriter
from ..setupfile import SWEEP_MAX_DECAY_S, SWEEP_RATE_C_PER_MIN, SWEEP_SETTLE_FOR_S, SWEEP_SETTLE_WITHIN_C, SWEEP_TIMEOUT_S, Setup
from .loop import BLOCK_S, UNPACED_BLOCK_S, Acquisition, Background, Progress, RunFailed, utc_now
from .rig import build_rig
from .safety import SignalGuard, heater_off, shutdown_path
from .tasks import Decay, DecayEnd, Hold, NoiseFloor, Ramp, Stable, Task

WAIT_SLICE_S = 0.1  # a waiting call wakes at least this often (progress, Ctrl-C)
STOP_TIMEOUT_S = 5.0  # how long ending a run waits for the acquisition thread's last block
#: event kinds the recorder writes itself; ``mark`` refuses them so a run's events stay trustworthy
RECORDER_EVENTS = frozenset({"start", "stop", "safe", "error", "abort", "pluck", "pluck_prompt", "setpoint", "ramp",
                             "stable", "output", "record", "sweep_point", "decay_end"})
_KIND = re.compile(r"[A-Za-z][A-Za-z0-9_.-]{0,30}")
NOISE_FLOOR_S = 1.0  # a sweep measures the resting piston this long before its plucks


@dataclass(frozen=True)
class Outcome:
    """How a run ended: where its file is, its status and reason, and whether the heater read back off."""

    path: Path
    status: str  # "complete" | "aborted" | "failed"
    reason: str
    heater_off: bool
    samples: int
    duration_s: float  # run time recorded, s
    file_finished: bool  # the end of the run is recorded in the file
    file_problem: str | None = None  # what went wrong with the file, if anything

    def to_dict(self) -> dict:
        return {"path": str(self.path), "status": self.status, "reason": self.reason, "heater_off": self.heater_off,
                "samples": self.samples, "duration_s": self.duration_s, "file_finished": self.file_finished,
                "file_problem": self.file_problem}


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


class _DeadlineReached(Exception):
    """Internal: the run's time limit (``run_profile(max_s=...)``) came during a call."""


class _Unclosed(Exception):
    """Internal: how the atexit hook ends a session nobody closed."""


class TEC:
    """The hot end's temperature controller during a run (``lab.tec``).

    Every setpoint goes through the driver, which validates it against the setup's and the
    instrument's limits and reads it back; every call is an event in the run. Readings
    (``temperature_c``, ``setpoint_c``, ``current_a``, ``output_on``) are the latest poll.
    """

    def __init__(self, session: Session):
        self._s = session

    # -- latest readings -----------------------------------------------------------------
    @property
    def temperature_c(self) -> float:
        """The latest hot-end temperature reading, C."""
        return self._s._reading().temperature_c

    @property
    def setpoint_c(self) -> float:
        """The setpoint the controller reported at the latest poll, C."""
        return self._s._reading().setpoint_c

    @property
    def current_a(self) -> float:
        """The heater current at the latest poll, A."""
        return self._s._reading().current_a

    @property
    def output_on(self) -> bool:
        """Whether the output was on at the latest poll."""
        return bool(self._s._reading().output_on)

    def read(self):
        """A fresh reading from the controller (``TECState``), not waiting for the next poll."""
        return self._s._core.tec_call(lambda tec: tec.state())

    # -- settings ------------------------------------------------------------------------
    def set(self, temperature_c: float) -> float:
        """Set the setpoint (validated, read back) and switch the output on.

        Parameters
        ----------
        temperature_c : float
            The setpoint, C.

        Returns
        -------
        float
            The setpoint read back from the controller, C.

        Raises
        ------
        drivers.errors.LimitError
            Outside the setup's or the instrument's limits: nothing is sent (a ``tec_refused`` event).
        RunFailed
            The run has failed already.

        Examples
        --------
        >>> lab.tec.set(60.0)  # doctest: +SKIP
        60.0
        """
        def call(tec):
            readback = tec.set_setpoint_c(temperature_c)
            if not tec.output_on():
                tec.output(True)
            return readback

        readback = self._s._tec_call("set", {"setpoint_c": temperature_c}, call)
        self._s._event("setpoint", {"setpoint_c": readback, "output_on": True})
        return readback

    def ramp(self, to_c: float, rate_c_per_min: float) -> None:
        """Move the setpoint linearly to ``to_c`` at ``rate_c_per_min``; returns when it is there.

        The ramp starts from the current setpoint if the output is on, else from the measured
        temperature (so switching on never jumps to an old setpoint). The setpoint is sent as it
        moves by the controller's resolution, each validated and read back by the driver.

        Parameters
        ----------
        to_c : float
            The final setpoint, C (checked against the setup's ``tec.limits`` before the ramp starts).
        rate_c_per_min : float
            Ramp rate, C per minute (> 0).

        Raises
        ------
        ValueError
            ``to_c`` outside the limits, or a rate that is not a positive number.
        RunFailed
            The run failed during the ramp (an instrument fault, a write error).
        """
        to_c, rate = float(to_c), float(rate_c_per_min)
        self._s._check_setpoint(to_c)
        core = self._s._core

        def start(tec):
            on = tec.output_on()
            start_c = tec.setpoint_c() if on else self._s._clamp(tec.temperature_c())
            if not on:
                tec.set_setpoint_c(start_c)
                tec.output(True)
            return start_c

        from_c = self._s._tec_call("ramp", {"to_c": to_c, "rate_c_per_min": rate}, start)
        task = Ramp(from_c, to_c, rate, core.now_s, self._s._rig.tec.dialect.resolution_c)
        self._s._event("ramp", {"from_c": from_c, "to_c": to_c, "rate_c_per_min": rate})
        self._s._wait(task)
        self._s._event("setpoint", {"setpoint_c": to_c, "output_on": True})

    def wait_stable(self, within_c: float = 0.5, for_s: float = 30.0, timeout_s: float = 1800.0) -> float:
        """Wait until the hot end has stayed within ``within_c`` of the setpoint for ``for_s``.

        Parameters
        ----------
        within_c : float
            Half-width of the band around the setpoint, C.
        for_s : float
            How long the temperature must stay in the band, s of run time.
        timeout_s : float
            Give up after this long, s.

        Returns
        -------
        float
            Seconds of run time waited.

        Raises
        ------
        NotStableError
            Not stable within ``timeout_s`` (uncaught, it ends the run 'failed').
        RunFailed
            The run failed while waiting.
        """
        core = self._s._core
        start = core.now_s
        task = Stable(within_c, for_s, timeout_s, start)
        self._s._wait(task)
        reading = task.last or self._s._reading()
        self._s._event("stable", {"setpoint_c": reading.setpoint_c, "temperature_c": reading.temperature_c,
                                  "within_c": within_c, "for_s": for_s, "waited_s": core.now_s - start})
        return core.now_s - start

    def off(self) -> None:
        """Switch the output off and confirm it by reading it back (retried); raises ``RunFailed`` if it stays on."""
        result = self._s._core.tec_call(lambda tec: heater_off(tec))
        self._s._event("output", {"output_on": not result.off, **result.to_detail()})
        if not result.off:
            exc = RuntimeError("the TEC output did not switch off")
            self._s._core.fail(exc)
            raise RunFailed(self._s._core.reason) from exc


class Session:
    """One run: see the module docstring. Made by ``Session._begin`` (``fpse_lab.Lab.open``)."""

    def __init__(self, core: Acquisition, writer: RunWriter, rig, setup: Setup, guard: SignalGuard, *, pace: bool,
                 progress: Callable[[Progress], None] | None, ask_pluck: Callable[[], None] | None):
        self._core, self._writer, self._rig, self._setup, self._guard = core, writer, rig, setup, guard
        self._pace = pace
        self._progress = progress
        self._ask_pluck = ask_pluck or (lambda: None)
        self._thread: Background | None = None
        self._context: str | None = None  # what the current sweep or profile step is, for progress
        self._deadline_s: float | None = None
        self._end_reason = ""
        self.outcome: Outcome | None = None
        self.tec = TEC(self)
        self._owns_guard = False

    # -- starting --------------------------------------------------------------------------
    @classmethod
    def _begin(cls, setup: Setup, *, setup_text: str, setup_path: str, path: Path, pace: bool = True,
               progress: Callable[[Progress], None] | None = None, ask_pluck: Callable[[], None] | None = None,
               metadata: dict | None = None, rig_setup: Setup | None = None) -> Self:
        """Build the rig, create the run file and start acquiring; the safe path is armed first.

        ``rig_setup`` is the setup the rig is built from when it differs from the one recorded
        (a resolved seed); any failure on the way switches the heater off and ends the file.
        """
        guard, owned = SignalGuard.take()
        rig = writer = core = None
        try:
            rig = build_rig(rig_setup or setup, pace=pace)
            writer = RunWriter(path)
            poll = setup.tec.poll_interval_s
            core = Acquisition(rig, writer, poll_interval_s=poll, block_s=BLOCK_S if pace else min(UNPACED_BLOCK_S, poll))
            session = cls(core, writer, rig, setup, guard, pace=pace, progress=progress, ask_pluck=ask_pluck)
            session._owns_guard = owned
            meta = {"backend": rig.backend, "clock": "real time" if pace else "simulated", **(metadata or {})}
            core.begin({"setup_name": setup.name, "setup_text": setup_text, "setup_path": setup_path, "metadata": meta})
            if pace:
                session._thread = Background(core)
                session._thread.start()
            atexit.register(session._at_exit)
            return session
        except RunFailed:
            if core is None or not core.begun:
                raise
            atexit.register(session._at_exit)
            return session  # the run failed as it began (its file full already): every call says so, leaving ends it
        except BaseException as exc:
            _abandon(guard, owned, rig, writer, core, exc)
            raise

    # -- readings and state ----------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The run file."""
        return self._writer.path

    @property
    def temperature_c(self) -> float:
        """The latest hot-end temperature reading, C."""
        return self.tec.temperature_c

    @property
    def time_s(self) -> float:
        """Run time: seconds of samples recorded since the run began."""
        return self._core.now_s

    @property
    def simulated(self) -> bool:
        """True on the simulated rig (a simulated probe: the finger plucks, ground truth is recorded)."""
        return self._rig.truth is not None

    # -- experiment calls ------------------------------------------------------------------
    def record(self, seconds: float) -> None:
        """Record for ``seconds`` of run time (samples and TEC readings, as always).

        Parameters
        ----------
        seconds : float
            How long, s (with ``pace=False`` exactly that many samples' worth).

        Raises
        ------
        ValueError
            A duration that is not finite, not positive or shorter than one sample.
        RunFailed
            The run failed while recording.
        """
        seconds = _seconds("record", seconds, self._core.fs)
        self._event("record", {"seconds": seconds})
        self._wait(Hold(self._core.now_s + seconds))

    def pluck(self, amplitude_m: float = 0.002, hold_s: float = 0.3) -> float | None:
        """Pluck the power piston.

        On the simulated rig a finger takes the piston to ``amplitude_m`` over ``hold_s`` and
        lets go (a ``pluck`` event at the release); the call returns at the release. On the lab
        rig the user is asked to pluck (``ask_pluck``) and the call returns at once.

        Parameters
        ----------
        amplitude_m : float
            Displacement at the release, m (simulated rig).
        hold_s : float
            How long the finger pushes before letting go, s.

        Returns
        -------
        float or None
            The release time (run time, s); None on the lab rig.
        """
        hold_s = _seconds("pluck hold_s", hold_s, self._core.fs)
        if not math.isfinite(amplitude_m):
            raise ValueError(f"pluck: amplitude_m must be a finite displacement in m, got {amplitude_m!r}")
        core = self._core
        if not self.simulated:
            self._ask_pluck()
            self._event("pluck_prompt", {})
            return None
        with core.lock:
            core.check()
            start = (core.samples + (core.block if self._thread is not None else 0)) / core.fs  # the next block not yet read
            self._rig.truth.add_pluck(start, float(amplitude_m), hold_s)
        self._wait(Hold(start + hold_s + 1.0 / core.fs, "pluck"))  # up to the sample of the release, which is in the run
        return start + hold_s

    def mark(self, kind: str, **detail) -> None:
        """Record an event of your own, e.g. ``lab.mark("note", text="moved the probe")``.

        ``kind`` is a short name (letters, digits, ``_.-``, at most 31 characters) that is not
        one the recorder writes itself (``RECORDER_EVENTS``); ``detail`` must be JSON-able.
        """
        if not isinstance(kind, str) or not _KIND.fullmatch(kind) or kind in RECORDER_EVENTS:
            raise ValueError(f"mark: {kind!r} is not a name for an event of your own (a letter, then letters, digits, "
                             f"'_', '.' or '-', at most 31 characters, and none of {sorted(RECORDER_EVENTS)})")
        self._event(kind, detail)

    def sweep(self, temperatures_c: Sequence[float], *, plucks: int = 3, settle_within_c: float = SWEEP_SETTLE_WITHIN_C,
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
        """
        temps = [float(t) for t in temperatures_c]
        if not temps:
            raise ValueError("sweep: no temperatures")
        if isinstance(plucks, bool) or int(plucks) != plucks or plucks < 1:
            raise ValueError(f"sweep: plucks must be a whole number >= 1, got {plucks!r}")
        for t in temps:
            self._check_setpoint(t)
        points, outer = [], self._context
        try:
            for i, target in enumerate(temps):
                self._context = f"point {i + 1}/{len(temps)} ({target:g} C)" if outer is None else \
                    f"{outer}, point {i + 1}/{len(temps)} ({target:g} C)"
                self.tec.ramp(target, rate_c_per_min)
                self.tec.wait_stable(settle_within_c, settle_for_s, timeout_s)
                stable_s = self.time_s
                self._event("sweep_point", {"index": i, "setpoint_c": target, "plucks": int(plucks)})
                floor = NoiseFloor(self.time_s + NOISE_FLOOR_S)
                self._wait(floor)
                noise = max(floor.rms_m, 1e-12) if math.isfinite(floor.rms_m) else 1e-12
                decays = []
                for k in range(int(plucks)):
                    release = self.pluck(amplitude_m, hold_s)
                    decay = Decay(noise, self._core.fs, release_s=release, start_s=self.time_s, max_s=max_decay_s)
                    self._wait(decay)
                    end = decay.end or DecayEnd("max_s", release, self.time_s)
                    decays.append(end)
                    self._event("decay_end", {"index": i, "pluck": k, "reason": end.reason, "release_s": end.release_s,
                                              "noise_rms_m": noise})
                points.append(SweepPoint(i, target, stable_s, noise, tuple(decays)))
        finally:
            self._context = outer
        return tuple(points)

    def run_profile(self, steps: Sequence, *, max_s: float | None = None) -> str:
        """Run setup-profile steps (ramp, soak, pluck, wait, sweep) as the calls above.

        With ``max_s`` the profile stops when the run time reaches ``max_s`` (the run still ends
        normally); returns "" when every step ran, else the reason it stopped early.
        """
        from .profile import run_steps

        self._deadline_s = None if max_s is None else _seconds("duration", max_s, self._core.fs)
        try:
            run_steps(self, steps)
            return ""
        except _DeadlineReached:
            self._end_reason = f"duration reached during profile {self._context}"
            return self._end_reason
        finally:
            self._deadline_s = None
            self._context = None

    # -- ending ----------------------------------------------------------------------------
    def close(self) -> Outcome:
        """End the run 'complete' (or 'failed' if it failed); the same as leaving the ``with`` block."""
        return self._end()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._end(exc_type, exc, tb)

    @shutdown_path
    def _end(self, exc_type=None, exc=None, tb=None) -> Outcome:
        if self.outcome is not None:
            return self.outcome
        guard, core = self._guard, self._core
        guard.stopping = True
        try:
            if self._thread is not None:
                self._thread.stop(STOP_TIMEOUT_S + 2 * core.block / core.fs)
            tb_text = None
            if exc_type is None:
                status, reason = "complete", self._end_reason
            elif issubclass(exc_type, _Unclosed):
                status, reason = "aborted", str(exc)
            elif issubclass(exc_type, KeyboardInterrupt):
                status, reason = "aborted", guard.reason if guard.signal is not None else "interrupted (KeyboardInterrupt)"
            else:
                status, reason = "failed", f"{exc_type.__name__}: {' '.join(str(exc).split())}"
                tb_text = "".join(traceback.format_exception(exc_type, exc, tb, limit=8))
            status, reason, heater, problem = core.finish(status, reason, traceback_text=tb_text, end_time=self._end_time)
            writer = self._writer
            outcome = Outcome(writer.path, status, reason, heater.off, core.samples, core.now_s, writer.finished,
                              problem or writer.problem)
            self.outcome = outcome
        finally:
            if self._owns_guard:
                guard.restore()
            atexit.unregister(self._at_exit)
        return outcome

    def _at_exit(self) -> None:
        """The program is ending with the session still open: end it 'aborted', heater off."""
        self._end_reason = "the program ended without closing the Lab"
        self._end(_Unclosed, _Unclosed(self._end_reason), None)

    def _end_time(self) -> str:
        """When the run ended: now in real time; the start plus the run time when simulated time ran freely."""
        if self._pace or self._core.start_time is None:
            return utc_now()
        return (self._core.start_time + timedelta(seconds=self._core.now_s)).isoformat(timespec="milliseconds")

    # -- machinery ---------------------------------------------------------------------------
    def _reading(self) -> TECState:
        """The latest TEC poll (there is always one: the run takes it as it begins)."""
        reading = self._core.reading
        if reading is None:
            raise RunFailed("no TEC reading yet")
        return reading

    def _event(self, kind: str, detail: dict) -> None:
        self._core.check()
        self._core.event(kind, detail)

    def _tec_call(self, name: str, detail: dict, call: Callable):
        """A TEC command from the user: run it under the lock; a refusal is an event too, then raised."""
        try:
            return self._core.tec_call(call)
        except RunFailed:
            raise
        except Exception as exc:
            self._core.event("tec_refused", {"call": name, **detail, "reason": f"{type(exc).__name__}: {exc}"})
            raise

    def _check_setpoint(self, t: float) -> None:
        """Refuse a temperature outside the setup's limits before a ramp or sweep sets off towards it."""
        lim = self._setup.tec.limits
        if not (math.isfinite(t) and lim.min_c <= t <= lim.max_c):
            raise ValueError(f"setpoint {t!r} C is outside the setup's tec.limits [{lim.min_c:g}, {lim.max_c:g}] C")

    def _clamp(self, t: float) -> float:
        lim = self._setup.tec.limits
        return min(max(t, lim.min_c), lim.max_c)

    def _wait(self, task: Task) -> None:
        """Register ``task`` and wait until it is done; raise its error, or ``RunFailed``."""
        core = self._core
        core.check()
        core.add(task)
        try:
            if self._thread is None:
                self._drive(task)
            else:
                self._await(task)
        finally:
            core.remove(task)
        if task.error is not None:
            raise task.error

    def _drive(self, task: Task) -> None:
        """Simulated time: step the acquisition until the task is done (exactly to its end, if it has one)."""
        core = self._core
        while not task.done:
            ends = [e for e in (task.until_s(), self._deadline_s) if e is not None]
            limit = None if not ends else max(1, math.ceil((min(ends) - core.now_s) * core.fs - 1e-6))
            core.step(limit)
            self._deadline_check()
            self._report(task)

    def _await(self, task: Task) -> None:
        """Real time: the thread acquires; wake every slice to report progress (and let Ctrl-C in)."""
        core = self._core
        while True:
            with core.changed:
                if not task.done and core.failure is None:
                    core.changed.wait(WAIT_SLICE_S)
            core.check()
            if task.done:
                return
            if self._thread is not None and not self._thread.alive:
                raise RunFailed("the acquisition thread stopped")
            self._deadline_check()
            self._report(task)

    def _deadline_check(self) -> None:
        if self._deadline_s is not None and self._core.now_s >= self._deadline_s - 1e-9:
            raise _DeadlineReached()

    def _report(self, task: Task) -> None:
        if self._progress is None:
            return
        core = self._core
        end: float | None
        if self._deadline_s is not None:
            end = self._deadline_s  # the run's own limit
        else:
            end = task.until_s() if self._context is None else None  # inside a sweep or profile: not known
        left = None if end is None else max(end - core.now_s, 0.0)
        activity = task.label if self._context is None else f"{self._context}: {task.label}"
        reading = core.reading
        self._progress(Progress(core.now_s, left, core.samples, None if reading is None else reading.temperature_c, activity))


def _seconds(what: str, seconds: float, fs: float) -> float:
    try:
        seconds = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: {seconds!r} is not a number of seconds") from None
    if not math.isfinite(seconds * fs) or seconds <= 0:
        raise ValueError(f"{what}: must be a finite number of seconds > 0, got {seconds!r}")
    if round(seconds * fs) < 1:
        raise ValueError(f"{what}: {seconds!r} s is shorter than one sample at {fs:g} Hz")
    return seconds


@shutdown_path
def _abandon(guard: SignalGuard, owned: bool, rig, writer: RunWriter | None, core: Acquisition | None,
             exc: BaseException) -> None:
    """Starting failed: the heater off, the instruments closed, the file ended (or removed if nothing is in it)."""
    guard.stopping = True
    try:
        status = "aborted" if isinstance(exc, KeyboardInterrupt) else "failed"
        reason = guard.reason if guard.signal is not None else f"{type(exc).__name__}: {exc}"
        if core is not None and core.begun:
            core.finish(status, reason)
            return
        if rig is not None:
            heater_off(rig.tec)
            rig.close()
        if writer is not None:
            writer.discard()
    finally:
        if owned:
            guard.restore()


def run_setup(session: Session, setup: Setup, duration_s: float | None = None, profile: Sequence | None = None) -> None:
    """What ``fpse-lab record`` does in a session: hold the setup's setpoint, then its profile or its duration.

    ``profile`` defaults to the setup's own; without one the run lasts ``duration_s`` (default:
    the setup's ``duration_s``), with one until the profile ends or ``duration_s`` (if given)
    runs out.
    """
    profile = setup.profile if profile is None else profile
    session.tec.set(setup.tec.setpoint_c)
    if profile:
        session.run_profile(profile, max_s=duration_s)
    else:
        session.record(setup.duration_s if duration_s is None else duration_s)


def simulated(setup: Setup) -> Setup:
    """The same setup with every instrument on its simulated backend."""
    return setup.model_copy(update={
        "sensor": setup.sensor.model_copy(update={"backend": "sim"}),
        "tec": setup.tec.model_copy(update={"backend": "sim"}),
    })


def record_run(setup: Setup, setup_text: str, setup_path: str, path: Path, duration_s: float | None = None,
               pace: bool = True, progress: Callable[[Progress], None] | None = None, profile: Sequence | None = None,
               ask_pluck: Callable[[], None] | None = None) -> tuple[str, str]:
    """Record ``setup`` into the new file ``path`` as ``fpse-lab record`` does; returns (status, reason).

    Kept for scripts and tests written before ``fpse_lab.Lab``; it is ``run_setup`` in a session.
    """
    session = Session._begin(setup, setup_text=setup_text, setup_path=setup_path, path=Path(path), pace=pace,
                             progress=progress, ask_pluck=ask_pluck)
    try:
        with session:
            run_setup(session, setup, duration_s, profile)
    except (Exception, KeyboardInterrupt):
        pass  # the run recorded why it ended
    outcome = session.close()  # already ended: the same outcome
    return outcome.status, outcome.reason
