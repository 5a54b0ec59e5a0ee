"""``fpse-lab recover``: make a killed run readable by plain HDF5 tools, in place."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("recover", help="make a killed run readable by plain HDF5 tools, in place")
    p.add_argument("run", type=Path)
    p.set_defaults(func=cmd_recover)


def cmd_recover(args) -> int:
    from ..app.runs import recover
    print(recover(args.run))
    return 0
