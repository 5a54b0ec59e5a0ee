"""``fpse-lab sweep``: a temperature sweep (ramp, soak, plucks and their decays at each temperature), one run file."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import positive
from .record import add_run_arguments, run


def temperatures(text: str) -> list[float]:
    """An argparse type: ``START:STOP:COUNT`` or ``T1,T2,...`` (C)."""
    from ..app.setups import parse_temperatures

    try:
        return parse_temperatures(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def whole(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 100:
        raise argparse.ArgumentTypeError(f"must be from 1 to 100, got {text}")
    return value


def add_parser(sub) -> None:
    from ..defaults import SWEEP_RATE_C_PER_MIN, SWEEP_SETTLE_FOR_S, SWEEP_SETTLE_WITHIN_C, SWEEP_TIMEOUT_S

    p = sub.add_parser("sweep", help="temperature sweep: at each hot-end temperature ramp, soak, pluck and record decays",
                       description="For each temperature: ramp to it, soak until the hot end is stable, then pluck "
                                   "the piston and record each decay until it has died out, all in one run file.")
    p.add_argument("--setup", required=True, type=Path, metavar="FILE", help="setup file (YAML)")
    p.add_argument("--temperatures", required=True, type=temperatures, metavar="START:STOP:COUNT",
                   help="hot-end temperatures, C: START:STOP:COUNT (e.g. 100:315:6) or T1,T2,...")
    p.add_argument("--plucks", type=whole, default=3, metavar="N", help="plucks (decays) at each temperature (default 3)")
    p.add_argument("--settle-within", type=positive, default=SWEEP_SETTLE_WITHIN_C, metavar="C",
                   help=f"stable when within this many C of the setpoint (default {SWEEP_SETTLE_WITHIN_C:g})")
    p.add_argument("--settle-for", type=positive, default=SWEEP_SETTLE_FOR_S, metavar="S",
                   help=f"... for this many seconds (default {SWEEP_SETTLE_FOR_S:g})")
    p.add_argument("--rate", type=positive, default=SWEEP_RATE_C_PER_MIN, metavar="C_PER_MIN",
                   help=f"ramp rate between temperatures, C per minute (default {SWEEP_RATE_C_PER_MIN:g})")
    p.add_argument("--timeout", type=positive, default=SWEEP_TIMEOUT_S, metavar="S",
                   help=f"fail if a temperature is not stable after this many seconds (default {SWEEP_TIMEOUT_S:g})")
    p.add_argument("--amplitude", type=positive, default=0.002, metavar="M",
                   help="simulated rig: piston displacement at each release, m (default 0.002); on the lab rig "
                        "you pluck by hand")
    add_run_arguments(p)
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    from ..app.recording import sweep
    from ..app.setups import load_setup

    setup = load_setup(args.setup)
    return run(args, lambda opts: sweep(setup, args.temperatures, opts, plucks=args.plucks,
                                        settle_within_c=args.settle_within, settle_for_s=args.settle_for,
                                        rate_c_per_min=args.rate, timeout_s=args.timeout,
                                        amplitude_m=args.amplitude), "sweep")
