"""A sampled channel read lazily from an HDF5 dataset (see fpse_lab/analysis/channel.py)."""

from __future__ import annotations

import h5py
import numpy as np


class H5Channel:
    """One field of a run file as a ``Channel``: samples stay on disk until ``read``.

    ``units`` and ``sample_rate_hz`` come from the dataset's attributes; ``t0_s`` from its
    ``t0_s`` attribute, else the first value of its attached time axis (a run still being
    written has no ``t0_s`` yet), else 0.
    """

    def __init__(self, dataset: h5py.Dataset, name: str):
        self.dataset = dataset
        self.name = name
        self.units = str(dataset.attrs.get("units", ""))
        self.sample_rate_hz = float(dataset.attrs.get("sample_rate_hz", np.nan))
        self.t0_s = float(dataset.attrs["t0_s"]) if "t0_s" in dataset.attrs else _first_time(dataset)

    def __len__(self) -> int:
        return int(self.dataset.shape[0])

    def __repr__(self) -> str:
        return f"H5Channel({self.name!r}, {len(self)} samples, {self.sample_rate_hz} Hz, {self.units!r})"

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return np.asarray(self.dataset[start:stop], dtype=np.float64)

    def times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        n = len(self)
        stop = n if stop is None else min(stop, n)
        return self.t0_s + np.arange(start, stop) / self.sample_rate_hz


def _first_time(dataset: h5py.Dataset) -> float:
    scales = dataset.dims[0]
    if len(scales) and scales[0].shape[0]:
        return float(scales[0][0])
    return 0.0
