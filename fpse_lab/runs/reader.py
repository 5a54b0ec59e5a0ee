"""Read run files: finished, still being written, or left behind by a killed writer.

``open_run`` never modifies the user's file.  A finished file opens normally; a file whose
writer is live or was killed in SWMR mode (superblock flags set) opens as a SWMR reader, which
sees everything up to the writer's last flush (call ``Run.refresh()`` to follow a live run);
a file killed outside SWMR mode is recovered into a temporary copy, deleted on close.

A damaged file never gives an h5py traceback: a truncated file, a checksum error, a missing
dataset, a wrong layout or a dataset claiming more samples than the file holds is a
``UserError`` naming the file (``error: FILE: ...`` on the command line), and the message
points to ``fpse-lab recover``. What can be read but is not right is kept and reported in
``Run.problems`` (a blank or unreadable event row, streams whose fields have different
lengths), never silently dropped; every length the reader gives is bounded by the samples the
file really holds, so the work of a reader is bounded by the data present.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from fpse_lab.errors import UserError
from fpse_lab.runs.h5channel import H5_ERRORS, H5Channel, damaged, python_value as _python, read_samples, stored_length
from fpse_lab.runs.recover import (
    FLAG_SWMR_WRITE, FLAG_WRITE, global_heap_damage, open_readonly, recover_run, superblock_of_run,
    writer_alive,
)
from fpse_lab.runs.writer import LIBVER, STOP_STATUSES, TEXT, field_names, stream_groups, to_json


@dataclass(frozen=True)
class Event:
    time_s: float  # seconds since the run's start_time
    kind: str  # "pluck", "setpoint", "error", "abort", ...
    detail: dict


@dataclass(frozen=True)
class Analysis:
    name: str  # the dataset's name under /analysis
    time: str  # ISO 8601 UTC, when it was stored
    software_version: str
    result: dict


_SCALE_ATTRS = {"CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST"}  # HDF5 dimension-scale bookkeeping


def _attrs(obj: h5py.HLObject) -> dict:
    return {key: _python(value) for key, value in obj.attrs.items() if key not in _SCALE_ATTRS}


MAX_SAMPLE_RATE_HZ = 1e9  # a stream's sample_rate_hz attribute above this is not a rate
RUN_STATUSES = ("running", *STOP_STATUSES)


class Stream:
    """One stream group: its time axis and its fields as lazy channels."""

    def __init__(self, group: h5py.Group, source, live: bool = False):
        self.name = group.name.lstrip("/")
        self.source = source
        self.attrs = _attrs(group)
        rate = float(group.attrs.get("sample_rate_hz", math.nan))
        if not (math.isnan(rate) or 0 < rate <= MAX_SAMPLE_RATE_HZ):
            raise UserError(f"{source}: damaged run file: stream {self.name!r} has sample_rate_hz = {rate}")
        self.sample_rate_hz: float | None = None if math.isnan(rate) else rate  # None: irregular
        self.fields = {name: H5Channel(group[name], name, source, live) for name in field_names(group)}
        self._time = H5Channel(group["time"], "time", source, live)
        for ch in self.fields.values():  # a sampled field has its stream's rate
            if self.sample_rate_hz is not None and ch.sample_rate_hz != self.sample_rate_hz:
                if not math.isnan(ch.sample_rate_hz):
                    raise UserError(f"{source}: damaged run file: {ch.dataset.name} has sample_rate_hz = {ch.sample_rate_hz}, "
                                    f"its stream {self.sample_rate_hz}")
                ch.sample_rate_hz = self.sample_rate_hz

    def __len__(self) -> int:
        """Samples present in the time axis and every field (a live file may be mid-append)."""
        return min([len(self._time), *(len(ch) for ch in self.fields.values())])

    def lengths(self) -> dict[str, int]:
        """Samples held by the time axis and each field."""
        return {"time": len(self._time), **{n: len(ch) for n, ch in self.fields.items()}}

    def times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Sample times in seconds since the run's start_time."""
        stop = len(self) if stop is None else min(stop, len(self))
        return self._time.read(start, stop)

    def read(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """``{"time": ..., field: ...}`` for samples start..stop, all the same length, stored dtypes."""
        stop = len(self) if stop is None else min(stop, len(self))
        stop = max(start, stop)
        return {"time": self.times(start, stop),
                **{n: read_samples(ch.dataset, start, stop, self.source) for n, ch in self.fields.items()}}

    def refresh(self) -> None:
        for ch in [self._time, *self.fields.values()]:
            ch.refresh()


class Run:
    """An open run file.  Use as a context manager or call ``close()``."""

    def __init__(self, file: h5py.File, path: Path, tmpdir: str | None = None):
        self.path = path
        self.live = file.swmr_mode  # opened as a SWMR reader: the writer is running or was killed
        self.recovered_copy = tmpdir is not None  # killed outside SWMR mode: reading a recovered copy
        self._file = file
        self._tmpdir = tmpdir
        #: What is wrong with the file but was read anyway (damaged event rows, uneven streams).
        self.problems: list[str] = []
        self.attrs = _attrs(file)
        if self.attrs.get("status") not in RUN_STATUSES:
            raise UserError(f"{path}: damaged run file: its status is {str(self.attrs.get('status'))[:40]!r}, "
                            f"not one of {', '.join(RUN_STATUSES)}")
        self.streams = {name: Stream(group, path, self.live) for name, group in stream_groups(file).items()}
        channels = self.streams.get("channels")
        if channels is not None and channels.sample_rate_hz is None:
            raise UserError(f"{path}: damaged run file: the probe channels have no sample_rate_hz")
        if not self.live:  # a finished file's streams are cut to a common length by the writer and by recover
            for stream in self.streams.values():
                lengths = stream.lengths()
                if len(set(lengths.values())) > 1:
                    self.problems.append(f"stream {stream.name!r}: its datasets hold different numbers of samples "
                                         f"({', '.join(f'{k} {v}' for k, v in lengths.items())}); read up to {len(stream)}")
        self._events = self._read_events()

    @property
    def status(self) -> str:
        return self.attrs["status"]

    @property
    def setup_text(self) -> str:
        try:
            text = self._file["setup"][()]
        except H5_ERRORS as exc:
            raise damaged(self.path, "/setup", exc) from None
        return text.decode("utf-8", "replace") if isinstance(text, bytes) else str(text)

    @property
    def metadata(self) -> dict:
        try:
            value = json.loads(self.attrs.get("metadata_json", "{}"))
        except (TypeError, ValueError):
            value = None
        if not isinstance(value, dict):
            self._problem("the metadata_json attribute is not a JSON object; ignored")
            return {}
        return value

    def _problem(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)

    @property
    def channels(self) -> dict[str, H5Channel]:
        """The probe channels (stream "channels"), read lazily."""
        stream = self.streams.get("channels")
        return dict(stream.fields) if stream else {}

    @property
    def events(self) -> list[Event]:
        """The run's events, oldest first; a damaged row is skipped or kept without detail (see ``problems``)."""
        return list(self._events)

    def _read_events(self) -> list[Event]:
        if "events" not in self._file:
            return []
        try:
            table = self._file["events"]
            n = stored_length(table, self.path, self.live, kinds="V")
            rows = read_samples(table, 0, n, self.path) if n else []
            names = table.dtype.names or ()
        except H5_ERRORS as exc:
            raise damaged(self.path, "/events", exc) from None
        if names and not {"time_s", "kind", "detail"} <= set(names):
            raise UserError(f"{self.path}: not an fpse-lab run file layout: /events has columns {list(names)}")
        events, problems = events_from_rows(rows)
        for problem in problems:
            self._problem(problem)
        return events

    @property
    def analyses(self) -> list[Analysis]:
        """Identification results stored by ``write_analysis``, oldest first; unreadable ones are reported in ``problems``."""
        out = []
        try:
            group = self._file.get("analysis", {})
            items = sorted(group.items())
        except H5_ERRORS as exc:
            raise damaged(self.path, "/analysis", exc) from None
        for name, ds in items:
            try:
                result = json.loads(ds[()].decode("utf-8"))
                out.append(Analysis(name, _python(ds.attrs["time"]), _python(ds.attrs["software_version"]), result))
            except (*H5_ERRORS, UnicodeDecodeError) as exc:
                self._problem(f"/analysis/{name} cannot be read ({str(exc)[:80]}); skipped")
        return out

    def refresh(self) -> None:
        """Follow a live run: see the samples and events flushed since opening."""
        if self.live:
            for stream in self.streams.values():
                stream.refresh()
            if "events" in self._file:
                try:
                    self._file["events"].refresh()
                except H5_ERRORS as exc:
                    raise damaged(self.path, "/events", exc) from None
                self._events = self._read_events()

    def close(self) -> None:
        try:
            self._file.close()
        except H5_ERRORS:  # HDF5 may fail to close a damaged file it read; nothing was written
            pass
        if self._tmpdir:
            shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self) -> Run:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, status={self.status!r}, streams={list(self.streams)})"


def events_from_rows(rows) -> tuple[list[Event], list[str]]:
    """The events of the rows of an ``/events`` table, and what was wrong with damaged rows."""
    events, problems = [], []
    for i, row in enumerate(rows):
        event, problem = event_from_row(row, i)
        if problem:
            problems.append(problem)
        if event is not None:
            events.append(event)
    return events, problems


def event_from_row(row, index: int) -> tuple[Event | None, str | None]:
    """An ``Event`` from a row of ``/events``, and what was wrong with the row (None if nothing).

    A blank row (an append interrupted between growing the table and filling it) is skipped;
    a row whose detail is not a JSON object keeps its time and kind with an empty detail.
    """
    def text(value) -> str:
        return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)

    try:
        time_s, kind, detail = float(row["time_s"]), text(row["kind"]), text(row["detail"])
    except (KeyError, ValueError, TypeError, IndexError):
        return None, f"event row {index} cannot be read; skipped"
    if not kind and not detail:
        return None, f"event row {index} is blank (an append was interrupted); skipped"
    try:
        value = json.loads(detail) if detail else {}
    except ValueError:
        value = None
    if not isinstance(value, dict):
        return Event(time_s, kind, {}), (f"event row {index} ({kind!r} at {time_s:g} s): its detail is not a JSON "
                                         f"object ({detail[:40]!r}); kept without detail")
    return Event(time_s, kind, value), None


def _h5open(path: Path, source: Path | None = None, swmr: bool = False) -> h5py.File:
    try:
        return open_readonly(path, swmr)
    except H5_ERRORS as e:
        raise damaged(source or path, "the file", e) from None


def open_run(path: str | os.PathLike) -> Run:
    """Open a run file for reading, whatever state its writer left it in.

    Parameters
    ----------
    path
        The run file (``.h5``).

    Returns
    -------
    Run
        Open; close it (or use it as a context manager).

    Raises
    ------
    UserError
        If the file is missing, not a regular file, not an fpse-lab run file, truncated or
        damaged; the message names the file and says what to do.
    """
    path = Path(path)
    sb = superblock_of_run(path, "not an fpse-lab run file (no HDF5 1.10 superblock)")
    heaps = global_heap_damage(path, sb)
    if heaps:  # HDF5 would loop forever reading it
        raise UserError(f"{path}: damaged run file: the global heap at byte {heaps[0].collection} (attributes, /setup) "
                        f"is broken; `fpse-lab recover {path}` copies what can be read into a new file")
    size = os.path.getsize(path)  # after reading the superblock: a live file only grows
    if size < sb.eof:
        raise UserError(f"{path}: truncated file ({size} bytes, HDF5 expects {sb.eof}): its end was never written "
                        f"(a write error, a full disk?); `fpse-lab recover {path}` copies what can be read into a new file")
    tmpdir = None
    if sb.flags & FLAG_SWMR_WRITE:
        f = _h5open(path, swmr=True)
    elif sb.flags & FLAG_WRITE:  # killed while not in SWMR mode: read a recovered copy
        tmpdir = tempfile.mkdtemp(prefix="fpse-lab-run-")
        copy = Path(tmpdir) / path.name
        try:
            shutil.copyfile(path, copy)
            report = recover_run(copy)
        except (UserError, OSError) as e:
            shutil.rmtree(tmpdir, ignore_errors=True)
            raise UserError(f"{path}: open for writing by another program, or its writer died ({e})") from None
        f = _h5open(report.output or copy, path)
    else:
        f = _h5open(path)
    try:
        if "status" not in f.attrs or "setup" not in f:
            raise UserError(f"{path}: not an fpse-lab run file (no 'status' attribute or /setup)")
        return Run(f, path, tmpdir)
    except BaseException as exc:
        try:
            f.close()
        except H5_ERRORS:
            pass
        if tmpdir:
            shutil.rmtree(tmpdir, ignore_errors=True)
        if isinstance(exc, H5_ERRORS):
            raise damaged(path, "its groups and attributes", exc) from None
        raise


def write_analysis(path: str | os.PathLike, result: dict, software_version: str) -> str:
    """Store an identification result as JSON under ``/analysis/<timestamp>``; return its path.

    Only adds a dataset: samples, events and setup are never touched.  A running run (or one
    whose writer died, until ``fpse-lab recover``) is refused.
    """
    path = Path(path)
    with open_run(path) as run:
        if run.live or run.recovered_copy or run.status == "running":
            if writer_alive(run.attrs):
                raise UserError(f"{path}: the run is still running (being recorded); its analysis can be stored in it "
                                f"only once it has ended: use `fpse-lab identify --no-store {path}` to analyse it now")
            raise UserError(
                f"{path}: its writer died while the run was {run.status!r}; analysis is stored only in finished runs: "
                f"`fpse-lab recover {path}` first, or `fpse-lab identify --no-store {path}`"
            )
    now = datetime.now(timezone.utc)
    text = to_json(result)
    try:
        f = h5py.File(path, "r+", libver=LIBVER)
    except OSError as e:
        raise UserError(f"{path}: cannot open run file for writing ({e})") from None
    with f:
        group = f.require_group("analysis")
        name = now.strftime("%Y%m%dT%H%M%S.%fZ")
        while name in group:
            name += "_"
        ds = group.create_dataset(name, data=text, dtype=TEXT)
        ds.attrs["software_version"] = software_version
        ds.attrs["time"] = now.isoformat(timespec="microseconds")
        return ds.name
