"""``fpse-lab stability``: equilibrium, modes and Hopf points of a setup's engine."""

from __future__ import annotations

from pathlib import Path

from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("stability", help="equilibrium, modes, Hopf points of a setup's engine")
    p.add_argument("--setup", required=True, type=Path)
    p.add_argument("--sweep", action="append", default=[], metavar="PARAM=LO:HI:N", help="sweep a parameter")
    p.add_argument("--plot", type=Path)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_stability)


def cmd_stability(args) -> int:
    from ..model.stability import format_text, stability_report
    from ..setupfile import load_setup

    setup, _ = load_setup(args.setup)
    report = stability_report(setup, sweeps=args.sweep, plot=args.plot)
    if args.json:
        print_json(report)
    else:
        print(format_text(report))
    return 0
