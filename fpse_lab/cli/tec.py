"""``fpse-lab tec read|set|off|list``: the TEC controller a setup names, from the command line."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import EXIT_FAILED, print_json


def _temperature(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a temperature: {text!r}") from None
    return value


def add_parser(sub) -> None:
    p = sub.add_parser("tec", help="read, set, switch off or find the TEC controller")
    tec = p.add_subparsers(dest="tec_command", required=True, parser_class=type(p))
    r = tec.add_parser("read", help="temperature, setpoint, output, current, voltage, mode, condition, identity")
    r.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    r.add_argument("--json", action="store_true", help="print JSON")
    r.set_defaults(func=cmd_read)
    s = tec.add_parser("set", help="program mode, drive, limits and the setpoint, and verify them")
    s.add_argument("temperature_c", type=_temperature, metavar="TEMP_C", help="new setpoint, degC")
    s.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    s.add_argument("--on", action="store_true", help="switch the output on afterwards")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_set)
    o = tec.add_parser("off", help="switch the output off and check it")
    o.add_argument("--setup", required=True, type=Path, help="setup file (YAML)")
    o.add_argument("--json", action="store_true", help="print JSON")
    o.set_defaults(func=cmd_off)
    ls = tec.add_parser("list", help="VISA resources and serial ports, with *IDN? where they answer")
    ls.add_argument("--visa-library", help="VISA backend: @py, or file.yaml@sim (default: the system's)")
    ls.add_argument("--json", action="store_true", help="print JSON")
    ls.set_defaults(func=cmd_list)


def _show(reading, as_json: bool) -> None:
    if as_json:
        print_json(reading.to_dict())
    else:
        print(reading.text())


def cmd_read(args) -> int:
    from ..app.tec import tec_read
    _show(tec_read(args.setup), args.json)
    return 0


def cmd_set(args) -> int:
    from ..app.tec import tec_set
    _show(tec_set(args.setup, args.temperature_c, on=args.on), args.json)
    return 0


def cmd_off(args) -> int:
    import sys

    from drivers.errors import DriverError

    from ..app.tec import tec_off
    try:
        _show(tec_off(args.setup), args.json)
    except DriverError as exc:
        if "may still be on" not in str(exc):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def cmd_list(args) -> int:
    from ..app.tec import tec_list
    found = tec_list(args.visa_library)
    if args.json:
        print_json(found)
    else:
        for item in found:
            print(f"{item['resource']:40s} {item['identity'] or '(no answer)'}"
                  + (f"   [{item['dialect']}]" if item["dialect"] else ""))
    return 0
