"""``fpse-lab schema``: the JSON schema of setup files, for editors."""

from __future__ import annotations

from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("schema", help="print the JSON schema of setup files")
    p.set_defaults(func=cmd_schema)


def cmd_schema(args) -> int:
    from ..app.setups import setup_schema
    print_json(setup_schema())
    return 0
