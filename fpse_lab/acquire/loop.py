"""The acquisition core: reads the probe block by block, polls the TEC, and emits documents.

Documents follow Bluesky's model (plain dicts, see docs/run-file.md): ``start`` (metadata and
the verbatim setup), ``descriptor`` (streams and their fields), ``block`` (a block of samples
of one stream), ``event`` (pluck, setpoint, error, abort, safe, ...) and ``stop`` (exit
status). A writer subscribes by being passed as ``emit``; the core never knows it writes HDF5.

One ``Acquisition`` serves a whole run. ``step()`` reads one block from the probe, emits it
(with the simulated rig's ground truth), polls the TEC every ``poll_interval_s`` of run time
and emits that, and feeds both to the active tasks (``fpse_lab.acquire.tasks``), sending the
setpoints they ask for. Who calls ``step`` decides how time passes: the caller itself
(simulated time, ``pace=False``) or ``Background``, a thread that steps for the whole run
(real time, and always on lab hardware). Everything that touches the TEC or emits runs under
one lock, so the thread's polling and the user's TEC calls never interleave.

Any exception in a step (a driver fault, a write error) fails the run: an ``error`` event, the
heater switched off at once, and every later call raises ``RunFailed``. ``finish`` ends the
run whatever happened: heater off and read back (``fpse_lab.acquire.safety``), a last TEC row
showing the output off, the ``safe`` event, the instruments closed, the stop document.
"""

from __future__ import annotations

import json
import threading
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Callable

import numpy as np
from drivers.tec.controller import TECState

from .. import __version__
from ..runs.writer import RunFileError, hold_signals
from .rig import Rig
from .safety import HEATER_MAY_BE_ON, HeaterOff, heater_off, shutdown_path
from .tasks import Task

BLOCK_S = 0.1  # samples are read and emitted in blocks of this length (real time: the disk lags by ~0.6 s at most)
UNPACED_BLOCK_S = 0.5  # simulated time runs in longer blocks (at most a TEC poll interval): 2-3 times faster
LOCK_TIMEOUT_S = 10.0  # how long ending a run waits for a TEC call in progress before going ahead

Emit = Callable[[dict], None]


class RunFailed(RuntimeError):
    """The run has failed (an instrument fault, a write error, ...) and is ending 'failed'; see ``__cause__``.

    Every later call of the ``Lab`` raises it too; leaving the ``with`` block ends the run
    ``failed`` with the heater off, whatever the script does with the exception.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import fpse_lab as fl
    >>> text = pathlib.Path("configs/config2.yaml").read_text().replace(
    ...     "sim:", "sim:\\n  tec_faults: [{time_s: 0.2, kind: sensor_open}]", 1)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "fault.yaml"
    >>> _ = path.write_text(text)
    >>> with fl.Lab.open(fl.load_setup(path), output=path.with_suffix(".h5"), pace=False) as lab:
    ...     lab.tec.set(315.0)
    ...     try:
    ...         lab.record(seconds=1.0)
    ...     except fl.RunFailed as exc:
    ...         print(type(exc.__cause__).__name__)
    315.0
    TecFault
    >>> lab.outcome.status, lab.outcome.heater_off
    ('failed', True)
    """


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def describe(exc: BaseException) -> str:
    """One line saying what went wrong."""
    if isinstance(exc, RunFileError):
        return str(exc)
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class Progress:
    """What the command line shows while a run records."""

    elapsed_s: float
    left_s: float | None  # None: not known (a profile step, a soak)
    samples: int
    temperature_c: float | None
    activity: str | None = None  # what the run is doing: "record", "point 2/6 (143 C): soak", ...


def descriptor(rig: Rig) -> dict:
    fs = rig.sample_rate_hz
    streams = {
        "channels": {"sample_rate_hz": fs, "attrs": {"probe_channel": rig.probe_channel}, "fields": {
            "x_p": {"units": "m", "dtype": "float64", "description": "power-piston displacement from rest (Philtec probe)"},
            "probe_v": {"units": "V", "dtype": "float64", "description": "Philtec probe output voltage as sampled"},
        }},
        "tec": {"sample_rate_hz": None, "attrs": {"dialect": rig.tec_dialect}, "fields": {
            "temperature_c": {"units": "degC", "dtype": "float64", "description": "hot-end temperature (TEC thermistor)"},
            "setpoint_c": {"units": "degC", "dtype": "float64", "description": "TEC setpoint read back from the controller"},
            "current_a": {"units": "A", "dtype": "float64", "description": "TEC output current"},
            "output_on": {"units": "1", "dtype": "int8", "description": "TEC output enabled (1) or off (0)"},
        }},
    }
    if rig.truth is not None:
        streams["sim"] = {"sample_rate_hz": fs, "attrs": {"parameters_json": json.dumps(rig.truth_parameters)}, "fields": {
            "x_p_true": {"units": "m", "dtype": "float64", "description": "true power-piston displacement (simulation)"},
            "x_d_true": {"units": "m", "dtype": "float64", "description": "true displacer displacement (simulation)"},
            "hot_temperature_true_c": {"units": "degC", "dtype": "float64", "description": "true hot-end temperature (simulation)"},
        }}
    return {"kind": "descriptor", "streams": streams}


class Acquisition:
    """The acquisition of one run: see the module docstring."""

    def __init__(self, rig: Rig, emit: Emit, *, poll_interval_s: float, block_s: float = BLOCK_S):
        self.rig, self._sink = rig, emit
        self.fs = rig.sample_rate_hz
        self.block = max(1, int(round(block_s * self.fs)))
        self.poll_interval_s = float(poll_interval_s)
        self.samples = 0
        self.lock = threading.RLock()
        self.changed = threading.Condition(self.lock)  # notified after every step and on failure
        self.tasks: list[Task] = []
        self.reading: TECState | None = None  # the last TEC reading
        self.failure: BaseException | None = None
        self.reason = ""
        self.heater: HeaterOff | None = None
        self.begun = self.finished = False
        self.start_time: datetime | None = None  # the start document's time
        self._next_poll = 0.0

    @property
    def now_s(self) -> float:
        """Run time: seconds of samples acquired so far."""
        return self.samples / self.fs

    # -- the run ------------------------------------------------------------------------------
    def begin(self, start: dict) -> None:
        """Emit the start and descriptor documents, take the first TEC reading, start the probe."""
        with self.lock:
            self.start_time = datetime.now(timezone.utc)
            self._emit({"kind": "start", "time": self.start_time.isoformat(timespec="milliseconds"),
                        "software_version": __version__, **start})
            self.begun = True
            self._emit(descriptor(self.rig))
            self._drain_incidents()  # what configuring the instruments could not verify
            self.rig.start()  # acquiring before anything can switch the heater on
            self._poll()

    def check(self) -> None:
        """Raise ``RunFailed`` if the run has failed."""
        if self.failure is not None:
            raise RunFailed(self.reason) from self.failure

    def step(self, max_samples: int | None = None) -> None:
        """Acquire one block (at most ``max_samples``); a failure fails the run and raises ``RunFailed``."""
        self.check()
        try:
            self._step(self.block if max_samples is None else max(1, min(self.block, int(max_samples))))
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            self.fail(exc)
            raise RunFailed(self.reason) from exc

    def _step(self, n: int) -> None:
        volts, x = self.rig.probe.read(n)  # outside the lock: a real DAQ blocks here until the samples exist
        truth = self.rig.truth
        with self.lock:
            t = (self.samples + np.arange(n)) / self.fs
            self._emit({"kind": "block", "stream": "channels", "time": t, "data": {"x_p": x, "probe_v": volts}})
            if truth is not None:
                y = truth.last_truth
                self._emit({"kind": "block", "stream": "sim", "time": t, "data": {
                    "x_p_true": y[2], "x_d_true": y[0], "hot_temperature_true_c": np.full(n, self.rig.true_hot_c())}})
                for t_rel, x_rel in truth.take_releases():
                    self._emit({"kind": "event", "time_s": t_rel, "event": "pluck", "detail": {"amplitude_m": x_rel}})
            self.samples += n
            now = self.now_s
            for task in list(self.tasks):
                task.on_block(now, x)
            if now >= self._next_poll - 1e-9:
                self._poll()
            self.changed.notify_all()

    def _poll(self) -> None:
        now = self.now_s
        with hold_signals():
            try:
                state = self.rig.tec.state()
            finally:
                self._drain_incidents()
        self.reading = state
        self._emit_reading(now, state)
        self._next_poll = now + self.poll_interval_s
        for task in list(self.tasks):
            setpoint = task.on_tec(now, state)
            if setpoint is not None:
                with hold_signals():
                    self.rig.tec.set_setpoint_c(setpoint)

    def _emit_reading(self, now: float, state, emit: Emit | None = None) -> None:
        (emit or self._emit)({"kind": "block", "stream": "tec", "time": np.array([now]), "data": {
            "temperature_c": np.array([state.temperature_c]), "setpoint_c": np.array([state.setpoint_c]),
            "current_a": np.array([state.current_a]), "output_on": np.array([int(state.output_on)], dtype=np.int8)}})

    def event(self, kind: str, detail: dict, time_s: float | None = None) -> None:
        """Emit an event at ``time_s`` (default: now)."""
        with self.lock:
            self._emit({"kind": "event", "time_s": self.now_s if time_s is None else time_s, "event": kind,
                        "detail": detail})

    def tec_call(self, call: Callable):
        """Run ``call(tec)`` under the lock, signals held back; a failure of the run is raised first."""
        with self.lock:
            self.check()
            with hold_signals():
                try:
                    return call(self.rig.tec)
                finally:
                    self._drain_incidents()

    def _drain_incidents(self) -> None:
        """The TEC's survived retries and resyncs (``Rig.take_incidents``) as run events."""
        for kind, detail in self.rig.take_incidents():
            self._emit({"kind": "event", "time_s": self.now_s, "event": kind, "detail": detail})

    def add(self, task: Task) -> None:
        with self.lock:
            self.tasks.append(task)

    def remove(self, task: Task) -> None:
        with self.lock:
            if task in self.tasks:
                self.tasks.remove(task)

    # -- ending -----------------------------------------------------------------------------
    @shutdown_path
    def fail(self, exc: BaseException) -> None:
        """The run has failed: record why, switch the heater off now, wake every waiter."""
        with self.lock:
            if self.failure is not None:
                return
            self.failure, self.reason = exc, describe(exc)
            self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "error", "detail": {
                "reason": self.reason, "traceback": "".join(traceback.format_exception(exc, limit=8))}})
            self.heater = heater_off(self.rig.tec)
            self.changed.notify_all()

    @shutdown_path
    def finish(self, status: str, reason: str, *, traceback_text: str | None = None,
               end_time: Callable[[], str] = utc_now) -> tuple[str, str, HeaterOff, str | None]:
        """End the run; returns the (status, reason) recorded, what switching the heater off found,
        and the writer's complaint if the end could not be written (None when it was)."""
        locked = self.lock.acquire(timeout=LOCK_TIMEOUT_S)  # a hung TEC call must not keep the heater on
        try:
            problem = None
            if self.failure is not None:
                status, reason = "failed", self.reason
            elif status == "failed":
                self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "error",
                                    "detail": {"reason": reason, "traceback": traceback_text or ""}})
            if status == "aborted":
                self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "abort", "detail": {"reason": reason}})
            heater = heater_off(self.rig.tec)
            if heater.off:
                try:  # the last TEC row shows the output off
                    with hold_signals():
                        final = self.rig.tec.state()
                    self._emit_reading(self.now_s, final, self._emit_quietly)
                except Exception:
                    pass  # the output read back off; the row is a nicety
            self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "safe", "detail": heater.to_detail()})
            if not heater.off:
                status, reason = "failed", HEATER_MAY_BE_ON + (f" (and before that: {reason})" if reason else "")
                self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "error",
                                    "detail": {"reason": reason, "problems": list(heater.problems)}})
            counts = self._probe_counts()
            if any(counts.values()):
                self._emit_quietly({"kind": "event", "time_s": self.now_s, "event": "probe_range", "detail": counts})
            self.rig.close()
            try:
                self._sink({"kind": "stop", "time": end_time(), "status": status, "reason": reason, "attrs": counts})
            except RunFileError as exc:
                problem = str(exc)
            self.finished = True
            return status, reason, heater, problem
        finally:
            if locked:
                self.lock.release()

    def _probe_counts(self) -> dict[str, int]:
        """Samples the probe could not convert (outside its calibration chart: NaN displacement)
        and samples on the ADC's rails (clipped), over the whole run."""
        probe = self.rig.probe
        return {"probe_out_of_range_samples": int(getattr(probe, "out_of_range_count", 0)),
                "probe_rail_samples": int(getattr(probe, "rail_count", 0))}

    def _emit(self, doc: dict) -> None:
        """Hand a document to the writer; a run file that cannot take more fails the run."""
        try:
            self._sink(doc)
        except RunFileError as exc:
            self.fail(exc)
            raise RunFailed(self.reason) from exc

    def _emit_quietly(self, doc: dict) -> None:
        """Emit while ending: a file that cannot take it any more must not stop the heater going off."""
        try:
            self._sink(doc)
        except RunFileError:
            pass


class Background:
    """Steps an acquisition in a thread for the whole run (real time, lab hardware)."""

    def __init__(self, core: Acquisition):
        self.core = core
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="fpse-lab acquisition", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.core.step()
            except BaseException:  # step() has failed the run (heater off, waiters woken)
                return

    @property
    def alive(self) -> bool:
        return self.thread.is_alive()

    @shutdown_path
    def stop(self, timeout_s: float = 5.0) -> bool:
        """Stop after the block in progress; True if the thread ended within ``timeout_s``."""
        self._stop.set()
        if self.thread.is_alive() and self.thread is not threading.current_thread():
            self.thread.join(timeout_s)
        return not self.thread.is_alive()
