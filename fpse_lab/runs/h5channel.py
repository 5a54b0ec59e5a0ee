"""A sampled channel read lazily from an HDF5 dataset (see fpse_lab/analysis/channel.py).

Reading a damaged or hostile file never raises an h5py error: every read goes through
``read_samples``, which turns h5py's ``OSError`` / ``KeyError`` / ``ValueError`` /
``RuntimeError`` into a ``UserError`` naming the file and the dataset. ``stored_length``
bounds a dataset by the samples the file actually holds, so a dataset that claims 2**40
samples in a 6 kB file is refused instead of being read as terabytes of fill values.
"""

from __future__ import annotations

import math

import h5py
import numpy as np

from fpse_lab.errors import UserError

#: The exceptions h5py raises for a damaged file (checksum, truncation, bad addresses, ...).
H5_ERRORS = (OSError, KeyError, ValueError, RuntimeError, TypeError, AttributeError)


def damaged(source, what: str, exc: BaseException) -> UserError:
    """The one-line error for an h5py failure while reading ``what`` of the run file ``source``."""
    text = str(exc).strip() or type(exc).__name__
    return UserError(f"{source}: damaged run file: cannot read {what} ({text[:200]}); "
                     f"`fpse-lab recover {source}` copies what can be read into a new file")


def read_samples(dataset: h5py.Dataset, start: int, stop: int, source) -> np.ndarray:
    """``dataset[start:stop]``, or a ``UserError`` naming ``source`` if the file cannot give it."""
    try:
        return dataset[start:stop]
    except H5_ERRORS as exc:
        raise damaged(source, f"{dataset.name} samples {start}..{stop}", exc) from None


def stored_length(dataset: h5py.Dataset, source, live: bool = False, kinds: str = "fiub") -> int:
    """How many leading samples of a 1-D dataset the file really holds.

    A chunked dataset holds at most (allocated chunks) x (chunk length) samples, a contiguous
    one its whole extent only if its storage is allocated inside the file. A finished file
    whose dataset claims more than one chunk beyond that is refused (a sparse or forged
    shape); a live file (its writer may be between resizing and writing) is cut to what is
    stored. Raises ``UserError`` for a wrong layout (not 1-D, a dtype kind not in ``kinds``:
    numbers by default, ``"V"`` for the events table).
    """
    name = dataset.name
    try:
        shape, dtype, chunks = dataset.shape, dataset.dtype, dataset.chunks
        if len(shape) != 1:
            raise UserError(f"{source}: not an fpse-lab run file layout: {name} has shape {shape}, not one axis of samples")
        if dtype.kind not in kinds:
            raise UserError(f"{source}: not an fpse-lab run file layout: {name} holds {dtype}, not numbers")
        n = int(shape[0])
        if n == 0:
            return 0
        if chunks is not None:
            held = dataset.id.get_num_chunks() * int(chunks[0])
        else:
            offset = dataset.id.get_offset()
            end = None if offset is None else offset + n * dtype.itemsize
            held = n if end is not None and end <= dataset.file.id.get_filesize() else 0
    except UserError:
        raise
    except H5_ERRORS as exc:
        raise damaged(source, f"the layout of {name}", exc) from None
    if n <= held:
        return n
    slack = int(chunks[0]) if chunks is not None else 0
    if live or n <= held + slack:
        return min(n, held)
    raise UserError(f"{source}: damaged run file: {name} claims {n} samples but the file holds at most {held}; "
                    f"`fpse-lab recover {source}` copies what can be read into a new file")


class H5Channel:
    """One field of a run file as a ``Channel``: samples stay on disk until ``read``.

    ``units`` and ``sample_rate_hz`` come from the dataset's attributes; ``t0_s`` from its
    ``t0_s`` attribute, else the first value of its attached time axis (a run still being
    written has no ``t0_s`` yet), else 0. ``len()`` is the number of samples the file holds
    (``stored_length``), at most the dataset's extent; ``source`` names the file in errors.
    """

    def __init__(self, dataset: h5py.Dataset, name: str, source=None, live: bool = False):
        self.dataset = dataset
        self.name = name
        self.source = dataset.file.filename if source is None else source
        self._live = live
        try:
            attrs = dataset.attrs
            self.units = _text(attrs.get("units", ""))
            self.sample_rate_hz = float(attrs.get("sample_rate_hz", np.nan))
            self.t0_s = float(attrs["t0_s"]) if "t0_s" in attrs else _first_time(dataset)
        except H5_ERRORS as exc:
            raise damaged(self.source, f"the attributes of {dataset.name}", exc) from None
        if not math.isfinite(self.t0_s):
            raise UserError(f"{self.source}: damaged run file: {dataset.name} starts at t0_s = {self.t0_s}")
        self._stored = stored_length(dataset, self.source, live)

    def refresh(self) -> None:
        """See what a live writer has appended since (SWMR)."""
        try:
            self.dataset.refresh()
        except H5_ERRORS as exc:
            raise damaged(self.source, f"{self.dataset.name}", exc) from None
        self._stored = stored_length(self.dataset, self.source, self._live)

    def __len__(self) -> int:
        return self._stored

    def __repr__(self) -> str:
        return f"H5Channel({self.name!r}, {len(self)} samples, {self.sample_rate_hz} Hz, {self.units!r})"

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        start, stop, _ = slice(start, stop).indices(len(self))
        return np.asarray(read_samples(self.dataset, start, max(start, stop), self.source), dtype=np.float64)

    def times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        n = len(self)
        stop = n if stop is None else min(stop, n)
        return self.t0_s + np.arange(start, stop) / self.sample_rate_hz


def python_value(value):
    """An attribute value as a plain Python object (text always valid UTF-8: a damaged byte becomes U+FFFD)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, str):
        return value.encode("utf-8", "surrogatepass").decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _text(value) -> str:
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def _first_time(dataset: h5py.Dataset) -> float:
    scales = dataset.dims[0]
    if len(scales) and scales[0].shape[0]:
        return float(scales[0][0])
    return 0.0
