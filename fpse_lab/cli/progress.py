"""Progress of a recording: a rich progress bar on a terminal, plain lines otherwise.

Both read ``elapsed 0:00:03, 0:00:07 left`` in the run's own time (simulated seconds with
``--no-pace``), then the samples recorded and the hot-end temperature; when the end is not
known (a soak, a sweep) the bar says what the run is doing instead of the time left.
"""

from __future__ import annotations

import contextlib
import time
from typing import IO, TYPE_CHECKING, Callable, Iterator

if TYPE_CHECKING:
    from ..acquire.loop import Progress


def clock(seconds: float) -> str:
    """``H:MM:SS`` of a duration."""
    s = int(max(seconds, 0.0))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def describe(p: Progress) -> str:
    """``elapsed 0:00:03, 0:00:07 left`` (or ``..., point 2/6 (143 C): soak``), samples and hot end."""
    when = f"elapsed {clock(p.elapsed_s)}"
    if p.left_s is not None:
        when += f", {clock(p.left_s + 0.999)} left"  # rounded up: "0:00:00 left" only at the end
    if p.activity and p.left_s is None:
        when += f", {p.activity}"
    hot = "-" if p.temperature_c is None else f"{p.temperature_c:.1f} degC"
    return f"{when}, {p.samples} samples, hot end {hot}"


@contextlib.contextmanager
def progress_reporter(stream: IO[str], plain_every_s: float = 2.0) -> Iterator[Callable[[Progress], None]]:
    """Yields a callable taking ``Progress``; draws a bar if ``stream`` is a terminal, else a line
    every ``plain_every_s`` of wall time (and the first and last)."""
    if stream.isatty():
        from rich.console import Console
        from rich.progress import BarColumn, Progress as Bar, TextColumn

        bar = Bar(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[text]}"),
                  console=Console(file=stream), transient=False)
        with bar:
            task = bar.add_task("record", total=None, text="")

            def update(p: Progress) -> None:
                total = None if p.left_s is None else p.elapsed_s + p.left_s
                bar.update(task, total=total, completed=p.elapsed_s, text=describe(p), description="record")

            yield update
        return

    last = [float("-inf")]

    def line(p: Progress) -> None:
        now = time.monotonic()
        end = p.left_s is not None and p.left_s <= 0
        if now - last[0] >= plain_every_s or end:
            last[0] = now
            print(f"recording: {describe(p)}", file=stream, flush=True)

    yield line
