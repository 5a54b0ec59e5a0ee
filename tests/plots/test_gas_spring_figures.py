"""The chapter-3 figures render with their parts (axes, labels, lines)."""

import numpy as np

from fpse_lab.analysis.limit_cycle import AmplitudeMap
from fpse_lab.plots import gas_spring as plots


def test_root_locus_figure_has_its_parts():
    fig = plots.root_locus_figure(vary="fl", values=np.linspace(-1, 0, 21))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Re λ" and ax.get_ylabel() == "Im λ"
    assert "Hopf fl = -0.22" in [t.get_text() for t in ax.get_legend().get_texts()][0]
    assert len(ax.collections) >= 1 and "Root locus" in fig.get_suptitle()


def test_amplitude_map_figure_has_two_panels_with_the_hopf_line():
    kp, kc = np.array([0.0, 0.3]), np.array([0.0, 0.5, 1.0])
    z = np.ones((2, 3))
    amap = AmplitudeMap(kp, kc, z, z, z, z, z, 30 * z, 0 * z, z > 0, np.array([[False] * 3, [True] * 3]),
                        -0.02, 0.05, (1.0, 1.0, 1.0), 300.0, 60.0)
    fig = plots.amplitude_map_figure(amap)
    panels = [a for a in fig.axes if a.get_xlabel()]
    assert [a.get_title() for a in panels] == ["displacer", "power piston"]
    for a in panels:
        assert a.get_xlabel() == "kc (cubic spring)" and a.get_ylabel() == "kp (linear spring)"
        assert any("Hopf kp = 0.264" in t.get_text() for t in a.get_legend().get_texts())


def test_root_locus_panels_have_a_shared_colour_scale():
    fig = plots.root_locus_panels_figure(kp_values=(0.2, 0.6), values=np.linspace(-1, 0, 11))
    panels = [a for a in fig.axes if a.get_xlabel() == "Re λ"]
    assert [a.get_title() for a in panels] == ["kp = 0.2", "kp = 0.6: no crossing"]
    assert any(a.get_ylabel() == "fl (load)" for a in fig.axes)  # the colorbar
