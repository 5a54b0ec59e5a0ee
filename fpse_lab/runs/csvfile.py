"""Reading a CSV file as oscilloscopes export it.

A header row, then one row per sample: the first column is time in seconds, every other
column a channel named by its header, with an optional unit in brackets (``x_p [mm]``; the
samples are kept in that unit, nothing is converted). Empty cells and ``nan`` are NaN samples
(holes); anything else that is not a number is an error. The sample rate comes from the time
column, which must increase uniformly (each step within 5 % of the mean step, and no sample
more than half a step from the uniform grid).
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fpse_lab.errors import UserError
from fpse_lab.analysis.channel import ArrayChannel

_HEADER = re.compile(r"^\s*(?P<name>.*?)\s*(?:\[(?P<unit>[^\]]*)\])?\s*$")
STEP_TOLERANCE = 0.05  # relative, per time step


@dataclass
class CsvRun:
    source: str
    channels: dict[str, ArrayChannel]
    events: list = field(default_factory=list)


def read_csv(path) -> CsvRun:
    """Channels of a CSV file (see module docstring); UserError names the file, row and column."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a CSV file") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not a text CSV file ({exc.reason} at byte {exc.start})") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if not rows:
        raise UserError(f"{path}: the file is empty")
    header = [_split_header(h) for h in rows[0]]
    if len(header) < 2:
        raise UserError(f"{path}: the header row has {len(header)} column; need time and at least one channel")
    names = [n for n, _ in header]
    for i, (name, _) in enumerate(header):
        if not name:
            raise UserError(f"{path}: column {i + 1} of the header row has no name")
        if names.index(name) != i:
            raise UserError(f"{path}: column name '{name}' appears twice in the header row")
    time_unit = header[0][1]
    if time_unit not in (None, "s"):
        raise UserError(f"{path}: the time column '{rows[0][0]}' must be in seconds, not '{time_unit}'")
    body = rows[1:]
    if len(body) < 2:
        raise UserError(f"{path}: {len(body)} data row(s); need at least two to know the sample rate")
    data = np.empty((len(body), len(header)))
    for r, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise UserError(f"{path}, row {r}: {len(row)} columns, the header has {len(header)}")
        for c, cell in enumerate(row):
            data[r - 2, c] = _number(cell, path, r, rows[0][c], time=c == 0)
    t = data[:, 0]
    fs = _sample_rate(t, path)
    channels = {
        name: ArrayChannel(name=name, units=unit or "", sample_rate_hz=fs, data=data[:, c].copy(), t0_s=float(t[0]))
        for c, (name, unit) in enumerate(header) if c > 0
    }
    return CsvRun(source=str(path), channels=channels)


def _split_header(cell: str) -> tuple[str, str | None]:
    m = _HEADER.match(cell)
    unit = m.group("unit")
    return m.group("name"), (unit.strip() if unit is not None else None)


def _number(cell: str, path, row: int, column: str, time: bool) -> float:
    text = cell.strip()
    if not time and text.lower() in ("", "nan"):
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{path}, row {row}, column '{column}': {cell!r} is not a number") from None
    if time and not math.isfinite(value):
        raise UserError(f"{path}, row {row}, column '{column}': time {cell!r} is not a finite number")
    return value


def _sample_rate(t: np.ndarray, path) -> float:
    """1 / step of a uniformly increasing time column; the error names the first bad row
    (the sample after step i is on file row i + 3: the header is row 1)."""
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        raise UserError(f"{path}, row {i + 3}: time {t[i + 1]:g} s does not increase (previous {t[i]:g} s)")
    typical = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - typical) > STEP_TOLERANCE * typical)
    if off.size:
        i = int(off[0])
        raise UserError(f"{path}, row {i + 3}: time step {steps[i]:.6g} s differs from the usual step "
                        f"{typical:.6g} s; the samples must be uniformly spaced")
    n = t.size
    dt = (t[-1] - t[0]) / (n - 1)
    drift = np.abs(t - (t[0] + dt * np.arange(n)))
    if drift.max() > 0.5 * dt:
        i = int(np.argmax(drift))
        raise UserError(f"{path}, row {i + 2}: time {t[i]:g} s is {drift[i] / dt:.2g} steps off a uniform "
                        f"grid; the samples must be uniformly spaced")
    return float(1.0 / dt)
