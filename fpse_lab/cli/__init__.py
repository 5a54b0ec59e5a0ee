"""The ``fpse-lab`` command line: a thin printer of the public API.

One module per command (``record``, ``identify``, ...), each with ``add_parser(subparsers)``
that registers its arguments and the function to run. Every mistake a user can make (a
missing or broken file, a typo'd key, a bad value, an existing output path) prints one line
``error: ...`` on stderr and exits with code 2.
"""

from __future__ import annotations

import sys

from ..errors import UserError
from . import identify, record, recover, schema, stability, summary, sweep, tec
from .common import EXIT_ABORTED, EXIT_FAILED, EXIT_USAGE, Parser  # noqa: F401  (the exit codes are API)

COMMANDS = (record, sweep, recover, identify, summary, stability, tec, schema)  # each adds its subcommand(s), in help order


def build_parser() -> Parser:
    from .. import __version__

    parser = Parser(prog="fpse-lab", description="Record, identify and model free-piston Stirling engine experiments.")
    parser.add_argument("--version", action="version", version=f"fpse-lab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from drivers.errors import DriverError
    try:
        return int(args.func(args) or 0)
    except (UserError, DriverError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
