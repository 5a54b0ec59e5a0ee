"""Saving a figure where the user asked: the format comes from the suffix, checked first."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import UserError

if TYPE_CHECKING:  # matplotlib loads only when a figure is drawn
    from matplotlib.figure import Figure

FORMATS = (".png", ".pdf", ".svg")


def check_figure_path(path: str | Path, option: str = "--plot") -> Path:
    """``path`` if a figure can be written there; else UserError naming ``option`` and the path.

    Call it before any work is done, so a bad path costs nothing.
    """
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise UserError(f"{path}: {option} must end in {', '.join(FORMATS[:-1])} or {FORMATS[-1]} "
                        f"(the format comes from the suffix)")
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: output folder does not exist ({option} {path})")
    if path.is_dir():
        raise UserError(f"{path}: is a folder ({option} needs a file name)")
    return path


def save_figure(fig: Figure, path: str | Path, option: str = "--plot") -> Path:
    """Write ``fig`` to ``path`` (PNG at 150 dpi, PDF, SVG); UserError if it cannot be written."""
    path = check_figure_path(path, option)
    try:
        fig.savefig(path, dpi=150)
    except OSError as exc:
        raise UserError(f"{path}: cannot write the figure ({exc.strerror or exc})") from None
    return path


def save_pages(figures, path: str | Path, option: str = "--plot") -> Path:
    """Write ``figures`` as the pages of one PDF (one figure: ``save_figure``)."""
    path = check_figure_path(path, option)
    if len(figures) == 1 or path.suffix.lower() != ".pdf":
        return save_figure(figures[0], path, option)
    from matplotlib.backends.backend_pdf import PdfPages
    try:
        with PdfPages(path) as pdf:
            for fig in figures:
                pdf.savefig(fig)
    except OSError as exc:
        raise UserError(f"{path}: cannot write the figure ({exc.strerror or exc})") from None
    return path
