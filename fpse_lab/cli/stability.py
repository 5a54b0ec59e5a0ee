"""``fpse-lab stability``: equilibrium, modes, Hopf points and onset of a setup's engine (prints ``fl.stability``)."""

from __future__ import annotations

from pathlib import Path

from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("stability", help="equilibrium, modes, Hopf points and onset of a setup's engine model")
    p.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    p.add_argument("--sweep", action="append", default=[], metavar="PARAM=LO:HI:N[:log]",
                   help="sweep a parameter (a name such as hot_temperature_k or linear_damping, or a setup key "
                        "such as engine.load.linear_damping_n_s_per_m); may be given several times")
    p.add_argument("--plot", type=Path, help="write the stability figure (PNG, PDF, SVG)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=cmd_stability)


def cmd_stability(args) -> int:
    from ..app.stability import Sweep, stability
    from ..app.setups import load_setup

    sweeps = [Sweep.parse(text, source="--sweep") for text in args.sweep]
    setup = load_setup(args.setup)
    result = stability(setup, sweeps=sweeps, plot=args.plot)
    if args.json:
        print_json(result.to_dict())
    else:
        print(result.text())
    return 0
