"""What every command shares: exit codes, the one-line-error argument parser, JSON output."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, NoReturn

from ..jsonio import dumps

EXIT_OK = 0
EXIT_FAILED = 1  # the run or the analysis failed (its reason is printed)
EXIT_USAGE = 2  # bad input: one line "error: ..." on stderr
EXIT_ABORTED = 130  # Ctrl-C or SIGTERM


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one ``error:`` line."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"error: {self.prog}: {message}\n")


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def print_json(obj: Any) -> None:
    """``obj`` (a result's ``to_dict()`` or plain values) as strict, indented JSON on stdout."""
    sys.stdout.write(dumps(obj, indent=2) + "\n")


def add_conversion_options(p: argparse.ArgumentParser) -> None:
    """--calibration FILE | --sensitivity V_PER_M: voltage channels to displacement."""
    conv = p.add_mutually_exclusive_group()
    conv.add_argument("--calibration", type=Path, metavar="FILE",
                      help="convert voltage channels to displacement with this Philtec calibration sheet "
                           "(a two-column gap,volts CSV or a setup file)")
    conv.add_argument("--sensitivity", type=positive, metavar="V_PER_M",
                      help="convert voltage channels to displacement: x = volts / V_PER_M")
