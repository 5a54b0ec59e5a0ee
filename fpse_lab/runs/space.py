"""How much a run file may still grow: the file-size limit (``ulimit -f``) and the free disk space.

A write that fails inside HDF5 (``File too large``, ``No space left on device``) leaves the
library unable to close the file cleanly, and the process can crash at exit. So the writer
never lets it come to that: before every flush it estimates what the flush will add to the
file and stops the run cleanly while the flush, one more like it and the end of the run (the
last events, closing the SWMR file, reopening it to record the status) still fit.

What a flush adds is the chunks it allocates: HDF5 allocates a whole chunk the first time a
chunk is written, so appending ``pending`` values to a dataset of ``length`` values in chunks
of ``chunk`` allocates the chunks from the one holding value ``length`` (unless it already
exists) to the one holding value ``length + pending - 1``. The chunk index and the object
headers grow a little on top of that; the writer learns by how much from the flushes it has
done (``METADATA_SLACK_BYTES`` plus twice the largest excess seen).
"""

from __future__ import annotations

import math
import os
import resource
from pathlib import Path

KIB, MIB = 1024, 1024 * 1024
RESERVE_BYTES = 256 * KIB  # the end of a run (measured: 7 KiB; a new events chunk and TEC chunks: 95 KiB), twice over
METADATA_SLACK_BYTES = 64 * KIB  # chunk index and object headers of one flush, before any is measured
DISK_MARGIN_BYTES = 16 * MIB  # free space left to the rest of the system on the run file's disk
START_BYTES = 64 * KIB  # a new run file before its first samples: superblock, setup text, empty datasets


def file_size_limit() -> float:
    """The soft file-size limit of this process in bytes (``ulimit -f``), or infinity."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return math.inf if soft == resource.RLIM_INFINITY else float(soft)


def free_disk_bytes(folder: str | os.PathLike) -> float:
    """Bytes an unprivileged writer may still use on the disk holding ``folder``."""
    st = os.statvfs(folder)
    return float(st.f_bavail * st.f_frsize)


def room_bytes(folder: str | os.PathLike, file_size: int) -> tuple[float, str]:
    """How many bytes a file of ``file_size`` bytes in ``folder`` may still grow, and what limits it."""
    limit, free = file_size_limit(), free_disk_bytes(folder)
    by_limit, by_disk = limit - file_size, free - DISK_MARGIN_BYTES
    if by_limit <= by_disk:
        return by_limit, f"the file-size limit (ulimit -f) of {limit / KIB:.0f} KiB"
    return by_disk, f"the free space on the disk ({free / MIB:.1f} MiB free, {DISK_MARGIN_BYTES // MIB} MiB kept free)"


def chunk_growth(length: int, pending: int, chunk: int, itemsize: int) -> int:
    """Bytes of chunks that appending ``pending`` values to ``length`` values allocates."""
    if pending <= 0:
        return 0
    allocated = -(-length // chunk)  # chunks already holding data
    needed = -(-(length + pending) // chunk)
    return (needed - allocated) * chunk * itemsize


def check_room_to_start(path: Path) -> None:
    """Raise ``OSError`` if a new run file at ``path`` could not even be started and ended."""
    room, limit = room_bytes(path.parent, 0)
    if room < START_BYTES + RESERVE_BYTES:
        raise OSError(f"{limit} leaves {max(room, 0) / KIB:.0f} KiB for the run file; a run needs at least "
                      f"{(START_BYTES + RESERVE_BYTES) / KIB:.0f} KiB")
