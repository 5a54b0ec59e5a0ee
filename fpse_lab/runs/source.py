"""Open whatever ``identify`` is given: an HDF5 run file or an oscilloscope CSV export."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from ..errors import UserError


@dataclass
class Source:
    """Channels and events of a run or CSV file; ``run`` is the open ``Run`` for HDF5 input."""

    path: Path
    channels: dict
    events: list = field(default_factory=list)
    run: object | None = None
    problems: list[str] = field(default_factory=list)  # what is damaged in the file but was read anyway

    @property
    def is_run(self) -> bool:
        return self.run is not None

    @property
    def setup_text(self) -> str | None:
        return None if self.run is None else self.run.setup_text


@contextlib.contextmanager
def open_source(path: str | Path) -> Iterator[Source]:
    """A ``Source`` for ``path``: CSV by its ``.csv`` suffix, an HDF5 run file otherwise."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.suffix.lower() == ".csv":
        from .csvfile import read_csv
        csv = read_csv(path)
        yield Source(path, csv.channels, list(csv.events))
        return
    from .reader import open_run
    with open_run(path) as run:
        yield Source(path, run.channels, run.events, run, run.problems)
