"""``fpse-lab record`` and ``fpse-lab simulate``: drive a setup's rig into a new run file (a ``Lab``)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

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
    p.set_defaults(func=cmd_simulate, no_pace=True)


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


def options(args):
    """The ``RunOptions`` of a recording command's arguments (progress is added by ``run``)."""
    from ..app.recording import RunOptions

    def started(lab) -> None:
        print(f"recording to {lab.path}", file=sys.stderr, flush=True)

    return RunOptions(output=args.output, pace=not args.no_pace, seed=args.seed, ask_pluck=_ask_pluck, started=started)


def run(args, start, what: str = "run") -> int:
    """``start(options)`` (an ``app.recording`` function) with progress on stderr; print the outcome."""
    from ..app.recording import InterruptedWhileStarting
    from .progress import progress_reporter

    with progress_reporter(sys.stderr) as progress:
        try:
            outcome = start(replace(options(args), progress=progress))
        except InterruptedWhileStarting:
            print(f"error: {what} interrupted while starting; the heater was switched off", file=sys.stderr)
            return EXIT_ABORTED
    return report(outcome, what)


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


def cmd_record(args) -> int:
    from ..app.recording import record
    from ..app.setups import load_setup

    setup = load_setup(args.setup)
    return run(args, lambda opts: record(setup, args.duration, opts))


def _ask_pluck() -> None:
    print("pluck the power piston now", file=sys.stderr, flush=True)


def cmd_simulate(args) -> int:
    from ..app.recording import simulate
    from ..app.setups import load_setup

    setup = load_setup(args.setup)
    return run(args, lambda opts: simulate(setup, args.duration, opts), "simulation")
