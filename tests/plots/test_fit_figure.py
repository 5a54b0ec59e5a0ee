"""The engine-fit figure has its parts: data and model over each decay, residuals below, caption."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np

import fpse_lab as fl
from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.model import engine
from fpse_lab.plots.fit import fit_figure
from fpse_lab.setupfile import load_setup


def test_model_over_data_with_residuals():
    setup, text = load_setup(Path(__file__).parents[2] / "configs" / "config2.yaml")
    p = engine.engine_params(setup.engine)
    t = np.arange(1200) / 400.0
    x = engine.simulate(p, t, (0.0, 0.0, 2e-3, 0.0))[2] + np.random.default_rng(0).normal(0, 6e-6, t.size)
    run = SimpleNamespace(channels={"x_p": ArrayChannel("x_p", "m", 400.0, x)}, events=[], setup_text=text,
                          path="synthetic.h5")
    decay = SimpleNamespace(t_start_s=0.0, t_end_s=3.0, fn_hz=5.6, zeta=0.21)
    result = fl.fit_engine(run, SimpleNamespace(channels={"x_p": SimpleNamespace(units="m", decays=[decay])}))
    fig = fit_figure(result)
    top, res = fig.axes
    assert top.get_ylabel() == "displacement [mm]" and res.get_ylabel() == "residual [mm]"
    assert res.get_xlabel() == "time in the run [s]"
    labels = [line.get_label() for line in top.get_lines()]
    assert labels == ["measured", "engine model, fitted"]
    data, model = (np.asarray(line.get_ydata()) for line in top.get_lines())
    assert np.max(np.abs(data - model)) < 0.05 and np.max(np.abs(data)) > 1.5  # mm: the fit lies on the data
    assert np.std(res.get_lines()[0].get_ydata()) < 0.01
    assert "R² = 0.99" in top.get_title() and "linear_damping = " in top.get_title()
    title = fig.get_suptitle()
    assert "run: synthetic.h5" in title and "setup: config2" in title and "hot end: 314.9 °C" in title
