"""What every report figure shares: an Agg-backed ``Figure`` and its caption.

A caption names the run, the setup and the hot-end temperature (what a reader of a paper
needs to know which experiment a figure shows); ``None`` parts are left out.
"""

from __future__ import annotations

from matplotlib.figure import Figure


def new_figure(width_in: float, height_in: float) -> Figure:
    """A figure on the Agg canvas (no pyplot, no display needed), constrained layout."""
    return Figure(figsize=(width_in, height_in), layout="constrained")


def caption_text(run: str | None = None, setup: str | None = None, hot_end_c: float | None = None,
                 hot_end_spread_c: float | None = None) -> str:
    """``run: NAME | setup: NAME | hot end: 315.0 C (+- 0.2)``, the parts that are known."""
    parts = []
    if run:
        parts.append(f"run: {run}")
    if setup:
        parts.append(f"setup: {setup}")
    if hot_end_c is not None:
        spread = f" (± {hot_end_spread_c:.1f})" if hot_end_spread_c is not None else ""
        parts.append(f"hot end: {hot_end_c:.1f} °C{spread}")
    return " | ".join(parts)


def caption(fig: Figure, title: str, **parts) -> None:
    """Title the figure with ``title`` and, below it, the caption of ``parts`` (see caption_text)."""
    text = caption_text(**parts)
    fig.suptitle(f"{title}\n{text}" if text else title, fontsize="medium")
