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
from ..setupfile import Setup, check_simulation
from .loop import BLOCK_S, UNPACED_BLOCK_S, Acquisition, Background, Progress, RunFailed, utc_now
from .rig import build_rig
from .safety import SignalGuard, heater_off, shutdown_path
from .sweep import SweepPoint, run_sweep
from .tasks import Hold, Task
from .tec import TEC

WAIT_SLICE_S = 0.1  # a waiting call wakes at least this often (progress, Ctrl-C)
STOP_TIMEOUT_S = 5.0  # how long ending a run waits for the acquisition thread's last block
#: event kinds the recorder writes itself; ``mark`` refuses them so a run's events stay trustworthy
RECORDER_EVENTS = frozenset({"start", "stop", "safe", "error", "abort", "pluck", "pluck_prompt", "setpoint", "ramp",
                             "stable", "output", "record", "sweep_point", "decay_end"})
_KIND = re.compile(r"[A-Za-z][A-Za-z0-9_.-]{0,30}")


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


class _DeadlineReached(Exception):
    """Internal: the run's time limit (``run_profile(max_s=...)``) came during a call."""


class _Unclosed(Exception):
    """Internal: how the atexit hook ends a session nobody closed."""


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
        if setup.sensor.backend == "sim":  # the simulated engine must not run away or stall the run
            check_simulation(rig_setup or setup, setup_text, setup_path)
        guard, owned = SignalGuard.take()
        rig = writer = core = None
        try:
            base = Path(setup_path).parent if setup_path and Path(setup_path).is_file() else None
            rig = build_rig(rig_setup or setup, pace=pace, base_dir=base)
            writer = RunWriter(path)
            poll = setup.tec.poll_interval_s
            core = Acquisition(rig, writer, poll_interval_s=poll, block_s=BLOCK_S if pace else min(UNPACED_BLOCK_S, poll))
            session = cls(core, writer, rig, setup, guard, pace=pace, progress=progress, ask_pluck=ask_pluck)
            session._owns_guard = owned
            meta = {"backend": rig.backend, "clock": "real time" if pace else "simulated",
                    "instruments": rig.identity, **(metadata or {})}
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

    def sweep(self, temperatures_c: Sequence[float], **options) -> tuple[SweepPoint, ...]:
        """A temperature sweep; see ``fpse_lab.acquire.sweep.run_sweep`` for what it does and its options.

        Returns
        -------
        tuple of SweepPoint
            One per temperature: when it was stable, the noise floor, how each decay ended.
        """
        return run_sweep(self, temperatures_c, **options)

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
        """Refuse a temperature outside the setup's limits (or within the margin of the trip)
        before a ramp or sweep sets off towards it: the driver's own check, nothing is sent."""
        self._rig.tec.check_setpoint(t)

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
