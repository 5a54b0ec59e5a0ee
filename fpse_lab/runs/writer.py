"""Write a run to one HDF5 file by subscribing to the acquisition's documents.

The acquisition loop emits plain-dict documents (start, descriptor, block, event, stop; see
docs/run-file.md) and ``RunWriter`` turns them into the run-file layout; it never talks to
hardware.  Crash safety comes from HDF5 SWMR (single writer, multiple readers) mode: every
group, dataset and attribute is created by the descriptor document, after which the file only
grows by appends, and a flush at least every ``flush_interval_s`` leaves a consistent file on
disk.  If the process dies the file still says ``status = 'running'``;
``fpse_lab.runs.recover.recover_run`` finishes it.

Nothing half-written: SIGINT and SIGTERM are held back while a flush appends (a resize and
its assignment are never separated by a ``KeyboardInterrupt``), the fields of a stream are
appended before its time axis, and a write error ends the run instead of crashing it. Before
every flush the writer checks the room left (``fpse_lab.runs.space``) and raises
``RunFileFull`` while the end of the run still fits; an I/O error raises ``RunFileError`` and
the file is closed without another write (what reached the disk stays readable by a SWMR
reader); a run file deleted while recording raises ``RunFileError`` and is written back
under its name when the run ends.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import signal
import threading
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from fpse_lab.errors import UserError
from fpse_lab.jsonio import dumps
from fpse_lab.runs import space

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
EVENT_CHUNK = 16  # rows per chunk of /events (66 KiB): the file grows by this much every 16 events
MAX_FLUSH_BYTES = 8 * 1024 * 1024  # flush at least this often, whatever the clock says (unpaced runs)
MIN_FLUSH_BYTES = 16 * 1024
HELD_SIGNALS = {signal.SIGINT, signal.SIGTERM}
NETCDF_DIMENSION = "This is a netCDF dimension but not a netCDF variable."


class RunFileError(Exception):
    """The run file could not be written (I/O error, file deleted); the run must end."""


class RunFileFull(RunFileError):
    """The next write would leave too little room to end the run (file-size limit, disk full)."""


_hold = threading.local()


@contextlib.contextmanager
def hold_signals():
    """Hold SIGINT and SIGTERM back while the block runs; a signal that came is delivered right after.

    An HDF5 append is a resize and an assignment: a ``KeyboardInterrupt`` between them would
    leave a blank row. Also used around instrument transactions (a query and its reply). Python
    runs signal handlers in the main thread only, so there the handlers are swapped for one that
    notes the signal, and the signal is raised again once the block is done; in another thread
    nothing can interrupt the block.
    """
    if threading.current_thread() is not threading.main_thread() or getattr(_hold, "depth", 0):
        _hold.depth = getattr(_hold, "depth", 0) + 1
        try:
            yield
        finally:
            _hold.depth -= 1
        return
    came: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: came.append(signum)) for sig in HELD_SIGNALS}
    _hold.depth = 1
    try:
        yield
    except BaseException:
        failed = True  # the block's own error goes first; the run ends on it anyway
        raise
    else:
        failed = False
    finally:
        _hold.depth = 0
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(came) if not failed else ():  # each signal once, in the order they came
            signal.raise_signal(signum)


def _os_message(exc: BaseException) -> str:
    """The operating system's words from an h5py write error (its messages run to several lines).

    The words are the system's own for the error number (``os.strerror``): HDF5 words the same
    failure in more than one way ("Unable to extend file properly, ... error message = 'file too
    large'" beside the driver's "error message = 'File too large'"), depending on which of its
    writes hit the limit first."""
    text = str(exc)
    number = getattr(exc, "errno", None)
    if not number:
        found = re.search(r"errno = (\d+)", text)
        number = int(found.group(1)) if found else None
    if number:
        with contextlib.suppress(ValueError, OverflowError):
            return os.strerror(number)
    found = re.search(r"error message = '([^']*)'", text)
    if found:
        return found.group(1)
    return text.splitlines()[0][:200] if text else type(exc).__name__


def now_iso() -> str:
    """The current time, ISO 8601 in UTC."""
    return datetime.now(timezone.utc).isoformat(timespec="microseconds")


def host_name() -> str:
    """This machine's name, as ``writer_host`` records it (socket is imported on use: at
    start-up it would cost every command about 4 ms)."""
    import socket

    return socket.gethostname()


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


def append(ds: h5py.Dataset, values: np.ndarray, length: int | None = None) -> int:
    """Grow a resizable 1-D dataset by ``values``; returns its new length. ``length``: its length
    now, when the caller keeps count (asking HDF5 for a dataset's shape costs more than the write)."""
    n = ds.shape[0] if length is None else length
    ds.resize((n + len(values),))
    ds[n:] = values
    return n + len(values)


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
    """The resizable ``/events`` table, its string fields null-terminated (h5py would null-pad), on
    the dimension ``/event``."""
    numpy_type = h5py.h5t.py_create(EVENT_DTYPE)
    file_type = h5py.h5t.create(h5py.h5t.COMPOUND, EVENT_DTYPE.itemsize)
    for i in range(numpy_type.get_nmembers()):
        member = numpy_type.get_member_type(i)
        if isinstance(member, h5py.h5t.TypeStringID):
            member = member.copy()
            member.set_strpad(h5py.h5t.STR_NULLTERM)
        file_type.insert(numpy_type.get_member_name(i), numpy_type.get_member_offset(i), member)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_chunk((EVENT_CHUNK,))
    dataspace = h5py.h5s.create_simple((0,), (h5py.h5s.UNLIMITED,))
    events = h5py.Dataset(h5py.h5d.create(f.id, b"events", file_type, dataspace, dcpl=dcpl))
    # A plain table on a netCDF-style dimension "event" (an empty, unlimited dimension scale that is
    # "a netCDF dimension but not a netCDF variable"): xarray needs no phony dimension for it.
    dim = f.create_dataset("event", shape=(0,), maxshape=(None,), chunks=(EVENT_CHUNK,), dtype="f4")
    dim.make_scale(NETCDF_DIMENSION)
    events.dims[0].attach_scale(dim)
    return events


class _StreamBuffer:
    """One stream's group and the blocks received since the last flush."""

    def __init__(self, group: h5py.Group, fields: list[str]):
        self.fields = fields
        # Fields before time, so a live reader never sees times without their samples.
        self.datasets = {name: group[name] for name in [*fields, "time"]}
        self.pending: dict[str, list[np.ndarray]] = {name: [] for name in self.datasets}
        # The writer is the only one growing these datasets: it keeps their lengths and layout.
        self.lengths = {name: ds.shape[0] for name, ds in self.datasets.items()}
        self._layout = {name: (ds.chunks[0], ds.dtype.itemsize, ds.dtype) for name, ds in self.datasets.items()}
        self._field_set = set(fields)

    def add(self, doc: dict) -> None:
        """Buffer a block document. Its arrays are kept as they are until the next flush (no copy):
        as in Bluesky's document model, a document is not changed after it was emitted."""
        times = np.asarray(doc["time"], dtype=np.float64)
        data = doc["data"]
        if times.ndim != 1 or data.keys() != self._field_set:
            raise ValueError(
                f"block for stream {doc['stream']!r}: fields {sorted(data)} (expected {sorted(self.fields)}), "
                f"time of shape {times.shape}"
            )
        for name in self.fields:
            values = np.asarray(data[name], dtype=self._layout[name][2])
            if values.shape != times.shape:
                raise ValueError(
                    f"block for stream {doc['stream']!r}: field {name!r} has shape {values.shape}, time {times.shape}"
                )
            self.pending[name].append(values)
        self.pending["time"].append(times)

    @property
    def pending_samples(self) -> int:
        return sum(len(t) for t in self.pending["time"])

    def growth_bytes(self, pending: int | None = None) -> int:
        """Bytes of chunks that writing ``pending`` samples (default: those buffered) allocates."""
        pending = self.pending_samples if pending is None else pending
        return sum(space.chunk_growth(self.lengths[name], pending, chunk, itemsize)
                   for name, (chunk, itemsize, _) in self._layout.items())

    def drop(self) -> int:
        """Forget the buffered blocks; returns how many samples were dropped."""
        n = self.pending_samples
        for values in self.pending.values():
            values.clear()
        return n

    def write(self) -> None:
        if not self.pending["time"]:
            return
        for name, ds in self.datasets.items():
            self.lengths[name] = append(ds, np.concatenate(self.pending[name]), self.lengths[name])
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

    ``RunFileFull`` / ``RunFileError`` from a call mean the run must end (see the module
    docstring); after ``RunFileFull`` blocks are dropped (``dropped_samples``) while events
    and the stop document are still recorded. ``finished`` tells whether the end of the run
    was recorded, ``problem`` what went wrong with the file, if anything, and ``path`` where
    the file is (a deleted file is written back under its name, or beside it if that is taken).
    """

    def __init__(self, path: str | os.PathLike, flush_interval_s: float = 0.5, clock=time.monotonic):
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        self.status: str | None = None
        self.finished = False
        self.problem: str | None = None
        self.dropped_samples = 0
        self._full = self._broken = self._deleted = False
        self._excess = 0  # largest growth of a flush beyond its chunk estimate, bytes
        self._pending_bytes = 0  # samples buffered since the last flush, bytes
        self._flush_bytes = MAX_FLUSH_BYTES  # flush once this much is buffered (less as the room shrinks)
        self._chunk_bytes = 0  # one chunk of every dataset: what a flush may allocate beyond its samples
        try:
            space.check_room_to_start(self.path)
        except OSError as e:
            raise UserError(f"{self.path}: cannot start a run file: {e}") from None
        try:
            self._file: h5py.File | None = h5py.File(self.path, "x", libver=LIBVER)
        except FileExistsError:
            raise UserError(f"{self.path}: file exists; a run file is never overwritten") from None
        except OSError as e:
            raise UserError(f"{self.path}: cannot create run file ({e})") from None
        # A second descriptor of the file: to see it deleted, find it if moved, rescue its bytes.
        self._fd = self._file.id.get_vfd_handle()
        self._keep_fd: int | None = os.dup(self._fd)
        self._streams: dict[str, _StreamBuffer] = {}
        self._events: list[tuple] = []
        self._n_events = 0  # rows in /events (this writer is the only one adding them)
        self._last_flush = clock()
        self._handlers = {
            "start": self._start,
            "descriptor": self._descriptor,
            "block": self._block,
            "event": self._event,
            "stop": self._stop,
        }

    def __call__(self, doc: dict) -> None:
        if self._broken:
            return  # the file cannot be written; the error was raised when it happened
        if self._file is None:
            raise ValueError(f"{self.path}: run already ended; got a {doc.get('kind')!r} document")
        handler = self._handlers.get(str(doc.get("kind")))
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

    def discard(self) -> None:
        """Close and delete a file to which nothing was recorded yet (no start document); else ``close()``."""
        if self.status is not None:
            self.close()
            return
        if self._file is not None:
            self._file.close()
            self._file = None
            self._close_keep_fd()
            self.path.unlink(missing_ok=True)

    def flush(self) -> None:
        """Write every buffered block and event and flush the file to disk.

        Raises ``RunFileFull`` when the room left would no longer hold the next flush and the
        end of the run, ``RunFileError`` on a write error or when the file was deleted.
        """
        if self._file is None or self._broken:
            return
        size = self._size()
        estimate = sum(s.growth_bytes() for s in self._streams.values()) + self._events_growth()
        room, limit = space.room_bytes(self.path.parent, size)
        slack = space.METADATA_SLACK_BYTES + 2 * self._excess
        full = None
        if not self._full and estimate + slack + space.RESERVE_BYTES > room:
            dropped = sum(s.drop() for s in self._streams.values())  # cannot be written and still end the run
            self.dropped_samples += dropped
            full = self._full_error(limit, dropped)
        try:
            with hold_signals():
                for stream in self._streams.values():
                    stream.write()
                if self._events:
                    self._n_events = append(self._h5["events"], np.array(self._events, dtype=EVENT_DTYPE), self._n_events)
                    self._events.clear()
                self._h5.flush()
        except Exception as exc:  # an I/O error inside HDF5: no further write may be tried
            self._break(exc)
            raise RunFileError(f"{self.path}: cannot write the run file ({_os_message(exc)})") from None
        self._last_flush = self._clock()
        self._pending_bytes = 0
        grown = self._size() - size
        self._excess = max(self._excess, grown - estimate)
        if not self._full and full is None:
            # The next flush may hold up to _flush_bytes of samples, plus a partly filled chunk per dataset:
            # stop now if that and the end of the run would not fit; else flush often enough that it will.
            room -= grown
            spare = room - slack - space.RESERVE_BYTES - self._chunk_bytes
            self._flush_bytes = int(min(MAX_FLUSH_BYTES, max(MIN_FLUSH_BYTES, spare / 2)))
            if spare < self._flush_bytes:
                full = self._full_error(limit, 0)
        if full is not None:
            self._full = True
            self.problem = str(full)
            raise full
        if not self._deleted and os.fstat(self._fd_kept).st_nlink == 0:
            self._deleted = True
            self.problem = f"{self.path}: the run file was deleted while recording"
            raise RunFileError(f"{self.problem}; what was recorded is written back to {self.path} when the run ends")

    @property
    def _h5(self) -> h5py.File:
        """The open file (a document after the end of the run is refused before it gets here)."""
        if self._file is None:
            raise ValueError(f"{self.path}: the run file is closed")
        return self._file

    def _size(self) -> int:
        return max(os.fstat(self._fd_kept).st_size, self._h5.id.get_filesize())

    @property
    def _fd_kept(self) -> int:
        if self._keep_fd is None:
            raise ValueError(f"{self.path}: the run file is closed")
        return self._keep_fd

    def _events_growth(self) -> int:
        if not self._events:
            return 0
        return space.chunk_growth(self._n_events, len(self._events), EVENT_CHUNK, EVENT_DTYPE.itemsize)

    def _full_error(self, limit: str, dropped: int) -> RunFileFull:
        lost = f"; the last {dropped} samples could not be written" if dropped else ""
        return RunFileFull(f"{self.path}: recording stopped before the run file reaches {limit}{lost}")

    def _break(self, exc: BaseException) -> None:
        """After a failed write HDF5 cannot close the file cleanly (it crashes at exit): point its
        descriptor at /dev/null, close the library's handle and leave the disk as the error left it."""
        self._broken = True
        self.problem = f"{self.path}: cannot write the run file ({_os_message(exc)}); what reached the disk " \
                       f"is read by `fpse-lab recover {self.path}`"
        null = os.open(os.devnull, os.O_RDWR)
        try:
            os.dup2(null, self._fd)
        finally:
            os.close(null)
        try:
            self._h5.close()
        except Exception:
            pass
        self._file = None
        self._close_keep_fd()

    def _close_keep_fd(self) -> None:
        if self._keep_fd is not None:
            os.close(self._keep_fd)
            self._keep_fd = None

    def _start(self, doc: dict) -> None:
        if self.status is not None:
            raise ValueError("second start document")
        f = self._h5
        attrs = {
            "status": "running",
            "start_time": doc["time"],
            "setup_name": doc["setup_name"],
            "setup_path": str(doc["setup_path"]),
            "software_version": doc["software_version"],
            "metadata_json": to_json(doc.get("metadata", {})),
            "writer_host": host_name(),
            "writer_pid": os.getpid(),
        }
        f.attrs.update(attrs)
        f.create_dataset("setup", data=doc["setup_text"], dtype=TEXT)
        _create_events(f)
        self.status = "running"

    def _descriptor(self, doc: dict) -> None:
        if self.status is None:
            raise ValueError("descriptor document before the start document")
        if self._h5.swmr_mode:
            raise ValueError("second descriptor document; all streams must be declared in one")
        for name, spec in doc["streams"].items():
            self._streams[name] = self._create_stream(name, spec)
        self._chunk_bytes = EVENT_CHUNK * EVENT_DTYPE.itemsize + sum(
            ds.chunks[0] * ds.dtype.itemsize for stream in self._streams.values() for ds in stream.datasets.values())
        self._h5.swmr_mode = True  # from here on the file only grows by appends
        self.flush()

    def _create_stream(self, name: str, spec: dict) -> _StreamBuffer:
        rate = spec.get("sample_rate_hz")
        rate_attr = float(rate) if rate else math.nan
        chunks = (chunk_length(rate),)
        group = self._h5.create_group(name)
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
        stream.add(doc)  # after RunFileFull only the end of the run follows (a last TEC row): the reserve holds it
        self._pending_bytes += sum(np.asarray(v).nbytes for v in doc["data"].values()) + np.asarray(doc["time"]).nbytes
        if self._pending_bytes >= self._flush_bytes and not self._full:
            self.flush()

    def _event(self, doc: dict) -> None:
        if self.status is None:
            raise ValueError("event document before the start document")
        self._events.append(_event_row(doc))
        self.flush()

    def _stop(self, doc: dict) -> None:
        if doc["status"] not in STOP_STATUSES:
            raise ValueError(f"stop document: status {doc['status']!r} is not one of {STOP_STATUSES}")
        self._finish(doc["status"], doc.get("reason", ""), doc["time"], doc.get("attrs"))

    def _finish(self, status: str, reason: str, end_time: str | None = None, attrs: dict | None = None) -> None:
        """Flush, close the SWMR file and reopen it without SWMR to record how the run ended."""
        try:
            try:
                self.flush()
            except RunFileFull:
                pass  # the events were written; the dropped blocks are counted
            except RunFileError:
                if self._broken:
                    return
            self._h5.close()
            self._file = None
            path = self._located()
            # locking=False: a live reader's shared lock must not leave a finished run 'running'.
            # No other writer can exist: this process created the file exclusively.
            with hold_signals(), h5py.File(path, "r+", libver=LIBVER, locking=False) as f:
                finish_run(f, status, reason, end_time or now_iso())
                f.attrs.update({key: _attr_value(value) for key, value in (attrs or {}).items()})
                if self.dropped_samples:
                    f.attrs["dropped_samples"] = self.dropped_samples
            self.path, self.status, self.finished = path, status, True
        except Exception as exc:
            if self._file is not None:
                self._break(exc)
            self.problem = self.problem or f"{self.path}: cannot record the end of the run ({_os_message(exc)})"
            raise RunFileError(self.problem) from None
        finally:
            self._file = None
            self._close_keep_fd()

    def _located(self) -> Path:
        """Where the closed file is now: its path, where it was moved to, or a copy of a deleted file."""
        kept = self._fd_kept
        mine = os.fstat(kept)
        try:
            here = os.stat(self.path)
            if (here.st_dev, here.st_ino) == (mine.st_dev, mine.st_ino):
                return self.path
        except FileNotFoundError:
            pass
        if mine.st_nlink:  # moved: follow it (Linux names a descriptor's file in /proc)
            moved = Path(os.readlink(f"/proc/self/fd/{kept}"))
            if moved.is_file():
                return moved
        target = self.path if not self.path.exists() else self.path.with_name(f"{self.path.stem}-rescued{self.path.suffix}")
        with hold_signals(), open(target, "xb") as out:  # deleted: only this descriptor keeps the bytes
            os.lseek(kept, 0, os.SEEK_SET)
            with os.fdopen(os.dup(kept), "rb") as src:
                shutil.copyfileobj(src, out)
        return target
