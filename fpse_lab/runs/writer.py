"""Write a run to one HDF5 file by subscribing to the acquisition's documents.

The acquisition loop emits plain-dict documents (start, descriptor, block, event, stop; see
docs/run-file.md) and ``RunWriter`` turns them into the run-file layout; it never talks to
hardware.  Crash safety comes from HDF5 SWMR (single writer, multiple readers) mode: every
group, dataset and attribute is created by the descriptor document, after which the file only
grows by appends, and a flush at least every ``flush_interval_s`` leaves a consistent file on
disk.  If the process dies the file still says ``status = 'running'``;
``fpse_lab.runs.recover.recover_run`` finishes it.
"""

from __future__ import annotations

import math
import os
import socket
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from fpse_lab.errors import UserError
from fpse_lab.jsonio import dumps

# HDF5 1.10 file format: readable by 1.10 tools and still allows SWMR.  HDF5 2.0's "latest"
# writes dimension scales with references that 1.10 cannot read.
LIBVER = ("v110", "v110")
STOP_STATUSES = ("complete", "aborted", "failed")
TEXT = h5py.string_dtype("utf-8")
# The events table: fixed-length UTF-8 strings, so every row lives in the table's own chunks
# and grows by plain SWMR appends (variable-length strings would go to the global heap);
# stored null-terminated so h5dump prints them without padding: a field holds size - 1 bytes.
KIND_BYTES = 32
DETAIL_BYTES = 4096
EVENT_DTYPE = np.dtype(
    [("time_s", "<f8"), ("kind", h5py.string_dtype("utf-8", KIND_BYTES)), ("detail", h5py.string_dtype("utf-8", DETAIL_BYTES))]
)
FIELD_DTYPES = ("float64", "float32", "int8")


def now_iso() -> str:
    """The current time, ISO 8601 in UTC."""
    return datetime.now(timezone.utc).isoformat(timespec="microseconds")


def to_json(obj) -> str:
    """JSON text of metadata, event details or results (``fpse_lab.jsonio.dumps``)."""
    return dumps(obj)


def chunk_length(sample_rate_hz: float | None) -> int:
    """Chunk length in samples: about a second of data, a power of two in [1 Ki, 64 Ki].

    Irregular streams (sample_rate_hz None, e.g. a polled TEC) get 512-sample chunks.
    """
    if not sample_rate_hz:
        return 512
    return int(min(65536, max(1024, 2 ** math.ceil(math.log2(sample_rate_hz)))))


def stream_groups(f: h5py.File) -> dict[str, h5py.Group]:
    """The stream groups of a run file: every top-level group holding a ``time`` dataset."""
    return {name: g for name, g in f.items() if isinstance(g, h5py.Group) and "time" in g}


def field_names(group: h5py.Group) -> list[str]:
    """The sampled fields of a stream group (every dataset but its time axis)."""
    return [name for name, ds in group.items() if name != "time" and isinstance(ds, h5py.Dataset)]


def finish_run(f: h5py.File, status: str, reason: str, end_time: str) -> None:
    """Record how a run ended, and each field's ``t0_s`` (time of its first sample)."""
    f.attrs["status"] = status
    f.attrs["reason"] = reason
    f.attrs["end_time"] = end_time
    for group in stream_groups(f).values():
        time_ds = group["time"]
        if time_ds.shape[0]:
            t0 = float(time_ds[0])
            for name in field_names(group):
                group[name].attrs["t0_s"] = t0


def append(ds: h5py.Dataset, values: np.ndarray) -> None:
    """Grow a resizable 1-D dataset by ``values``."""
    n = ds.shape[0]
    ds.resize((n + len(values),))
    ds[n:] = values


def _attr_value(value):
    """HDF5 attributes hold str, bool, int, float natively; anything else is stored as JSON text."""
    return value if isinstance(value, (str, bool, int, float)) else to_json(value)


def _utf8(text: str, size: int) -> bytes:
    """``text`` as UTF-8 cut (at a character boundary) to fit a null-terminated field of ``size`` bytes."""
    return text.encode("utf-8")[: size - 1].decode("utf-8", "ignore").encode("utf-8")


def _event_row(doc: dict) -> tuple:
    detail = full = to_json(doc.get("detail", {}))
    if len(detail.encode("utf-8")) >= DETAIL_BYTES:
        warnings.warn(f"event {doc['event']!r}: detail longer than {DETAIL_BYTES - 1} bytes, truncated")
        keep = len(full)
        while len(detail.encode("utf-8")) >= DETAIL_BYTES:
            keep = keep * 3 // 4
            detail = to_json({"truncated_json": full[:keep]})
    return (float(doc["time_s"]), _utf8(doc["event"], KIND_BYTES), detail.encode("utf-8"))


def _create_events(f: h5py.File) -> h5py.Dataset:
    """The resizable ``/events`` table, its string fields null-terminated (h5py would null-pad)."""
    numpy_type = h5py.h5t.py_create(EVENT_DTYPE)
    file_type = h5py.h5t.create(h5py.h5t.COMPOUND, EVENT_DTYPE.itemsize)
    for i in range(numpy_type.get_nmembers()):
        member = numpy_type.get_member_type(i)
        if isinstance(member, h5py.h5t.TypeStringID):
            member = member.copy()
            member.set_strpad(h5py.h5t.STR_NULLTERM)
        file_type.insert(numpy_type.get_member_name(i), numpy_type.get_member_offset(i), member)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_chunk((64,))
    space = h5py.h5s.create_simple((0,), (h5py.h5s.UNLIMITED,))
    events = h5py.Dataset(h5py.h5d.create(f.id, b"events", file_type, space, dcpl=dcpl))
    events.make_scale("events")  # a dimension of its own, so netCDF readers need no phony dimension
    return events


class _StreamBuffer:
    """One stream's group and the blocks received since the last flush."""

    def __init__(self, group: h5py.Group, fields: list[str]):
        self.fields = fields
        # Fields before time, so a live reader never sees times without their samples.
        self.datasets = {name: group[name] for name in [*fields, "time"]}
        self.pending: dict[str, list[np.ndarray]] = {name: [] for name in self.datasets}

    def add(self, doc: dict) -> None:
        times = np.array(doc["time"], dtype=np.float64)
        data = doc["data"]
        if times.ndim != 1 or set(data) != set(self.fields):
            raise ValueError(
                f"block for stream {doc['stream']!r}: fields {sorted(data)} (expected {sorted(self.fields)}), "
                f"time of shape {times.shape}"
            )
        for name in self.fields:
            values = np.array(data[name], dtype=self.datasets[name].dtype)
            if values.shape != times.shape:
                raise ValueError(
                    f"block for stream {doc['stream']!r}: field {name!r} has shape {values.shape}, time {times.shape}"
                )
            self.pending[name].append(values)
        self.pending["time"].append(times)

    def write(self) -> None:
        if not self.pending["time"]:
            return
        for name, ds in self.datasets.items():
            append(ds, np.concatenate(self.pending[name]))
            self.pending[name].clear()


class RunWriter:
    """Subscriber that writes one run's documents to a new HDF5 file at ``path``.

    ``writer(doc)`` for every document, in order: start, descriptor, blocks and events, stop.
    The file is created exclusively (an existing path is refused, never overwritten) and
    written in place under its final name.  Blocks are buffered and flushed to disk once
    ``flush_interval_s`` of ``clock()`` time has passed (checked whenever a document arrives,
    so with 0.1 s blocks the disk is at most ~0.6 s behind), on every event and at stop.
    Used as a context manager, leaving without a stop document ends the run as 'aborted'
    (normal exit, KeyboardInterrupt) or 'failed' (any other exception); a stop document's
    status is recorded as given, so an aborted run never says 'complete'.
    """

    def __init__(self, path: str | os.PathLike, flush_interval_s: float = 0.5, clock=time.monotonic):
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        self.status: str | None = None
        try:
            self._file: h5py.File | None = h5py.File(self.path, "x", libver=LIBVER)
        except FileExistsError:
            raise UserError(f"{self.path}: file exists; a run file is never overwritten") from None
        except OSError as e:
            raise UserError(f"{self.path}: cannot create run file ({e})") from None
        self._streams: dict[str, _StreamBuffer] = {}
        self._events: list[tuple] = []
        self._last_flush = clock()
        self._handlers = {
            "start": self._start,
            "descriptor": self._descriptor,
            "block": self._block,
            "event": self._event,
            "stop": self._stop,
        }

    def __call__(self, doc: dict) -> None:
        if self._file is None:
            raise ValueError(f"{self.path}: run already ended; got a {doc.get('kind')!r} document")
        handler = self._handlers.get(doc.get("kind"))
        if handler is None:
            raise ValueError(f"unknown document kind {doc.get('kind')!r}")
        handler(doc)
        if self._file is not None and self._clock() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._file is None:
            return
        if exc_type is None:
            self._finish("aborted", "writer closed without a stop document")
        elif issubclass(exc_type, KeyboardInterrupt):
            self._finish("aborted", "interrupted (KeyboardInterrupt)")
        else:
            self._finish("failed", f"{exc_type.__name__}: {exc}")

    def close(self) -> None:
        """End the run as 'aborted' unless a stop document already ended it."""
        if self._file is not None:
            self._finish("aborted", "writer closed without a stop document")

    def flush(self) -> None:
        """Write every buffered block and event and flush the file to disk."""
        for stream in self._streams.values():
            stream.write()
        if self._events:
            append(self._file["events"], np.array(self._events, dtype=EVENT_DTYPE))
            self._events.clear()
        self._file.flush()
        self._last_flush = self._clock()

    def _start(self, doc: dict) -> None:
        if self.status is not None:
            raise ValueError("second start document")
        f = self._file
        attrs = {
            "status": "running",
            "start_time": doc["time"],
            "setup_name": doc["setup_name"],
            "setup_path": str(doc["setup_path"]),
            "software_version": doc["software_version"],
            "metadata_json": to_json(doc.get("metadata", {})),
            "writer_host": socket.gethostname(),
            "writer_pid": os.getpid(),
        }
        f.attrs.update(attrs)
        f.create_dataset("setup", data=doc["setup_text"], dtype=TEXT)
        _create_events(f)
        self.status = "running"

    def _descriptor(self, doc: dict) -> None:
        if self.status is None:
            raise ValueError("descriptor document before the start document")
        if self._file.swmr_mode:
            raise ValueError("second descriptor document; all streams must be declared in one")
        for name, spec in doc["streams"].items():
            self._streams[name] = self._create_stream(name, spec)
        self._file.swmr_mode = True  # from here on the file only grows by appends
        self.flush()

    def _create_stream(self, name: str, spec: dict) -> _StreamBuffer:
        rate = spec.get("sample_rate_hz")
        rate_attr = float(rate) if rate else math.nan
        chunks = (chunk_length(rate),)
        group = self._file.create_group(name)
        group.attrs["sample_rate_hz"] = rate_attr
        for key, value in spec.get("attrs", {}).items():
            group.attrs[key] = _attr_value(value)
        time_ds = group.create_dataset("time", shape=(0,), maxshape=(None,), chunks=chunks, dtype="f8")
        time_ds.attrs.update({"units": "s", "description": "seconds since the run's start_time"})
        time_ds.make_scale("time")
        fields = spec["fields"]
        for field, fspec in fields.items():
            if field == "time" or fspec["dtype"] not in FIELD_DTYPES:
                raise ValueError(f"stream {name!r}: bad field {field!r} (dtype {fspec['dtype']!r})")
            ds = group.create_dataset(field, shape=(0,), maxshape=(None,), chunks=chunks, dtype=fspec["dtype"])
            ds.attrs.update(
                {"units": fspec["units"], "sample_rate_hz": rate_attr, "description": fspec.get("description", "")}
            )
            ds.dims[0].attach_scale(time_ds)
        return _StreamBuffer(group, list(fields))

    def _block(self, doc: dict) -> None:
        stream = self._streams.get(doc["stream"])
        if stream is None:
            raise ValueError(f"block for undeclared stream {doc['stream']!r}")
        stream.add(doc)

    def _event(self, doc: dict) -> None:
        if self.status is None:
            raise ValueError("event document before the start document")
        self._events.append(_event_row(doc))
        self.flush()

    def _stop(self, doc: dict) -> None:
        if doc["status"] not in STOP_STATUSES:
            raise ValueError(f"stop document: status {doc['status']!r} is not one of {STOP_STATUSES}")
        self._finish(doc["status"], doc.get("reason", ""), doc["time"])

    def _finish(self, status: str, reason: str, end_time: str | None = None) -> None:
        """Flush, close the SWMR file and reopen it without SWMR to record how the run ended."""
        try:
            self.flush()
        finally:
            self._file.close()
            self._file = None
        # locking=False: a live reader's shared lock must not leave a finished run 'running'.
        # No other writer can exist: this process created the file exclusively.
        with h5py.File(self.path, "r+", libver=LIBVER, locking=False) as f:
            finish_run(f, status, reason, end_time or now_iso())
        self.status = status
