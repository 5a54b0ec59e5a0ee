"""Reading the CSV files oscilloscopes and DAQ programs export, without editing them.

``read_csv(path)`` finds the delimiter (``,`` ``;`` or tab) and a decimal comma from the
sample rows, the vendor's layout (``scopes.detect``: Tektronix, Rigol, Keysight, LeCroy,
PicoScope, or a generic header row with time first), and returns the channels in memory with
the format it recognised, said in ``CsvRun.format``. Time in ms, us or ns is converted to
seconds; channel units come from the header: volts (``Volt``, ``mV``, ...) are converted to V,
lengths and other units are kept as written (``degC`` for a temperature column).

Empty cells, ``nan`` and PicoScope's over-range marks (``∞``) are NaN samples (holes; the
over-range ones are counted in ``CsvRun.notes``); anything else that is not a number is an
error naming the file, row and column. The sample rate comes from the time column, which must
increase uniformly (each step within 5 % of the usual step, no sample more than half a step
off the uniform grid); files without a time column (Rigol's time-less export) give it in
their header.
"""

from __future__ import annotations

import csv
import math
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.errors import UserError
from fpse_lab.runs.scopes import Layout, detect

STEP_TOLERANCE = 0.05  # relative, per time step
SNIFF_ROWS = 40  # rows from the end of the file that choose the delimiter
DELIMITERS = (",", ";", "\t")
_OVER_RANGE = {"∞", "+∞", "-∞", "inf", "+inf", "-inf", "infinity", "-infinity"}
_VOLTS = {"v": 1.0, "volt": 1.0, "volts": 1.0, "mv": 1e-3, "millivolt": 1e-3, "millivolts": 1e-3,
          "uv": 1e-6, "µv": 1e-6, "μv": 1e-6, "kv": 1e3}
_TEMPERATURE = {"degc", "°c", "c", "celsius", "deg c", "℃"}
NUL = b"\x00"
_NO_UNIT = {"", "u", "?", "1"}  # Tektronix writes U for divisions (no physical unit)


@dataclass
class CsvRun:
    source: str
    channels: dict[str, ArrayChannel]
    events: list = field(default_factory=list)
    format: str = "CSV"  # what was recognised, for the output: vendor layout, delimiter, decimal comma
    notes: list[str] = field(default_factory=list)  # conversions and holes the reader made


def read_csv(path) -> CsvRun:
    """Channels of a CSV export (see module docstring); UserError names the file, row and column."""
    path = Path(path)
    text = _read_text(path)
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip(" \t,;")]
    if not lines:
        raise UserError(f"{path}: the file is empty")
    delimiter, decimal_comma = _sniff([line for _, line in lines[-SNIFF_ROWS:]])
    numbers = [n for n, _ in lines]
    rows = [[cell.strip() for cell in row] for row in csv.reader([line for _, line in lines], delimiter=delimiter)]
    layout = detect(rows, path)
    body, body_lines = rows[layout.data_row:], numbers[layout.data_row:]
    if len(body) < 2:
        raise UserError(f"{path}: {len(body)} data row(s); need at least two to know the sample rate")
    width = max(c.index for c in (*layout.channels, *([layout.time] if layout.time else []))) + 1
    _check_widths(path, layout, rows[layout.data_row - 1] if layout.data_row else None, body, body_lines, width)
    notes = list(layout.notes)
    if layout.time is not None:
        t_raw = _column(path, body, body_lines, layout.time.index, layout.time.name, decimal_comma, time=True)[0]
        t = layout.time_offset_s + layout.time_scale * t_raw
        fs = _sample_rate(t, path, body_lines)
        t0 = float(t[0])
        if layout.time_scale != 1.0 and layout.time.unit:
            notes.append(f"time in {layout.time.unit} converted to s")
    else:
        fs, t0 = 1.0 / layout.time_scale, layout.time_offset_s
    channels = {}
    for col in layout.channels:
        values, over = _column(path, body, body_lines, col.index, col.name, decimal_comma, time=False)
        unit, factor = channel_unit(col.unit)
        if factor != 1.0:
            values = values * factor
            notes.append(f"{col.name}: {col.unit} converted to {unit}")
        if over:
            notes.append(f"{col.name}: {over} over-range sample(s) (∞ in the file) read as holes")
        if col.name in channels:
            raise UserError(f"{path}: column name '{col.name}' appears twice in the header row")
        channels[col.name] = ArrayChannel(name=col.name, units=unit, sample_rate_hz=fs, data=values, t0_s=t0)
    fmt = layout.format
    extra = [f"delimiter {_DELIMITER_NAMES[delimiter]}"] if delimiter != "," else []
    if decimal_comma:
        extra.append("decimal comma")
    if extra:
        fmt += "; " + ", ".join(extra)
    return CsvRun(source=str(path), channels=channels, format=fmt, notes=notes)


_DELIMITER_NAMES = {",": "','", ";": "';'", "\t": "tab"}


def channel_unit(unit: str) -> tuple[str, float]:
    """(unit as fpse-lab writes it, factor to it) of a header's unit: ``mV`` -> (``V``, 1e-3)."""
    u = unicodedata.normalize("NFC", unit.strip())
    key = u.lower()
    if key in _VOLTS:
        return "V", _VOLTS[key]
    if key in _TEMPERATURE:
        return "degC", 1.0
    if key in _NO_UNIT:
        return "", 1.0
    return u, 1.0


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a CSV file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if NUL in data[:65536]:
        raise UserError(f"{path}: not a text CSV file (a NUL byte at byte {data.index(NUL)})")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("cp1252", errors="replace")  # Windows scope software: µs, ° in cp1252


_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")


def _sniff(lines: list[str]) -> tuple[str, bool]:
    """The delimiter whose split makes the (last) rows numbers, and whether they use a decimal comma."""
    best, best_score = ",", -1.0
    for d in DELIMITERS:
        score = 0.0
        for line in lines:
            cells = [c.strip() for c in line.split(d)]
            full = [c for c in cells if c]
            if len(cells) >= 2 and full and all(_NUMBER.match(c) and (d != "," or "," not in c) for c in full):
                score += 1
        if score > best_score:
            best, best_score = d, score
    decimal_comma = best != "," and any(re.search(r"\d,\d", line) for line in lines)
    return best, decimal_comma


def _check_widths(path, layout: Layout, header, body, body_lines, width: int) -> None:
    """A sample row with cells past the header's columns is an error (a shifted or merged row)."""
    if layout.time is None or layout.data_row == 0:
        return
    n_header = len([c for c in header if c]) if header else width
    for row, line in zip(body, body_lines):
        if len(row) > max(width, n_header) and any(row[max(width, n_header):]):
            raise UserError(f"{path}, row {line}: {len([c for c in row if c])} columns, the header has {n_header}")


def _column(path, body, body_lines, index: int, name: str, decimal_comma: bool, time: bool) -> tuple[np.ndarray, int]:
    """Column ``index`` of the sample rows as float64 (NaN for holes) and its over-range count."""
    cells = np.array([row[index] if index < len(row) else "" for row in body], dtype=object).astype(str)
    if decimal_comma:
        cells = np.char.replace(cells, ",", ".")
    lower = np.char.lower(cells)
    over = np.isin(lower, list(_OVER_RANGE))
    empty = (lower == "") | (lower == "nan")
    holes = empty | over
    if time and holes.any():
        i = int(np.flatnonzero(holes)[0])
        raise UserError(f"{path}, row {body_lines[i]}, column '{name}': time {body[i][index] if index < len(body[i]) else ''!r} "
                        f"is not a finite number")
    cells = np.where(holes, "nan", cells)
    try:
        values = cells.astype(np.float64)
    except ValueError:
        for i, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise UserError(f"{path}, row {body_lines[i]}, column '{name}': {body[i][index]!r} is not a number") from None
        raise
    if time and not np.isfinite(values).all():
        i = int(np.flatnonzero(~np.isfinite(values))[0])
        raise UserError(f"{path}, row {body_lines[i]}, column '{name}': time {body[i][index]!r} is not a finite number")
    return values, int(over.sum())


def _sample_rate(t: np.ndarray, path, lines: list[int]) -> float:
    """1 / step of a uniformly increasing time column; the error names the first bad file row."""
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        raise UserError(f"{path}, row {lines[i + 1]}: time {t[i + 1]:g} s does not increase (previous {t[i]:g} s); "
                        f"the time column must increase")
    typical = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - typical) > STEP_TOLERANCE * typical)
    if off.size:
        i = int(off[0])
        raise UserError(f"{path}, row {lines[i + 1]}: time step {steps[i]:.6g} s differs from the usual step "
                        f"{typical:.6g} s; the samples must be uniformly spaced")
    n = t.size
    dt = (t[-1] - t[0]) / (n - 1)
    drift = np.abs(t - (t[0] + dt * np.arange(n)))
    if drift.max() > 0.5 * dt:
        i = int(np.argmax(drift))
        raise UserError(f"{path}, row {lines[i]}: time {t[i]:g} s is {drift[i] / dt:.2g} steps off a uniform "
                        f"grid; the samples must be uniformly spaced")
    if not math.isfinite(dt) or dt <= 0:
        raise UserError(f"{path}: the time column does not increase")
    return float(1.0 / dt)
