"""``fpse-lab record`` and ``fpse-lab simulate``: drive a setup's rig into a new run file (a ``Lab``)."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from ..errors import UserError
from .common import EXIT_ABORTED, EXIT_FAILED, positive


def add_parser(sub) -> None:
    p = sub.add_parser("record", help="record a run from a setup (simulated rig by default)")
    p.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    p.add_argument("--duration", type=positive, help="seconds to record (default: the setup's duration_s)")
    add_run_arguments(p)
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("simulate", help="simulate a setup's engine into a run file (no instruments)")
    p.add_argument("--setup", required=True, type=Path)
    p.add_argument("--duration", required=True, type=positive)
    p.add_argument("--output", required=True, type=Path)
    p.add_argument("--seed", type=seed, help="noise seed (default: the setup's sim.seed)")
    p.set_defaults(func=cmd_simulate)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """--output, --no-pace and --seed: what every recording command takes."""
    p.add_argument("--output", type=Path, metavar="RUN.h5", help="run file to create (.h5, must not exist; default: data/<name>-<UTC time>.h5)")
    p.add_argument("--no-pace", action="store_true", help="run the simulated rig as fast as it can, not in real time")
    p.add_argument("--seed", type=seed, metavar="N", help="noise seed of the simulated instruments (default: the setup's sim.seed; "
                                             "sim.seed: null gives a fresh one); the seed used is stored in the run")


def seed(text: str) -> int:
    """An argparse type: a whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def run_duration(setup, duration: float | None) -> float | None:
    """The duration a record will run (None: until its profile ends), checked before anything starts."""
    if duration is None and not setup.profile:
        duration = setup.duration_s
    if duration is None:
        return None
    if not math.isfinite(duration * setup.sensor.sample_rate_hz):
        raise UserError(f"duration {duration!r} s is not finite (or too long to count its samples); give a number of seconds")
    if round(duration * setup.sensor.sample_rate_hz) < 1:
        raise UserError(f"duration {duration!r} s would record no sample at {setup.sensor.sample_rate_hz:g} Hz")
    return duration


def open_lab(args, setup, scheduled_plucks: bool = False):
    """The ``Lab`` of a recording command, its path announced on stderr as soon as the file exists;
    ``scheduled_plucks``: the simulated finger plucks at the setup's ``sim.plucks`` (plain recordings)."""
    from ..app.lab import Lab

    lab = Lab.open(setup, output=args.output, pace=not args.no_pace, seed=args.seed, progress=args.progress,
                   ask_pluck=_ask_pluck, scheduled_plucks=scheduled_plucks)
    print(f"recording to {lab.path}", file=sys.stderr, flush=True)
    return lab


def report(outcome, what: str = "run") -> int:
    """Print the run file on stdout and, unless it ended complete, one ``error:`` line; the exit code."""
    print(outcome.path)
    if outcome.status == "aborted":
        print(f"error: {what} aborted ({outcome.reason}); everything recorded until then is in {outcome.path}",
              file=sys.stderr)
        return EXIT_ABORTED
    if outcome.status == "failed":
        where = f"everything recorded until then is in {outcome.path}" if outcome.file_finished else outcome.file_problem
        print(f"error: {what} failed ({outcome.reason}); {where}", file=sys.stderr)
        return EXIT_FAILED
    if not outcome.file_finished:
        print(f"error: {outcome.file_problem}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def run(args, setup, body, what: str = "run", scheduled_plucks: bool = False) -> int:
    """Open a Lab, run ``body(lab)`` in it, report how it ended (the run records every failure itself).

    SIGTERM is a Ctrl-C here: the first of either interrupts the run, every later one is
    acknowledged and ignored until the command has printed its report.
    """
    from ..acquire.progress import progress_reporter
    from ..acquire.safety import SignalGuard

    guard = SignalGuard()  # the run uses it: one burst of Ctrl-C / SIGTERM interrupts once, for the whole command
    guard.install()
    try:
        with progress_reporter(sys.stderr) as progress:
            args.progress = progress
            try:
                lab = open_lab(args, setup, scheduled_plucks)
            except KeyboardInterrupt:
                print(f"error: {what} interrupted while starting; the heater was switched off", file=sys.stderr)
                return EXIT_ABORTED
            try:
                with lab:
                    body(lab)
            except (Exception, KeyboardInterrupt):
                pass  # recorded: the run ended 'failed' or 'aborted' with its reason
        return report(lab.outcome, what)
    finally:
        guard.stopping = True
        guard.restore()
        if guard.signal is not None:
            # Interrupted by a signal, the process is about to exit 130: the rest of a burst must not kill it
            # with the default action while Python shuts down (which resets Python-level handlers, not SIG_IGN).
            for sig in guard.SIGNALS:
                signal.signal(sig, signal.SIG_IGN)


def cmd_record(args) -> int:
    from ..acquire.session import run_setup
    from ..app.setups import load_setup

    setup = load_setup(args.setup)
    duration = run_duration(setup, args.duration)
    return run(args, setup, lambda lab: run_setup(lab, setup, args.duration if setup.profile else duration),
               scheduled_plucks=not setup.profile)


def _ask_pluck() -> None:
    print("pluck the power piston now", file=sys.stderr, flush=True)


def cmd_simulate(args) -> int:
    from ..acquire.session import run_setup, simulated
    from ..app.setups import load_setup

    setup = simulated(load_setup(args.setup))
    duration = run_duration(setup, args.duration)
    args.no_pace = True
    return run(args, setup, lambda lab: run_setup(lab, setup, duration), "simulation", scheduled_plucks=not setup.profile)
