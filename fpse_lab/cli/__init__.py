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
from .common import EXIT_ABORTED, EXIT_FAILED, EXIT_OK, EXIT_USAGE, Parser  # noqa: F401  (the exit codes are API)

COMMANDS = (record, sweep, recover, identify, summary, stability, tec, schema)  # each adds its subcommand(s), in help order


EPILOG = """\
a day in the lab (every setup in configs/ runs on the simulated rig):
  fpse-lab record --setup configs/config2.yaml          record a run (pluck, decay) into data/
  fpse-lab identify data/config2-*.h5                    damping ratio and frequencies of each decay
  fpse-lab identify RUN --fit                            fit the thesis's magnetic-spring engine model
  fpse-lab sweep --setup FILE --temperatures 100:315:6   decays over the hot-end temperature
  fpse-lab summary RUN --plot onset.png                  zeta(T), f_n(T) and the measured onset
  fpse-lab stability --setup FILE                        what the model predicts (modes, Hopf points)
  fpse-lab tec read --setup FILE                         the temperature controller's state

fpse-lab COMMAND --help tells more. Exit codes: 0 done, 1 the run or an analysis failed
(the reason is printed), 2 bad input (nothing was written), 130 interrupted."""


def build_parser() -> Parser:
    import argparse

    from .. import __version__

    parser = Parser(prog="fpse-lab", description="Record, identify and model free-piston Stirling engine experiments.",
                    epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"fpse-lab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:  # a bare `fpse-lab`: what it can do
        parser.print_help()
        return EXIT_USAGE
    from drivers.errors import DriverError
    try:
        return int(args.func(args) or 0)
    except (UserError, DriverError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `fpse-lab identify ... | head`: the reader has gone, nothing to report
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
