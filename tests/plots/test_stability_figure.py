"""The stability figure has its parts: panels, labels in words, both modes inside the axes, caption."""

import numpy as np
import pytest

import fpse_lab as fl
from fpse_lab.plots.stability import stability_figure


@pytest.fixture(scope="module")
def figure():
    result = fl.stability("configs/config2.yaml", sweeps=[fl.Sweep("gas_stiffness_factor", 0.1, 1.0, 7)])
    return result, stability_figure(result)


def test_panels_labels_and_caption(figure):
    result, fig = figure
    axes = fig.axes
    assert len(axes) == 6  # hot-end temperature, load damping, one sweep; zeta and f_n each
    assert [a.get_xlabel() for a in axes[:2]] == ["hot-end temperature [°C]"] * 2
    assert [a.get_xlabel() for a in axes[2:4]] == ["load damping f_l [N s/m]"] * 2
    assert axes[4].get_xlabel().startswith("share phi of the Schmidt pressure force")
    assert {a.get_ylabel() for a in axes[::2]} == {"damping ratio zeta"}
    assert {a.get_ylabel() for a in axes[1::2]} == {"natural frequency [Hz]"}
    title = fig.get_suptitle()
    assert "setup: config2" in title and "hot end: 314.9 °C" in title


def test_legends_are_words(figure):
    _, fig = figure
    texts = [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]
    assert {"piston mode", "displacer mode", "setup hot end (315 °C)", "TEC upper limit (350 °C)",
            "setup load damping (1.49 N s/m)"} <= set(texts)
    assert not any("max_c" in t or "_k" in t for t in texts)


def test_both_modes_lie_inside_every_panel(figure):
    result, fig = figure
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        lines = [l for l in ax.get_lines() if l.get_label() in ("piston mode", "displacer mode")]
        assert len(lines) == 2
        for line in lines:
            y = np.asarray(line.get_ydata(), dtype=float)
            y = y[np.isfinite(y)]
            assert y.size and lo < y.min() and y.max() < hi  # no mode on the frame
            if ax.get_yscale() == "log":  # both modes readable: at least a decade of room each side
                assert y.min() / lo >= 1.0 and hi / y.max() >= 1.0
    x = fig.axes[0].get_lines()[0].get_xdata()
    assert x[0] == pytest.approx(25.35, abs=0.1) and x[-1] > 350.0  # the cold end to past the TEC's limit
