"""``fpse-lab record`` and ``fpse-lab simulate``: drive a setup's rig into a new run file."""

from __future__ import annotations

import signal
import sys
from datetime import datetime, timezone
from pathlib import Path

from ..errors import UserError
from .common import EXIT_ABORTED, EXIT_FAILED, positive


def add_parser(sub) -> None:
    p = sub.add_parser("record", help="record a run from a setup (simulated rig by default)")
    p.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    p.add_argument("--duration", type=positive, help="seconds to record (default: the setup's duration_s)")
    p.add_argument("--output", type=Path, help="run file to create (must not exist; default: data/<name>-<UTC time>.h5)")
    p.add_argument("--no-pace", action="store_true", help="run the simulated rig as fast as it can, not in real time")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("simulate", help="simulate a setup's engine into a run file (no instruments)")
    p.add_argument("--setup", required=True, type=Path)
    p.add_argument("--duration", required=True, type=positive)
    p.add_argument("--output", required=True, type=Path)
    p.set_defaults(func=cmd_simulate)


def new_run_path(name: str, folder: Path = Path("data")) -> Path:
    """A fresh run path under ``folder``: ``<name>-<UTC timestamp>.h5``, never an existing file."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = folder / f"{name}-{stamp}.h5"
    k = 1
    while path.exists():
        path = folder / f"{name}-{stamp}-{k}.h5"
        k += 1
    return path


def check_new_output(path: Path) -> Path:
    if path.exists():
        raise UserError(f"{path}: already exists; a run file is never overwritten (choose another --output)")
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: output folder does not exist")
    return path


def _terminate(signum, frame):
    raise KeyboardInterrupt


def cmd_record(args) -> int:
    from ..acquire.progress import progress_reporter
    from ..acquire.session import record_run
    from ..setupfile import load_setup

    setup, text = load_setup(args.setup)
    if args.output is not None:
        path = check_new_output(args.output)
    else:
        Path("data").mkdir(exist_ok=True)
        path = new_run_path(setup.name)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with progress_reporter(sys.stderr) as progress:
            status, reason = record_run(setup, text, str(args.setup), path, args.duration, pace=not args.no_pace,
                                        progress=progress, ask_pluck=_ask_pluck)
    except KeyboardInterrupt:  # a second Ctrl-C while the writer closes
        status, reason = "aborted", "interrupted"
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(path)
    if status == "aborted":
        print(f"error: run aborted; everything recorded until then is in {path}", file=sys.stderr)
        return EXIT_ABORTED
    if status == "failed":
        print(f"error: run failed ({reason}); everything recorded until then is in {path}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _ask_pluck() -> None:
    print("pluck the power piston now", file=sys.stderr, flush=True)


def cmd_simulate(args) -> int:
    from ..acquire.session import record_run, simulated
    from ..setupfile import load_setup

    setup, text = load_setup(args.setup)
    path = check_new_output(args.output)
    status, reason = record_run(simulated(setup), text, str(args.setup), path, args.duration, pace=False)
    print(path)
    if status != "complete":
        print(f"error: simulation {status} ({reason}); the run file is {path}", file=sys.stderr)
        return EXIT_FAILED
    return 0
