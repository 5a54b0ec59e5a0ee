"""What the recording commands do (``fpse-lab record``, ``simulate``, ``sweep``): a ``Lab`` run
under one signal guard for the whole command, returning how it ended.

The command line only parses its arguments and prints the ``Outcome``; a script would use
``fl.Lab`` directly. Ctrl-C and SIGTERM are the same here: the first of either interrupts the
run (which ends 'aborted', heater off), every later one is acknowledged and ignored until the
command is done, and if one came, the rest of a burst cannot kill the process with the
default action while it exits.
"""

from __future__ import annotations

import math
import signal
from dataclasses import dataclass
from typing import Callable, Sequence

from ..acquire.loop import Progress
from ..acquire.safety import SignalGuard
from ..acquire.session import Outcome, run_setup, simulated
from ..errors import UserError
from ..setupfile import Setup
from .lab import Lab


@dataclass(frozen=True)
class RunOptions:
    """How a recording command runs its Lab (see ``Lab.open``)."""

    output: str | None = None
    pace: bool = True
    seed: int | None = None
    progress: Callable[[Progress], None] | None = None
    ask_pluck: Callable[[], None] | None = None
    started: Callable[[Lab], None] | None = None  # called once the run file exists (the CLI says where it goes)


class InterruptedWhileStarting(Exception):
    """Ctrl-C or SIGTERM came while the rig and the run file were being set up (heater left off)."""


def run_lab(setup: Setup, body: Callable[[Lab], object], options: RunOptions, scheduled_plucks: bool = False) -> Outcome:
    """Open a Lab for ``setup``, run ``body(lab)`` in it and return how the run ended (every
    failure of the body is recorded by the run itself: 'failed' or 'aborted' with its reason)."""
    guard = SignalGuard()  # the run uses it: one burst of Ctrl-C / SIGTERM interrupts once, for the whole command
    guard.install()
    try:
        try:
            lab = Lab.open(setup, output=options.output, pace=options.pace, seed=options.seed,
                           progress=options.progress, ask_pluck=options.ask_pluck, scheduled_plucks=scheduled_plucks)
        except KeyboardInterrupt:
            raise InterruptedWhileStarting() from None
        if options.started is not None:
            options.started(lab)
        try:
            with lab:
                body(lab)
        except (Exception, KeyboardInterrupt):
            pass  # recorded: the run ended 'failed' or 'aborted' with its reason
        assert lab.outcome is not None
        return lab.outcome
    finally:
        guard.stopping = True
        guard.restore()
        if guard.signal is not None:
            # Interrupted by a signal, the process is about to exit 130: the rest of a burst must not kill it
            # with the default action while Python shuts down (which resets Python-level handlers, not SIG_IGN).
            for sig in guard.SIGNALS:
                signal.signal(sig, signal.SIG_IGN)


def run_duration(setup: Setup, duration_s: float | None) -> float | None:
    """The duration a recording will run (None: until its profile ends), checked before anything starts."""
    if duration_s is None and not setup.profile:
        duration_s = setup.duration_s
    if duration_s is None:
        return None
    if not math.isfinite(duration_s * setup.sensor.sample_rate_hz):
        raise UserError(f"duration {duration_s!r} s is not finite (or too long to count its samples); give a number of seconds")
    if round(duration_s * setup.sensor.sample_rate_hz) < 1:
        raise UserError(f"duration {duration_s!r} s would record no sample at {setup.sensor.sample_rate_hz:g} Hz")
    return duration_s


def record(setup: Setup, duration_s: float | None, options: RunOptions) -> Outcome:
    """``fpse-lab record``: hold the setup's setpoint, then run its profile (``duration_s``, if
    given, bounds it) or record for ``duration_s`` (default: the setup's ``duration_s``); the
    simulated finger plucks at ``sim.plucks`` when there is no profile."""
    duration = run_duration(setup, duration_s)
    return run_lab(setup, lambda lab: run_setup(lab, setup, duration_s if setup.profile else duration), options,
                   scheduled_plucks=not setup.profile)


def simulate(setup: Setup, duration_s: float, options: RunOptions) -> Outcome:
    """``fpse-lab simulate``: ``record`` on the simulated instruments, as fast as possible."""
    setup = simulated(setup)
    duration = run_duration(setup, duration_s)
    options = RunOptions(**{**options.__dict__, "pace": False})
    return run_lab(setup, lambda lab: run_setup(lab, setup, duration), options, scheduled_plucks=not setup.profile)


SWEEP_FLAGS = {"temperatures_c": "--temperatures", "rate_c_per_min": "--rate", "amplitude_m": "--amplitude",
               "plucks": "--plucks", "settle_within_c": "--settle-within", "settle_for_s": "--settle-for",
               "timeout_s": "--timeout"}


def sweep(setup: Setup, temperatures_c: Sequence[float], options: RunOptions, **sweep_options) -> Outcome:
    """``fpse-lab sweep``: ``lab.sweep(temperatures_c, **sweep_options)`` in one run; the step is
    validated as a setup's ``sweep`` step is (``setupfile.SweepStep``, ``profile_problems``:
    limits, ramp rate, the plucks on the probe's chart) before anything starts, each problem
    named by its command-line flag."""
    from pydantic import ValidationError

    from ..setupfile import SweepStep, profile_problems

    try:
        step = SweepStep(step="sweep", temperatures_c=list(temperatures_c), **sweep_options)
    except ValidationError as exc:
        e = exc.errors()[0]
        field = str(e["loc"][0]) if e["loc"] else ""
        raise UserError(f"{SWEEP_FLAGS.get(field, field)}: {e['msg']}, got {e.get('input')!r}") from None
    for message, (_, field) in profile_problems(setup, [step]):
        raise UserError(f"{SWEEP_FLAGS.get(field, field)}: {message}")
    return run_lab(setup, lambda lab: lab.sweep(temperatures_c, **sweep_options), options)
