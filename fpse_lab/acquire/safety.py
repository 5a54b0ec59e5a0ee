"""The heater's safe path: switched off and checked, whatever ends the run, however often Ctrl-C is pressed.

``heater_off(tec)`` asks the driver to make the controller safe (``make_safe``: output off,
never raising) and then reads the output state back; it retries, and says whether the output
was confirmed off. A run whose heater could not be confirmed off never ends 'complete'.

``SignalGuard`` owns SIGINT and SIGTERM while a run is open (main thread only). The first
one raises ``KeyboardInterrupt`` where the program is, so the run ends 'aborted'; every one
after it, and any that arrives while the run is shutting down (inside a function marked
``@shutdown_path``), is acknowledged on stderr and otherwise ignored, so nothing interrupts
switching the heater off and closing the run file. Instrument transactions and file writes
also hold signals back for their few milliseconds (``fpse_lab.runs.writer.hold_signals``).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, Callable, TypeVar

from ..runs.writer import hold_signals

HEATER_MAY_BE_ON = ("the TEC output could not be confirmed off: THE HEATER MAY STILL BE ON; switch the temperature "
                    "controller's output off at its front panel or unplug it")

_SHUTDOWN_CODE: set = set()
F = TypeVar("F", bound=Callable)


def shutdown_path(func: F) -> F:
    """Mark a function as part of ending a run: signals arriving inside it are deferred."""
    _SHUTDOWN_CODE.add(func.__code__)
    return func


@dataclass(frozen=True)
class HeaterOff:
    """What switching the heater off found: ``off`` (read back off), how many ``attempts``, and the problems met."""

    off: bool
    attempts: int
    problems: tuple[str, ...] = field(default=())

    def to_detail(self) -> dict:
        return {"tec_output_off": self.off, "attempts": self.attempts, "problems": list(self.problems)}


@shutdown_path
def heater_off(tec, attempts: int = 3, pause_s: float = 0.2) -> HeaterOff:
    """Switch the TEC output off and confirm it by reading it back; retry up to ``attempts`` times."""
    problems: list[str] = []
    for attempt in range(1, attempts + 1):
        try:
            with hold_signals():
                tec.make_safe()
                still_on = tec.output_on()
            if not still_on:
                return HeaterOff(True, attempt, tuple(problems))
            problems.append(f"attempt {attempt}: the output still reads on")
        except Exception as exc:  # the controller did not answer: try again, then report it
            problems.append(f"attempt {attempt}: {type(exc).__name__}: {exc}")
        if attempt < attempts:
            time.sleep(pause_s)
    return HeaterOff(False, attempts, tuple(problems))


def _in_shutdown(frame: FrameType | None) -> bool:
    while frame is not None:
        if frame.f_code in _SHUTDOWN_CODE:
            return True
        frame = frame.f_back
    return False


class SignalGuard:
    """SIGINT/SIGTERM handling for a run (or for a whole command that opens one); see the module docstring.

    One guard is active at a time: ``SignalGuard.active`` is the installed one, and a run that
    finds one (the command line's) uses it rather than installing its own, so the first signal
    of a burst interrupts once and the rest are acknowledged until the command has finished.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    active: SignalGuard | None = None

    def __init__(self) -> None:
        self.signal: int | None = None  # the signal that stopped the run, if one did
        self.acknowledged = 0  # signals deferred and ignored
        self.stopping = False  # set when the run begins to end: every signal from then on is deferred
        self._previous: dict[int, Any] = {}

    @property
    def reason(self) -> str:
        names = {int(signal.SIGINT): "Ctrl-C", int(signal.SIGTERM): "SIGTERM"}
        name = names.get(self.signal, "a signal") if self.signal is not None else "a signal"
        return f"interrupted by the user ({name})"

    @classmethod
    def take(cls) -> tuple[SignalGuard, bool]:
        """The active guard, or a new one installed; and whether the caller owns it (must ``restore`` it)."""
        if cls.active is not None:
            return cls.active, False
        guard = cls()
        return guard, guard.install()

    def install(self) -> bool:
        """Take SIGINT and SIGTERM over; False outside the main thread, where Python cannot."""
        if threading.current_thread() is not threading.main_thread() or self._previous:
            return False
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        SignalGuard.active = self
        return True

    def restore(self) -> None:
        """Give SIGINT and SIGTERM back to whoever had them."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        if SignalGuard.active is self:
            SignalGuard.active = None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.stopping or self.signal is not None or _in_shutdown(frame):
            self.acknowledged += 1
            os.write(2, b"fpse-lab: signal received again: already stopping (heater off, run file closed first); please wait\n")
            return
        self.signal = signum
        self.stopping = True
        raise KeyboardInterrupt
