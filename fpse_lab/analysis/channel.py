"""What a sampled channel looks like to analysis code, wherever it was read from.

The protocol belongs to analysis (it is what analysis reads); ``fpse_lab.runs`` implements it
for HDF5 run files (``H5Channel``) and CSV exports (``ArrayChannel``).

A channel is a uniformly sampled 1-D signal: ``name``, ``units``, ``sample_rate_hz``, the
time of its first sample ``t0_s`` and ``read(start, stop)`` returning samples as float64.
HDF5 run channels read lazily from disk (so a one-hour run can be processed in chunks);
CSV channels hold their samples in memory.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Channel(Protocol):
    name: str
    units: str
    sample_rate_hz: float
    t0_s: float

    def __len__(self) -> int: ...

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray: ...


@dataclass
class ArrayChannel:
    """A channel whose samples are already in memory."""

    name: str
    units: str
    sample_rate_hz: float
    data: np.ndarray
    t0_s: float = 0.0

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return np.asarray(self.data[start:stop], dtype=np.float64)

    def times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        n = len(self)
        stop = n if stop is None else min(stop, n)
        return self.t0_s + np.arange(start, stop) / self.sample_rate_hz
