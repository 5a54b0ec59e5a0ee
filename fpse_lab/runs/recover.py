"""Finish a run file whose writer died (SIGKILL, power loss), or salvage a damaged one into a new file.

What a killed run looks like: the SWMR writer sets the superblock's file-consistency flags
(bit 0 "open for write", bit 2 "open for SWMR write") and only a clean close clears them, so
after SIGKILL a plain ``h5py.File(path, "r")`` fails with "file is already open for write (may
use <h5clear file> to clear file consistency flags)".  The data up to the writer's last flush
is consistent (SWMR orders its metadata writes for exactly this) and a SWMR reader opens it.

``recover_run`` does what ``h5clear -s`` does (clear the flags in the version 2/3 superblock
and recompute its Jenkins lookup3 checksum; the result is byte-identical to h5clear's), then
finishes the run: status 'running' becomes 'aborted' with ``recovered_time`` and ``reason``
saying so, ``end_time`` is the start time plus the last sample's time, and the datasets of each
stream are truncated to their common length (a kill in the middle of a flush can leave one
field a block longer than the others).

That in-place repair is done only to a file that reads back whole. Anything else -- a file
whose end was never written (a write error, a full disk, ``ulimit -f``), a checksum error, an
unreadable group or chunk, a contiguous dataset that cannot be cut -- is never modified:
``recover_run`` copies everything that can still be read (attributes, setup, every event row
that parses, each stream up to its first unreadable or missing chunk) into a new, valid run
file beside it, ``<name>.recovered.h5``, written by the project's own ``RunWriter``, and says
what was lost. A file with nothing to copy (no run header) is refused.

SWMR readers retry a metadata block whose checksum fails, with a growing sleep (HDF5's
default of 100 attempts takes minutes on a damaged file); ``open_readonly`` lowers that to
``SWMR_READ_ATTEMPTS`` so a damaged file is an error in milliseconds, not a hang.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import math
import mmap
import os
import shutil
import struct
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from functools import lru_cache
from pathlib import Path

import h5py

from fpse_lab.errors import UserError
from fpse_lab.runs.h5channel import H5_ERRORS
from fpse_lab.runs.h5channel import python_value as _python
from fpse_lab.runs.writer import (
    FIELD_DTYPES, LIBVER, STOP_STATUSES, RunWriter, field_names, finish_run, host_name, now_iso, stream_groups,
)

SWMR_READ_ATTEMPTS = 24  # retries sleep 1, 2, 4 ... ns: 24 attempts wait ~30 ms in all (HDF5's 100: minutes)

SIGNATURE = b"\x89HDF\r\n\x1a\n"
FLAG_WRITE, FLAG_SWMR_WRITE = 0b001, 0b100  # superblock file-consistency flags


_MASK = 0xFFFFFFFF
# lookup3's mix() and final() as (target, source, other, rotation) steps on the state [a, b, c].
_MIX = [(0, 2, 1, 4), (1, 0, 2, 6), (2, 1, 0, 8), (0, 2, 1, 16), (1, 0, 2, 19), (2, 1, 0, 4)]
_FINAL = [(2, 1, 14), (0, 2, 11), (1, 0, 25), (2, 1, 16), (0, 2, 4), (1, 0, 14), (2, 1, 24)]


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _MASK


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle``, the checksum of HDF5 metadata (H5_checksum_lookup3)."""
    n = len(data)
    s = [(0xDEADBEEF + n + initval) & _MASK] * 3
    padded = data + bytes(-n % 12)
    i = 0
    while n - i > 12:
        s = [(v + int.from_bytes(padded[i + 4 * j : i + 4 * j + 4], "little")) & _MASK for j, v in enumerate(s)]
        for x, y, z, k in _MIX:  # s[x] -= s[y]; s[x] ^= rot(s[y], k); s[y] += s[z]
            s[x] = ((s[x] - s[y]) & _MASK) ^ _rot(s[y], k)
            s[y] = (s[y] + s[z]) & _MASK
        i += 12
    if n == i:
        return s[2]
    s = [(v + int.from_bytes(padded[i + 4 * j : i + 4 * j + 4], "little")) & _MASK for j, v in enumerate(s)]
    for x, y, k in _FINAL:  # s[x] ^= s[y]; s[x] -= rot(s[y], k)
        s[x] = ((s[x] ^ s[y]) - _rot(s[y], k)) & _MASK
    return s[2]


@dataclass(frozen=True)
class Superblock:
    """The parts of a version 2/3 HDF5 superblock that recovery needs."""

    offset: int  # where the superblock starts (after any user block)
    version: int
    flags: int  # file-consistency flags; nonzero while a writer has the file open
    eof: int  # end-of-file address the writer last recorded
    raw: bytes  # the whole superblock, checksum included

    @property
    def flags_pos(self) -> int:
        return self.offset + 11


def read_superblock(path: str | os.PathLike) -> Superblock | None:
    """The superblock, or None if the file is not HDF5 (or is a version 0/1 file)."""
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        offset = 0
        while offset + 8 <= size:  # the superblock sits at 0, 512, 1024, 2048, ...
            fh.seek(offset)
            head = fh.read(12)
            if head[:8] == SIGNATURE:
                version, size_of_offsets = head[8], head[9]
                if version not in (2, 3):
                    return None
                fh.seek(offset)
                raw = fh.read(12 + 4 * size_of_offsets + 4)
                eof = int.from_bytes(raw[12 + 2 * size_of_offsets : 12 + 3 * size_of_offsets], "little")
                return Superblock(offset, version, raw[11], eof, raw)
            offset = 512 if offset == 0 else offset * 2
    return None


def superblock_of_run(path: Path, what: str) -> Superblock:
    """The superblock of the run file ``path``; UserError for a missing file, one that cannot be
    read or one that is not an HDF5 1.10-format file (``what`` says what it is not)."""
    if not path.is_file():
        raise UserError(f"{path}: no such run file")
    try:
        sb = read_superblock(path)
    except OSError as e:
        raise UserError(f"{path}: cannot read run file ({e.strerror or e})") from None
    if sb is None:
        raise UserError(f"{path}: {what}")
    return sb


GCOL = b"GCOL"  # signature of a global heap collection (variable-length strings: attributes, /setup)
# and the version (1) and three reserved zero bytes that follow it: HDF5 writes nothing else, and
# the longer needle makes the scan of a large file faster (the fixed bytes are checked once, here)
_GCOL_V1 = GCOL + b"\x01\0\0\0"
_GCOL_MIN = 4096  # H5HG_MINSIZE: the smallest collection HDF5 writes


@dataclass(frozen=True)
class HeapDamage:
    """A global heap collection whose objects HDF5 cannot walk (it would loop forever or overrun)."""

    collection: int  # file offset of the collection
    object: int  # file offset of the first object header that does not fit
    end: int  # file offset where the collection ends


def global_heap_damage(path: str | os.PathLike, sb: Superblock) -> list[HeapDamage]:
    """Every global heap collection of the file that HDF5 could not read back safely.

    Global heap collections are the one kind of HDF5 metadata without a checksum: HDF5 walks
    their objects by the sizes they record, and a free-space object of size 0 (a flipped bit, a
    zeroed block) makes that walk loop forever inside ``H5HG__cache_heap_deserialize``. The
    collections are found by their signature (with version 1, reserved bytes zero and a
    plausible size, as HDF5 writes them) and walked exactly as HDF5 walks them.
    """
    lengths = sb.raw[10]  # size of lengths
    header, obj_header = 8 + lengths, 8 + lengths
    out = []
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size < 16:
            return out
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            pos = data.find(_GCOL_V1)
            while pos != -1:
                if pos + header <= size:
                    length = int.from_bytes(data[pos + 8:pos + 8 + lengths], "little")
                    end = pos + length
                    if _GCOL_MIN <= length and end <= size:
                        p = pos + header
                        while p < end and p + obj_header <= end:
                            index = int.from_bytes(data[p:p + 2], "little")
                            n = int.from_bytes(data[p + 8:p + 8 + lengths], "little")
                            need = obj_header + (n + 7) // 8 * 8 if index else n
                            if need <= 0 or p + need > end:
                                out.append(HeapDamage(pos, p, end))
                                break
                            p += need
                pos = data.find(_GCOL_V1, pos + 4)
    return out


def repair_global_heaps(path: str | os.PathLike, damage: list[HeapDamage]) -> None:
    """Make each damaged collection walkable: its objects from the first bad one on become free space.

    Only ever applied to a temporary copy: variable-length values stored there are lost (read
    back as an error), everything else of the collection stays.
    """
    with open(path, "r+b") as fh:
        for d in damage:
            fh.seek(d.object)
            fh.write(struct.pack("<HH4xQ", 0, 0, d.end - d.object))


def clear_consistency_flags(path: str | os.PathLike, sb: Superblock) -> None:
    """What ``h5clear -s`` does: zero the flags and rewrite the superblock checksum."""
    body = bytearray(sb.raw[:-4])
    body[11] = 0
    with open(path, "r+b") as fh:
        fh.seek(sb.offset)
        fh.write(bytes(body) + struct.pack("<I", lookup3(bytes(body))))
        fh.flush()
        os.fsync(fh.fileno())


@dataclass
class RecoverReport:
    path: Path
    status_before: str | None
    status_after: str | None
    actions: list[str] = field(default_factory=list)
    output: Path | None = None  # the new file a damaged run was salvaged into (the original is untouched)
    lost: list[str] = field(default_factory=list)  # what could not be read from a damaged run

    @property
    def changed(self) -> bool:
        return bool(self.actions)

    def __str__(self) -> str:
        if self.output is not None:
            lines = [f"{self.path}: damaged; salvaged into {self.output} (status {self.status_after!r}); "
                     f"the original is left as it was"]
            lines += [f"  {a}" for a in self.actions] + [f"  lost: {item}" for item in self.lost]
            return "\n".join(lines)
        if not self.actions:
            return f"{self.path}: nothing to recover (status {self.status_before!r})"
        lines = [f"{self.path}: status {self.status_before!r} -> {self.status_after!r}"]
        return "\n".join(lines + [f"  {a}" for a in self.actions])


# --------------------------------------------------------------------------- opening without hanging

@lru_cache(maxsize=1)
def _set_read_attempts():
    """``H5Pset_metadata_read_attempts`` of the HDF5 library h5py runs on (h5py does not wrap it), or None."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "libhdf5" in line and "_hl" not in line}
    except OSError:
        return None
    for path in sorted(paths):
        try:
            fun = ctypes.CDLL(path).H5Pset_metadata_read_attempts
        except (OSError, AttributeError):
            continue
        fun.argtypes, fun.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
        return fun
    return None


def open_readonly(path: str | os.PathLike, swmr: bool = False) -> h5py.File:
    """``h5py.File(path, "r", swmr=swmr)``, with SWMR metadata retries bounded (``SWMR_READ_ATTEMPTS``).

    Raises h5py's own errors (``OSError``...); callers turn them into ``UserError``.
    """
    if not swmr:
        return h5py.File(path, "r")
    fun = _set_read_attempts()
    if fun is None:
        return h5py.File(path, "r", swmr=True)
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    if fun(fapl.id, SWMR_READ_ATTEMPTS) < 0:
        return h5py.File(path, "r", swmr=True)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl)
    return h5py.File(fid)


# --------------------------------------------------------------------------- whose file is it

def _check_not_in_use(path: Path, sb: Superblock) -> None:
    """Refuse to touch a file that a live process is writing or has open."""
    with open(path, "rb") as fh:  # a non-SWMR HDF5 writer or a reader holds a flock on it
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fh, fcntl.LOCK_UN)
        except OSError:
            raise UserError(f"{path}: the file is open in another process; close it first") from None
    if not sb.flags & FLAG_SWMR_WRITE:
        return
    try:
        with open_readonly(path, swmr=True) as f:  # a SWMR writer drops its lock: ask who wrote it
            attrs = {key: f.attrs.get(key) for key in ("writer_pid", "writer_host")}
    except H5_ERRORS:
        return  # unreadable: no live writer keeps a file in that state
    if writer_alive(attrs):
        raise UserError(f"{path}: still being written by process {attrs['writer_pid']}; recover only a run whose writer died")


def writer_alive(attrs) -> bool:
    """True if the ``writer_pid`` / ``writer_host`` attributes name a live process on this machine."""
    pid, host = attrs.get("writer_pid"), attrs.get("writer_host")
    if isinstance(host, bytes):
        host = host.decode("utf-8", "replace")
    try:
        pid = int(pid)
    except (TypeError, ValueError):
        return False
    return pid > 0 and host == host_name() and _alive(pid)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    return True


# --------------------------------------------------------------------------- finishing in place

def _end_time(f: h5py.File) -> str:
    """The start time plus the time of the last sample of any stream."""
    last = max((float(g["time"][-1]) for g in stream_groups(f).values() if g["time"].shape[0]), default=0.0)
    return _after_start(f.attrs.get("start_time"), last)


def _after_start(start, seconds: float) -> str:
    if isinstance(start, bytes):
        start = start.decode("utf-8", "replace")
    try:
        return (datetime.fromisoformat(start) + timedelta(seconds=seconds)).isoformat(timespec="microseconds")
    except (TypeError, ValueError, OverflowError):
        return now_iso()


def _truncate_streams(f: h5py.File) -> list[str]:
    actions = []
    for name, group in stream_groups(f).items():
        datasets = [group[n] for n in ["time", *field_names(group)]]
        common = min(ds.shape[0] for ds in datasets)
        for ds in datasets:
            if ds.shape[0] != common:
                actions.append(f"truncated {ds.name} from {ds.shape[0]} to {common} samples")
                ds.resize((common,))
    return actions


def recover_run(path: str | os.PathLike) -> RecoverReport:
    """Make a killed run's file openable by any HDF5 reader and mark it 'aborted', in place;
    salvage a damaged one into a new file beside it.

    A file that is already closed, finished (status 'complete', 'aborted' or 'failed') and
    whole is left alone and the report says so. A file that is damaged (truncated, checksum
    errors, unreadable parts) is never modified: what can be read is copied into
    ``<name>.recovered.h5`` (``RecoverReport.output``), and ``RecoverReport.lost`` says what
    could not be.

    Parameters
    ----------
    path
        The run file.

    Returns
    -------
    RecoverReport
        What was done; ``str()`` of it is the command line's output.

    Raises
    ------
    UserError
        If the file is missing, not HDF5, in use by another process, or has nothing that can
        be recovered; or the salvaged copy cannot be written.
    """
    path = Path(path)
    sb = superblock_of_run(path, "not an HDF5 run file (no version 2/3 HDF5 superblock)")
    heaps = global_heap_damage(path, sb)
    if not heaps:
        _check_not_in_use(path, sb)  # reads the writer's attributes: only from a file HDF5 can walk
    size = os.path.getsize(path)
    if size < sb.eof:
        return _salvage(path, sb, f"truncated: {size} of {sb.eof} bytes written (a write error or a full disk?)")
    if heaps:
        return _salvage(path, sb, f"a damaged global heap at byte {heaps[0].collection} (attributes, /setup)")
    try:
        with _opened(path, sb) as f:
            damage = _damage(f, size, path)
    except UserError as e:
        raise UserError(f"{e}; recover cannot repair that, the file is left as it was") from None
    except H5_ERRORS as e:
        return _salvage(path, sb, f"unreadable ({_short(e)})")
    if damage:
        return _salvage(path, sb, damage)
    actions = []
    if sb.flags:
        clear_consistency_flags(path, sb)
        actions.append(f"cleared superblock file-consistency flags 0x{sb.flags:02x} (like h5clear -s)")
    try:
        f = h5py.File(path, "r+", libver=LIBVER)
    except OSError as e:
        raise UserError(f"{path}: cannot open run file after clearing flags ({e})") from None
    with f:
        before = f.attrs.get("status")
        if before is None:
            raise UserError(f"{path}: not an fpse-lab run file (no 'status' attribute)")
        after = before
        if before == "running":
            actions += _truncate_streams(f)
            end_time = _end_time(f)
            finish_run(f, "aborted", "recovered: the writer died while the run was running", end_time)
            f.attrs["recovered_time"] = now_iso()
            after = "aborted"
            actions.append(f"status 'running' -> 'aborted', end_time {end_time} (last sample)")
    return RecoverReport(path, before, after, actions)


class _opened:
    """The file opened read-only as it is: SWMR if a SWMR writer left it, a flag-cleared temporary copy otherwise."""

    def __init__(self, path: Path, sb: Superblock):
        self.path, self.sb, self.tmp = path, sb, None

    def __enter__(self) -> h5py.File:
        if self.sb.flags & FLAG_SWMR_WRITE or not self.sb.flags:
            self.f = open_readonly(self.path, swmr=bool(self.sb.flags))
            return self.f
        self.tmp = tempfile.mkdtemp(prefix="fpse-lab-recover-")
        copy = Path(self.tmp) / self.path.name
        shutil.copyfile(self.path, copy)
        clear_consistency_flags(copy, self.sb)
        self.f = open_readonly(copy)
        return self.f

    def __exit__(self, *exc) -> None:
        try:
            _close(self.f)
        finally:
            if self.tmp:
                shutil.rmtree(self.tmp, ignore_errors=True)


def _close(f: h5py.File) -> None:
    """Close a file opened read-only; HDF5 may fail to close a damaged one, which harms nothing."""
    try:
        f.close()
    except H5_ERRORS:
        pass


def _short(e: BaseException) -> str:
    return (str(e).strip() or type(e).__name__)[:160]


def _damage(f: h5py.File, size: int, path: Path) -> str | None:
    """Why the file cannot be finished in place (None: it reads back whole and can be).

    Raises ``UserError`` (naming ``path``) for a file that reads whole but that fpse-lab's
    reader refuses (values no copy can correct, e.g. a negative sample rate): recover refuses it.
    """
    if "status" not in f.attrs:
        return None  # not a run file: recover_run refuses it with its own message
    f.attrs.get("start_time")
    f["setup"][()]
    if "events" in f:
        f["events"][()]
    for name, group in stream_groups(f).items():
        datasets = [group[n] for n in ["time", *field_names(group)]]
        lengths = {ds.shape[0] for ds in datasets}
        for ds in datasets:
            dict(ds.attrs)
            held, why = _readable_prefix(ds, size)
            if why:
                return f"{ds.name}: {why}"
            if len(lengths) > 1 and (ds.chunks is None or ds.maxshape[0] is not None):
                return f"{ds.name} cannot be cut to the stream's common length (not a chunked, resizable dataset)"
    if "analysis" in f:
        for ds in f["analysis"].values():
            ds[()]
    from fpse_lab.runs.reader import Run
    Run(f, path).streams  # what the project's reader refuses, recover cannot make right: a UserError
    return None


def _readable_prefix(ds: h5py.Dataset, size: int) -> tuple[int, str | None]:
    """(leading samples stored inside the file's ``size`` bytes, why the rest is not, or None)."""
    n = int(ds.shape[0]) if ds.ndim == 1 else 0
    if ds.ndim != 1 or ds.dtype.kind not in "fiubV":
        return 0, f"shape {ds.shape}, dtype {ds.dtype}: not a run file's dataset"
    if n == 0:
        return 0, None
    if ds.chunks is None:
        offset = ds.id.get_offset()
        if offset is None or offset + n * ds.dtype.itemsize > size:
            return 0, "its contiguous storage is not in the file"
        return n, None
    length = int(ds.chunks[0])
    raw = ds.id.get_create_plist().get_nfilters() == 0
    chunks = sorted((ds.id.get_chunk_info(i) for i in range(ds.id.get_num_chunks())), key=lambda c: c.chunk_offset[0])
    good = 0
    for c in chunks:
        if c.chunk_offset[0] != good or c.byte_offset is None or c.byte_offset + c.size > size \
                or (raw and c.size != length * ds.dtype.itemsize):
            break
        good += length
    if good >= n:
        return n, None
    return good, f"samples from {good} on are not stored in the file ({n} claimed)"


# --------------------------------------------------------------------------- salvaging into a new file

def _salvage_path(path: Path) -> Path:
    out = path.with_name(f"{path.stem}.recovered.h5")
    k = 1
    while out.exists():
        out = path.with_name(f"{path.stem}.recovered-{k}.h5")
        k += 1
    return out


_SCALE_ATTRS = {"CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST"}
_WRITER_ATTRS = {"status", "reason", "end_time", "start_time", "setup_name", "setup_path", "software_version",
                 "metadata_json"}
BLOCK = 1 << 20  # samples copied per block document


def _salvage(path: Path, sb: Superblock, why: str) -> RecoverReport:
    """Copy what can be read of a damaged run into a new file beside it (see the module docstring)."""
    tmp = tempfile.mkdtemp(prefix="fpse-lab-salvage-")
    out = _salvage_path(path)
    try:
        work = Path(tmp) / path.name
        shutil.copyfile(path, work)
        with open(work, "r+b") as fh:  # pad a truncated copy to where HDF5 expects its end: reads there find zeros
            fh.truncate(max(sb.eof, os.path.getsize(work)))
        if sb.flags:
            clear_consistency_flags(work, sb)
        repair_global_heaps(work, global_heap_damage(work, sb))  # the zero padding too: a size-0 object loops HDF5
        try:
            f = open_readonly(work)
        except H5_ERRORS as e:
            raise UserError(f"{path}: cannot be recovered: HDF5 cannot open it at all ({_short(e)})") from None
        try:
            report = _copy_readable(f, path, out, min(os.path.getsize(path), sb.eof), why)
        finally:
            _close(f)
        from fpse_lab.runs.reader import open_run
        try:
            with open_run(out):  # a salvage fpse-lab cannot read would be no recovery
                pass
        except UserError as e:
            raise UserError(f"{path}: cannot be recovered: what can be read of it is not a readable run "
                            f"({str(e).removeprefix(str(out) + ': ')}); left as it was") from None
        return report
    except OSError as e:
        _remove(out)
        raise UserError(f"{path}: cannot write the salvaged copy {out} ({e.strerror or e})") from None
    except BaseException:
        _remove(out)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _try(lost: list[str], what: str, fun, default=None):
    try:
        return fun()
    except H5_ERRORS as e:
        lost.append(f"{what} ({_short(e)})")
        return default


def _copy_readable(f: h5py.File, path: Path, out: Path, size: int, why: str) -> RecoverReport:
    from fpse_lab import __version__
    from fpse_lab.runs.reader import events_from_rows

    lost: list[str] = [why]
    attrs = _try(lost, "the root attributes", lambda: {k: _python(v) for k, v in f.attrs.items()}, {})
    before = attrs.get("status")
    if not isinstance(before, str):
        lost.append("the run's status")
        before = None
    setup = _try(lost, "/setup", lambda: _python(f["setup"][()]), None)
    rows = []
    if _try(lost, "/events", lambda: "events" in f, False):
        table = _try(lost, "/events", lambda: f["events"])
        if table is not None:
            n, problem = _try(lost, "/events", lambda: _readable_prefix(table, size), (0, None))
            if problem:
                lost.append(f"/events: {problem}")
            rows = _try(lost, "/events", lambda: table[:n], [])
    events, problems = events_from_rows(rows)
    lost += problems

    streams = {}
    groups = _try(lost, "the list of streams", lambda: stream_groups(f), {})
    for name, group in groups.items():
        spec = _try(lost, f"stream {name!r}", lambda: _stream_spec(group, size, lost))
        if spec is not None:
            streams[name] = spec

    if not any(s["length"] for s in streams.values()):
        raise UserError(f"{path}: cannot be recovered: not one sample of it can be read ({why}); left as it was")
    setup = "" if setup is None else setup
    start = attrs.get("start_time") if isinstance(attrs.get("start_time"), str) else now_iso()
    try:
        metadata = json.loads(attrs.get("metadata_json", "{}"))
    except (TypeError, ValueError):
        metadata = None
    if not isinstance(metadata, dict):
        lost.append("metadata_json (not a JSON object)")
        metadata = {}
    status = "aborted" if before not in STOP_STATUSES else before
    last = 0.0
    with RunWriter(out, flush_interval_s=math.inf) as writer:
        writer({"kind": "start", "time": start, "setup_name": str(attrs.get("setup_name", "")), "setup_text": str(setup),
                "setup_path": str(attrs.get("setup_path", "")), "software_version": str(attrs.get("software_version", __version__)),
                "metadata": metadata})
        writer({"kind": "descriptor", "streams": {name: s["descriptor"] for name, s in streams.items()}})
        for name, s in streams.items():
            for a in range(0, s["length"], BLOCK):
                b = min(s["length"], a + BLOCK)
                block = {key: ds[a:b] for key, ds in s["datasets"].items()}
                writer({"kind": "block", "stream": name, "time": block.pop("time"), "data": block})
            if s["length"]:
                last = max(last, float(s["datasets"]["time"][s["length"] - 1]))
        for e in events:
            writer({"kind": "event", "time_s": e.time_s, "event": e.kind, "detail": e.detail})
        reason = (attrs.get("reason") if before in STOP_STATUSES else
                  "the writer died while the run was running" if before == "running" else "its status is lost")
        writer({"kind": "stop", "time": _after_start(start, last) if before == "running" or "end_time" not in attrs
                else str(attrs["end_time"]), "status": status, "reason": f"recovered from a damaged file: {why}; {reason}"})
    actions = [f"copied {sum(s['length'] for s in streams.values())} samples of {len(streams)} streams and "
               f"{len(events)} events into {out}"]
    with h5py.File(out, "r+", libver=LIBVER) as g:
        for key, value in attrs.items():
            if key not in _WRITER_ATTRS:
                g.attrs[key] = value if isinstance(value, (str, bool, int, float)) else json.dumps(value)
        for name, s in streams.items():
            for key, ds_attrs in s["dataset_attrs"].items():
                for k, v in ds_attrs.items():
                    if k not in g[name][key].attrs:
                        g[name][key].attrs[k] = v
        analyses = _try(lost, "/analysis", lambda: dict(f["analysis"].items()) if "analysis" in f else {}, {})
        for aname, ds in analyses.items():
            text = _try(lost, f"/analysis/{aname}", lambda: ds[()])
            if text is not None:
                new = g.require_group("analysis").create_dataset(aname, data=text, dtype=h5py.string_dtype("utf-8"))
                for k, v in _try(lost, f"/analysis/{aname}", lambda: dict(ds.attrs), {}).items():
                    new.attrs[k] = v
        g.attrs["recovered_from"] = str(path)
        g.attrs["recovered_time"] = now_iso()
        g.attrs["recovery_lost"] = json.dumps(lost)
    return RecoverReport(path, before, status, actions, out, lost)


def _stream_spec(group: h5py.Group, size: int, lost: list[str]) -> dict | None:
    """What of a stream group can be copied: its descriptor, datasets, common readable length."""
    rate = _rate(group.attrs.get("sample_rate_hz"))
    attrs = {k: _python(v) for k, v in group.attrs.items() if k != "sample_rate_hz" and k not in _SCALE_ATTRS}
    if math.isnan(rate) and group.name == "/channels":  # the probe's rate survives on its fields
        rates = {r for r in (_rate(group[k].attrs.get("sample_rate_hz")) for k in field_names(group)) if not math.isnan(r)}
        rate = rates.pop() if len(rates) == 1 else rate
    datasets, fields, ds_attrs, lengths = {}, {}, {}, []
    for key in ["time", *field_names(group)]:
        ds = _try(lost, f"{group.name}/{key}", lambda: group[key])
        if ds is None:
            if key == "time":
                return None
            continue
        n, problem = _readable_prefix(ds, size)
        if problem:
            lost.append(f"{ds.name}: {problem}")
        n = _readable_rows(ds, n)
        if ds.dtype.kind not in "fiub":
            lost.append(f"{ds.name}: not numbers")
            continue
        a = {k: _python(v) for k, v in ds.attrs.items() if k not in _SCALE_ATTRS and k != "t0_s"}
        datasets[key], lengths = ds, lengths + [n]
        ds_attrs[key] = {k: v for k, v in a.items() if k not in ("units", "sample_rate_hz", "description")}
        if key != "time":
            dtype = ds.dtype.name if ds.dtype.name in FIELD_DTYPES else "float64"
            fields[key] = {"units": str(a.get("units", "")), "dtype": dtype, "description": str(a.get("description", ""))}
    if "time" not in datasets:
        return None
    length = min(lengths)
    if len(set(lengths)) > 1:
        lost.append(f"{group.name}: datasets cut to their common readable length {length} "
                    f"(from {', '.join(str(n) for n in lengths)})")
    return {"descriptor": {"sample_rate_hz": None if math.isnan(rate) else rate, "fields": fields, "attrs": attrs},
            "datasets": datasets, "dataset_attrs": ds_attrs, "length": length}


def _rate(value) -> float:
    """A sample-rate attribute as a rate, or NaN (irregular, or not a rate at all)."""
    try:
        rate = float(value)
    except (TypeError, ValueError):
        return math.nan
    return rate if math.isfinite(rate) and 0 < rate <= 1e9 else math.nan


def _readable_rows(ds: h5py.Dataset, n: int) -> int:
    """The longest prefix of the first ``n`` rows that reads without an error (checked block by block)."""
    step = int(ds.chunks[0]) if ds.chunks else max(n, 1)
    good = 0
    while good < n:
        stop = min(n, good + max(step, BLOCK // step * step))
        try:
            ds[good:stop]
        except H5_ERRORS:
            for a in range(good, stop, step):  # find the first bad chunk in the block
                try:
                    ds[a:min(stop, a + step)]
                except H5_ERRORS:
                    return a
            return stop
        good = stop
    return n
