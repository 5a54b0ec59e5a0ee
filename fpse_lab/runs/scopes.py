"""Where the time and the channels are in the CSV exports of common oscilloscopes.

Each ``_layout_*`` function looks at the parsed rows of a file (cells stripped, blank rows
removed) and returns a ``Layout`` if the file is in its vendor's format, else None. ``detect``
tries them in order and falls back to the generic form (one header row, time first). The
formats, as documented by each vendor (the test files in tests/data/ cite their sources):

- Tektronix TDS/TPS and older DPO/MSO ("spreadsheet" CSV): metadata as name/value pairs in
  columns 1-2 (``Record Length``, ``Sample Interval``, ``Source``, ``Vertical Units``,
  ``Horizontal Units``, ...), the samples in columns 4-5 (time, value) of every row.
- Tektronix MSO/DPO/MDO 3/4/5/6 series: a header block (``Model``, ``Firmware Version``,
  ``Waveform Type``, ``Horizontal Units``, ``Vertical Units``, ...), then ``TIME,CH1,...``.
- Rigol DS1000Z/MSO1000Z: ``X,CH1,...,Start,Increment,`` then ``Sequence,Volt,...,<start>,<inc>``
  and one row per sample numbered from 0 (t = start + X * increment; ``Second`` in place of
  ``Sequence`` means the first column is the time itself).
- Rigol MSO5000/DHO "save memory" (time-less): ``CH1(V),t0 = -25s, tInc = 2e-06s,`` and only
  the samples (t = t0 + i * tInc). Their "save screen" form ``Time(s),CH1(V)`` is generic.
- Keysight/Agilent InfiniiVision: ``x-axis,1,2`` then ``second,Volt,Volt``.
- Teledyne LeCroy: ``LECROY<model>,<serial>,Waveform``, ``Segments,1,SegmentSize,N``,
  ``Segment,TrigTime,TimeSinceSegment1``, ``#1,<date>,0``, then ``Time,Ampl``.
- PicoScope 6/7: ``Time,Channel A,...`` then the units in parentheses ``(ms),(V),...``
  (translated headers such as ``Zeit;Kanal A`` in localised exports).
- Generic: one header row, time first, units in brackets or parentheses (``time [ms]``,
  ``x_p (mm)``) or as a suffix (``time_s``); no unit on the time column means seconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from fpse_lab.errors import UserError

TIME_UNITS = {"s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
              "ms": 1e-3, "msec": 1e-3, "millisecond": 1e-3, "milliseconds": 1e-3,
              "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "usec": 1e-6, "microsecond": 1e-6, "microseconds": 1e-6,
              "ns": 1e-9, "nsec": 1e-9, "nanosecond": 1e-9, "nanoseconds": 1e-9}
TIME_NAMES = {"time", "t", "x", "x-axis", "zeit", "temps", "tiempo", "tempo", "czas", "tijd", "время", "时间"}


@dataclass(frozen=True)
class Column:
    index: int  # 0-based column in the file
    name: str
    unit: str = ""  # as written in the file ("Volt", "mV", "ms", ...)


@dataclass(frozen=True)
class Layout:
    """Where a file keeps its samples: t = time_offset_s + time_scale * (time column), or, without
    a time column, t = time_offset_s + time_scale * (row number from 0)."""

    format: str  # said in the output: "Rigol DS1000Z CSV export", ...
    data_row: int  # index (into the parsed rows) of the first sample row
    channels: tuple[Column, ...]
    time: Column | None
    time_scale: float = 1.0
    time_offset_s: float = 0.0
    notes: tuple[str, ...] = field(default=())


def time_factor(unit: str, path, what: str) -> float:
    """Seconds per ``unit``; UserError naming ``what`` if it is not a unit of time."""
    key = unit.strip().lower().replace("sec.", "s")
    if key == "":
        return 1.0
    if key not in TIME_UNITS:
        raise UserError(f"{path}: {what}: unit '{unit}' is not a unit of time (s, ms, us, ns)")
    return TIME_UNITS[key]


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _channel_name(name: str) -> str:
    """A Keysight/Rigol channel number ("1") named as on the scope's front panel ("CH1")."""
    return f"CH{name}" if name.isdigit() else name


_SUFFIX_UNIT = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\]]*)\]|\((?P<p>[^)]*)\))\s*$")


def split_header(cell: str) -> tuple[str, str | None]:
    """``x_p [mm]`` / ``Time(s)`` / ``CH1 (V)`` -> (name, unit); (cell, None) without a unit."""
    m = _SUFFIX_UNIT.match(cell)
    if m and m.group("name"):
        unit = m.group("b") if m.group("b") is not None else m.group("p")
        return m.group("name").strip(), unit.strip()
    return cell.strip(), None


def _row_dict(rows: list[list[str]], stop: int, first: int = 0) -> dict[str, list[str]]:
    """``{name: [values...]}`` of the name/value rows before ``stop`` (first cell at ``first``)."""
    out: dict[str, list[str]] = {}
    for row in rows[:stop]:
        if len(row) > first and row[first]:
            out.setdefault(row[first], row[first + 1:])
    return out


# --------------------------------------------------------------------------- vendors

def _layout_tektronix_tds(rows, path) -> Layout | None:
    if not rows or rows[0][0] != "Record Length" or len(rows[0]) < 5:
        return None
    meta = {row[0]: row[1] for row in rows if len(row) > 1 and row[0]}
    source = meta.get("Source", "CH1") or "CH1"
    time_unit = meta.get("Horizontal Units", "s")
    model = meta.get("Model Number", "")
    return Layout(
        format=f"Tektronix {model or 'TDS/TPS'} CSV export (metadata in columns 1-2, samples in 4-5)",
        data_row=0, channels=(Column(4, source, meta.get("Vertical Units", "")),),
        time=Column(3, "time", time_unit), time_scale=time_factor(time_unit, path, "Horizontal Units"),
    )


def _layout_tektronix_block(rows, path) -> Layout | None:
    if not rows or rows[0][0] != "Model":
        return None
    header = next((i for i, row in enumerate(rows) if row[0].upper() == "TIME"), None)
    if header is None:
        return None
    meta = _row_dict(rows, header)
    names = rows[header]
    n = next((i for i, name in enumerate(names[1:], start=1) if not name or name.upper() == "TIME"), len(names))
    units = meta.get("Vertical Units", [])
    time_unit = (meta.get("Horizontal Units") or ["s"])[0]
    model = (meta.get("Model") or [""])[0]
    channels = tuple(Column(c, names[c], units[c - 1] if c - 1 < len(units) else "") for c in range(1, n))
    notes: tuple[str, ...] = ()
    if n < len(names) and any(names[n:]):
        notes = (f"only the first group of columns ({', '.join(names[1:n])}) is read; "
                 f"the file has more after column {n + 1}",)
    return Layout(
        format=f"Tektronix {model} CSV export (header block, then TIME,{','.join(names[1:n])})".replace("  ", " "),
        data_row=header + 1, channels=channels, time=Column(0, "TIME", time_unit),
        time_scale=time_factor(time_unit, path, "Horizontal Units"), notes=notes,
    )


def _layout_rigol_sequence(rows, path) -> Layout | None:
    if len(rows) < 2 or rows[0][0] != "X" or "Start" not in rows[0] or "Increment" not in rows[0]:
        return None
    head, units = rows[0], rows[1]
    i_start, i_inc = head.index("Start"), head.index("Increment")
    start = _number(units[i_start]) if i_start < len(units) else None
    inc = _number(units[i_inc]) if i_inc < len(units) else None
    if start is None or inc is None or not inc > 0:
        raise UserError(f"{path}, row 2: Rigol export without a usable Start/Increment "
                        f"({units[i_start:i_inc + 1]!r}); the time axis cannot be rebuilt")
    channels = tuple(Column(c, head[c], units[c] if c < len(units) else "") for c in range(1, i_start) if head[c])
    first = units[0].lower()
    if first == "sequence":  # sample numbers: t = Start + X * Increment
        return Layout("Rigol DS1000Z CSV export (sample numbers, time from Start/Increment)", 2, channels,
                      Column(0, "X", ""), time_scale=inc, time_offset_s=start)
    return Layout("Rigol DS1000Z CSV export (time column)", 2, channels, Column(0, "X", units[0]),
                  time_scale=time_factor(units[0], path, "column X"))


_RIGOL_T0 = re.compile(r"^t0\s*=\s*(?P<v>[-+0-9.eE]+)\s*(?P<u>[a-zµμ]*)$", re.IGNORECASE)
_RIGOL_TINC = re.compile(r"^tInc\s*=\s*(?P<v>[-+0-9.eE]+)\s*(?P<u>[a-zµμ]*)$", re.IGNORECASE)


def _layout_rigol_timeless(rows, path) -> Layout | None:
    if not rows:
        return None
    head = rows[0]
    t0 = next((m for m in map(_RIGOL_T0.match, head) if m), None)
    tinc = next((m for m in map(_RIGOL_TINC.match, head) if m), None)
    if t0 is None or tinc is None:
        return None
    start = float(t0.group("v")) * time_factor(t0.group("u"), path, "t0")
    inc = float(tinc.group("v")) * time_factor(tinc.group("u"), path, "tInc")
    if not inc > 0:
        raise UserError(f"{path}, row 1: tInc = {tinc.group('v')} is not a positive time step")
    channels = []
    for c, cell in enumerate(head):
        if not cell or _RIGOL_T0.match(cell) or _RIGOL_TINC.match(cell):
            continue
        name, unit = split_header(cell)
        channels.append(Column(c, name, unit or ""))
    return Layout("Rigol CSV export (samples only, time from t0/tInc)", 1, tuple(channels), None,
                  time_scale=inc, time_offset_s=start)


def _layout_keysight(rows, path) -> Layout | None:
    if len(rows) < 2 or rows[0][0].lower() != "x-axis":
        return None
    head, units = rows[0], rows[1]
    channels = tuple(Column(c, _channel_name(head[c]), units[c] if c < len(units) else "")
                     for c in range(1, len(head)) if head[c])
    return Layout("Keysight/Agilent InfiniiVision CSV export (x-axis,1 / second,Volt)", 2, channels,
                  Column(0, "x-axis", units[0]), time_scale=time_factor(units[0], path, "x-axis"))


def _layout_lecroy(rows, path) -> Layout | None:
    if not rows or not rows[0][0].upper().startswith("LECROY"):
        return None
    header = next((i for i, row in enumerate(rows[:12]) if row[0].lower() == "time"), None)
    if header is None:
        raise UserError(f"{path}: LeCroy export without its 'Time,Ampl' header row")
    meta = _row_dict(rows, header)
    segments = meta.get("Segments", ["1"])[0]
    if segments not in ("", "1"):
        raise UserError(f"{path}: LeCroy export of {segments} segments; export one segment per file")
    names = rows[header]
    channels = tuple(Column(c, names[c], "V") for c in range(1, len(names)) if names[c])
    return Layout(f"LeCroy {rows[0][0][len('LECROY'):]} CSV export (header block, then Time,Ampl)".replace("  ", " "),
                  header + 1, channels, Column(0, "Time", "s"),
                  notes=("LeCroy exports carry no units: time taken as s, amplitude as V",))


_PARENS = re.compile(r"^\((?P<u>[^)]*)\)$")


def _layout_picoscope(rows, path) -> Layout | None:
    if len(rows) < 2 or len(rows[0]) < 2 or rows[0][0].lower() not in TIME_NAMES:
        return None
    matches = [_PARENS.match(c) for c in rows[1]]
    if len(matches) < len(rows[0]) or not all(matches[: len(rows[0])]):
        return None
    units = [m.group("u") if m else "" for m in matches]
    head = rows[0]
    channels = tuple(Column(c, head[c], units[c]) for c in range(1, len(head)) if head[c])
    unit = units[0]
    return Layout("PicoScope CSV export (units row in parentheses)", 2, channels, Column(0, head[0], unit),
                  time_scale=time_factor(unit, path, f"column '{head[0]}'"))


def _layout_generic(rows, path) -> Layout:
    head = rows[0]
    if all(_number(c.replace(",", ".")) is not None for c in head if c):
        raise UserError(f"{path}: the first row holds numbers, not column names; the file needs a header "
                        f"row naming time and channels (e.g. 'time [s],x_p [mm]')")
    cells = [split_header(c) for c in head]
    while cells and not cells[-1][0]:  # a trailing delimiter
        cells.pop()
    if len(cells) < 2:
        raise UserError(f"{path}: the header row has {len(cells)} column; need time and at least one channel")
    name, unit = cells[0]
    if unit is None:  # time_s, t_ms
        m = re.match(r"^(?P<n>.*?)[_ ](?P<u>s|ms|us|µs|ns)$", name)
        unit = m.group("u") if m else ""
    channels: list[Column] = []
    for i, (n, u) in enumerate(cells[1:], start=1):
        if not n:
            raise UserError(f"{path}: column {i + 1} of the header row has no name")
        channels.append(Column(i, n, u or ""))
    seen = [col.name for col in channels]
    for col in channels:
        if seen.count(col.name) > 1 or col.name == name:
            raise UserError(f"{path}: column name '{col.name}' appears twice in the header row")
    return Layout("CSV (header row, time in the first column)", 1, tuple(channels), Column(0, name, unit),
                  time_scale=time_factor(unit, path, f"the time column '{head[0]}'"))


LAYOUTS = (_layout_tektronix_tds, _layout_tektronix_block, _layout_rigol_sequence, _layout_rigol_timeless,
           _layout_keysight, _layout_lecroy, _layout_picoscope)


def detect(rows: list[list[str]], path) -> Layout:
    """The layout of a file's rows (see module docstring); UserError if none fits."""
    for layout in LAYOUTS:
        found = layout(rows, path)
        if found is not None:
            if not found.channels:
                raise UserError(f"{path}: {found.format}: no channel columns")
            return found
    return _layout_generic(rows, path)
