"""Opening what a user has recorded: an fpse-lab run file or an oscilloscope / DAQ CSV export.

``open_run(path)`` returns a ``Run``: its channels (read lazily from HDF5, in memory for CSV),
events, status, setup, stored analyses and the hot-end temperature record (``HotEnd``: the TEC
stream ``/tec/temperature_c`` of a run file, or a CSV column in °C). It wraps
``fpse_lab.runs.reader.open_run`` (which reads finished, live and killed runs without changing
them) and ``fpse_lab.runs.csvfile.read_csv``.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import UserError

CSV_SUFFIXES = (".csv", ".tsv", ".txt")
RUN_SUFFIXES = (".h5", ".hdf5")
TEC_STREAM, TEC_FIELD = "tec", "temperature_c"


@dataclass(frozen=True)
class HotEnd:
    """The hot-end temperature as recorded: sample times (s, run time) and readings (°C)."""

    time_s: np.ndarray
    temperature_c: np.ndarray
    source: str  # where it was read: "/tec/temperature_c", "column 'T'"

    def during(self, windows) -> tuple[float | None, float | None]:
        """Mean and standard deviation of the readings inside the ``(t0, t1)`` windows; with no
        reading inside, the value interpolated at the windows' middle (spread None). (None,
        None) when nothing was recorded."""
        t, v = self.time_s, self.temperature_c
        ok = np.isfinite(t) & np.isfinite(v)
        t, v = t[ok], v[ok]
        windows = [(a, b) for a, b in windows if a is not None and b is not None]
        if t.size == 0 or not windows:
            return None, None
        inside = np.zeros(t.size, dtype=bool)
        for a, b in windows:
            inside |= (t >= a) & (t <= b)
        if inside.sum() >= 2:
            return float(v[inside].mean()), float(v[inside].std())
        mids = [(a + b) / 2 for a, b in windows]
        return float(np.mean(np.interp(mids, t, v))), None


class Run:
    """An open run file or CSV export. Use as a context manager or call ``close()``.

    Attributes
    ----------
    path : Path
    name : str
        The file name without its suffix.
    format : str
        What the file is: ``"fpse-lab run file"`` or the CSV layout recognised
        (``"Rigol DS1000Z CSV export ..."``).
    status : str or None
        ``running``, ``complete``, ``aborted``, ``failed``; None for a CSV export.
    channels : dict
        Sampled channels (``fpse_lab.analysis.channel.Channel``) by name.
    events : list
        ``Event(time_s, kind, detail)`` of the run (empty for CSV).
    hot_end : HotEnd or None
    notes : list of str
        What the reader converted (units, holes).
    """

    def __init__(self, path: Path, *, format: str, channels: Mapping[str, Any], events=(), status: str | None = None,
                 attrs: Mapping | None = None, reader=None, hot_end: HotEnd | None = None, notes=()):
        self.path = Path(path)
        self.name = self.path.stem
        self.format = format
        self.channels = dict(channels)
        self.events = list(events)
        self.status = status
        self.attrs = dict(attrs or {})
        self.hot_end = hot_end
        self.notes = list(notes)
        self._reader = reader  # fpse_lab.runs.reader.Run for run files

    @property
    def is_run_file(self) -> bool:
        return self._reader is not None

    @property
    def live(self) -> bool:
        """The file's writer is still running, or died without closing it."""
        return bool(self._reader is not None and (self._reader.live or self._reader.recovered_copy))

    @property
    def setup_text(self) -> str | None:
        return None if self._reader is None else self._reader.setup_text

    @property
    def setup_name(self) -> str | None:
        return self.attrs.get("setup_name")

    @property
    def setup(self):
        """The run's setup (``fpse_lab.setupfile.Setup``) parsed from ``/setup``; None for CSV."""
        if self.setup_text is None:
            return None
        from ..setupfile import parse_setup
        return parse_setup(self.setup_text, f"{self.path}:/setup")

    @property
    def analyses(self) -> list:
        """Results stored in ``/analysis`` by earlier ``identify`` calls, oldest first."""
        return [] if self._reader is None else self._reader.analyses

    @property
    def n_samples(self) -> int:
        return max((len(ch) for ch in self.channels.values()), default=0)

    def writer_state(self) -> str:
        """For a live file: ``"recording"`` when its writer process runs on this machine,
        ``"dead"`` when it does not, ``"unknown"`` when it was written on another machine."""
        pid, host = self.attrs.get("writer_pid"), self.attrs.get("writer_host")
        from ..runs.writer import host_name

        if not pid or host != host_name():
            return "unknown"
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return "dead"
        except PermissionError:
            return "recording"
        try:  # a killed writer not yet reaped by its parent is a zombie: dead all the same
            with open(f"/proc/{int(pid)}/stat") as f:
                if f.read().rsplit(")", 1)[-1].split()[0] == "Z":
                    return "dead"
        except OSError:
            pass
        return "recording"

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, {self.format}, status={self.status!r}, channels={list(self.channels)})"


def open_run(path: str | os.PathLike) -> Run:
    """Open a run file (``.h5``) or a CSV export for reading; nothing in it is changed.

    Parameters
    ----------
    path : str or path-like
        An fpse-lab run file (finished, still being recorded, or killed) or an oscilloscope /
        DAQ CSV export (``.csv``, ``.tsv``, ``.txt``).

    Returns
    -------
    Run
        Close it (or use ``with``) when done.

    Raises
    ------
    UserError
        The file does not exist, is a folder, or cannot be read; the message names it.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> with fl.open_run("data/config2.h5") as run:          # doctest: +SKIP
    ...     print(run.status, list(run.channels), run.hot_end.source)
    complete ['probe_v', 'x_p'] /tec/temperature_c
    """
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a run file or CSV export")
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.suffix.lower() in CSV_SUFFIXES:
        return _open_csv(path)
    from ..runs.reader import open_run as open_h5
    reader = open_h5(path)
    try:
        hot_end = None
        tec = reader.streams.get(TEC_STREAM)
        if tec is not None and TEC_FIELD in tec.fields:
            n = len(tec)
            hot_end = HotEnd(tec.times(0, n), tec.fields[TEC_FIELD].read(0, n), f"/{TEC_STREAM}/{TEC_FIELD}")
        fmt = "fpse-lab run file" + (" (recovered copy of a killed run)" if reader.recovered_copy else "")
        return Run(path, format=fmt, channels=reader.channels, events=reader.events, status=reader.status,
                   attrs=reader.attrs, reader=reader, hot_end=hot_end,
                   notes=[*reader.problems, *_probe_notes(reader.attrs)])
    except BaseException:
        reader.close()
        raise


def _open_csv(path: Path) -> Run:
    from ..runs.csvfile import read_csv
    csv = read_csv(path)
    channels, notes, hot_end = {}, list(csv.notes), None
    for name, ch in csv.channels.items():
        if ch.units == "degC" and hot_end is None:
            hot_end = HotEnd(ch.times(), ch.read(), f"column '{name}'")
            notes.append(f"column '{name}' (°C) read as the hot-end temperature")
        else:
            channels[name] = ch
    return Run(path, format=csv.format, channels=channels, hot_end=hot_end, notes=notes)


def expand_inputs(inputs) -> tuple[list[Path], list[str]]:
    """The files named by ``inputs`` (paths, folders, glob patterns), in order, each once.

    A folder gives its run files and CSV exports (sorted); a pattern that the shell did not
    expand (``'data/*.h5'``) is expanded here. Returns (files, problems): a problem is one line
    naming an input that gave no file.
    """
    files: list[Path] = []
    problems: list[str] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in RUN_SUFFIXES + CSV_SUFFIXES)
            if not found:
                problems.append(f"{p}: folder holds no run file (.h5) or CSV export")
        elif not p.exists() and glob.has_magic(str(item)):
            found = sorted(Path(q) for q in glob.glob(str(item)) if Path(q).is_file())
            if not found:
                problems.append(f"{item}: no file matches")
        else:
            found = [p]
        for q in found:
            if q not in files:
                files.append(q)
    return files, problems


def _probe_notes(attrs: Mapping) -> list[str]:
    """What the recording counted of the probe's samples it could not use (run attributes
    ``probe_out_of_range_samples``: outside the calibration chart, NaN displacement;
    ``probe_rail_samples``: on the ADC's rails, clipped)."""
    notes = []
    lost, railed = int(attrs.get("probe_out_of_range_samples", 0) or 0), int(attrs.get("probe_rail_samples", 0) or 0)
    if lost:
        notes.append(f"{lost} probe sample(s) fell outside the calibration chart (recorded as NaN displacement)")
    if railed:
        notes.append(f"{railed} probe sample(s) sat on the ADC's rails (the input was clipped)")
    return notes


def recover(path: str | os.PathLike):
    """Finish a killed run in place, or salvage a damaged one beside it (``fpse-lab recover``).

    See ``fpse_lab.runs.recover.recover_run``: returns its ``RecoverReport`` (``str()`` is what
    the command prints); UserError for a file that is not a run or cannot be recovered.
    """
    from ..runs.recover import recover_run
    return recover_run(path)
