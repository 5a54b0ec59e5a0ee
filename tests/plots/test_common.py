"""What every figure shares: the Agg figure, the caption (run, setup, hot end) and the checked save."""

import pytest

from fpse_lab.app.figures import check_figure_path, save_figure
from fpse_lab.errors import UserError
from fpse_lab.plots.common import caption, caption_text, new_figure


def test_caption_names_what_is_known():
    assert caption_text(run="r1", setup="config2", hot_end_c=314.96, hot_end_spread_c=0.21) == \
        "run: r1 | setup: config2 | hot end: 315.0 °C (± 0.2)"
    assert caption_text(setup="config2") == "setup: config2" and caption_text() == ""
    fig = new_figure(4, 3)
    caption(fig, "Decays", run="r1", hot_end_c=100.0)
    assert fig._suptitle.get_text() == "Decays\nrun: r1 | hot end: 100.0 °C"


def test_figures_are_saved_where_asked_and_bad_paths_refused_before(tmp_path):
    fig = new_figure(4, 3)
    fig.subplots().plot([0, 1], [1, 0])
    for suffix in (".png", ".pdf", ".svg"):
        assert save_figure(fig, tmp_path / f"f{suffix}").stat().st_size > 500
    for bad, message in ((tmp_path / "f.txt", "must end in .png, .pdf or .svg"),
                         (tmp_path / "missing" / "f.png", "output folder does not exist"),
                         (tmp_path, "must end in")):
        with pytest.raises(UserError, match=message):
            check_figure_path(bad)
