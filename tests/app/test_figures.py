"""The report figures have their parts: panels, axis labels with units, lines and captions."""

import io
import re
import numpy as np

import fpse_lab as fl
from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.app.text import pm
from fpse_lab.plots.identify import decay_rows, identify_report
from fpse_lab.plots.summary import summary_figure

from .conftest import PLUCKS, STEPS_C


def _labels(ax):
    return [line.get_label() for line in ax.get_lines()] + [c.get_label() for c in ax.collections]


def test_identify_report_one_row_per_decay(sweep_result):
    rows = decay_rows(sweep_result)
    assert len(rows) == len(STEPS_C) * PLUCKS
    chosen = [rows[0], rows[-1]]  # the coolest and the hottest step: no Hilbert backbone in short decays
    with fl.open_run(sweep_result.source) as run:
        fig = identify_report(sweep_result, run, rows=chosen)
    assert "run: sweep" in fig._suptitle.get_text() and "setup: config2" in fig._suptitle.get_text()
    lo, hi = (min(d.hot_end_c for _, d in chosen), max(d.hot_end_c for _, d in chosen))
    assert f"hot end {lo:.1f} to {hi:.1f} °C" in fig._suptitle.get_text() and hi - lo > 45
    subs = fig.subfigs
    assert len(subs) == 2
    for sub, (_, d) in zip(subs, chosen):
        axes = sub.axes
        decay, residual, logdec, spectrum = axes[:4]
        assert decay.get_ylabel() == "displacement [mm]" and residual.get_xlabel() == "time [s]"
        assert residual.get_ylabel() == "residual [mm]"
        assert {"data", "least-squares model", "envelope A e^(-zeta w_n t)"} <= set(_labels(decay))
        assert logdec.get_ylabel() == "ln(peak-to-peak height / mm)" and "half cycles" in logdec.get_xlabel()
        used = [line for line in logdec.get_lines() if line.get_label() == "peaks used"][0]
        assert len(used.get_xdata()) == d.methods["log_decrement"].data["n_pairs_used"]
        assert spectrum.get_xlabel() == "frequency [Hz]" and spectrum.get_ylabel() == "|X(f)| [mm s]"
        assert f"zeta {pm(d.zeta, d.zeta_stderr)}" in sub._suptitle.get_text()
        # the decay is shown, not the whole record: the panel ends where it sank into the noise
        t = decay.get_lines()[0].get_xdata()
        assert t.max() - d.t_start_s < 0.8 * (d.t_end_s - d.t_start_s) + 0.5
    titles = [ax.get_title() for sub in subs for ax in sub.axes]
    assert len(fig.axes) == 8 and not any("Hilbert" in t for t in titles)  # left out where it does not apply
    why = rows[0][1].methods["hilbert"].error  # and the text says why
    assert why and re.search(rf"no Hilbert backbone for segments? (\d+, )*{rows[0][1].segment}\b[^\n]*: {re.escape(why)}",
                             sweep_result.text())
    fig.savefig(io.BytesIO(), format="png", dpi=60)


def test_hilbert_panel_where_it_applies():
    t = np.arange(1500) / 500.0  # 3 s, 15 periods of a lightly damped 5 Hz decay
    wn = 2 * np.pi * 5.0
    x = np.exp(-0.03 * wn * t) * np.cos(wn * t) + 1e-4 * np.random.default_rng(2).standard_normal(t.size)
    channels = {"x_p": ArrayChannel("x_p", "mm", 500.0, x)}
    result = fl.identify(channels)
    fig = identify_report(result, channels)
    backbone = [ax for ax in fig.axes if ax.get_title() == "Hilbert backbone (FREEVIB)"]
    assert len(backbone) == 1 and backbone[0].get_xlabel() == "amplitude [mm]"
    assert backbone[0].get_ylabel() == "natural frequency [Hz]"
    assert "damping ratio" in [ax.get_ylabel() for ax in fig.axes]


def test_summary_figure_parts(sweep_result):
    s = fl.summary(sweep_result)
    s = type(s)(s.rows, s.steps, s.onset, 357.0, data={**s.data, "model_onset_c": 357.0})
    fig = summary_figure(s)
    zeta, fn = fig.axes[:2]
    assert zeta.get_ylabel() == "damping ratio zeta" and fn.get_ylabel() == "natural frequency f_n [Hz]"
    assert fn.get_xlabel() == "hot-end temperature [°C]"
    legend = [t.get_text() for t in zeta.get_legend().get_texts()]
    assert {"linear trend", "95 % band of the trend", "step mean", "each decay"} <= set(legend)
    assert any(t.startswith("measured onset ") for t in legend) and "model onset 357.0 °C" in legend
    # the linearised model of the run's setup (config2) over the measured range, in both panels
    curve = s.data["model_curve"]
    for ax, key in ((zeta, "zeta"), (fn, "fn_hz")):
        model = [line for line in ax.get_lines() if line.get_label() == "engine model, linearised"]
        assert len(model) == 1 and list(model[0].get_ydata()) == curve[key]
    assert min(curve["hot_end_c"]) < STEPS_C[0] and max(curve["hot_end_c"]) > STEPS_C[-1]
    assert f"hot end {STEPS_C[0]:.1f} to {STEPS_C[-1]:.1f} °C in {len(STEPS_C)} step(s)" in fig._suptitle.get_text()
    fig.savefig(io.BytesIO(), format="png", dpi=60)


def test_cli_plot_pdf_has_a_page_per_decay(sweep_result, tmp_path, capsys):
    from fpse_lab.cli import main

    out = tmp_path / "report.pdf"
    assert main(["identify", str(tmp_path / "nothing.h5"), "--plot", str(out)]) == 2  # bad input: no figure
    assert not out.exists()
    capsys.readouterr()
    from fpse_lab.app.identify import report_figures

    pages = report_figures(sweep_result, per_decay=True)
    assert len(pages) == len(STEPS_C) * PLUCKS and all(len(p.subfigs) == 1 for p in pages)


def test_a_mode_with_null_numbers_draws_no_model_curve():
    """A least-squares mode whose amplitude the fit could not make finite is null in the JSON;
    the report then draws no model curve for that decay (it crashed building one: "must be
    real number, not NoneType")."""
    from types import SimpleNamespace

    from fpse_lab.plots.identify import _lsq_model

    mode = {"amplitude": None, "phase_rad": 0.1, "sigma_per_s": 3.0, "omega_rad_s": 35.0}
    lsq = SimpleNamespace(error=None, data={"modes": [mode], "t0_s": 1.0, "offset": 0.0})
    d = SimpleNamespace(methods={"least_squares": lsq}, fd_hz=5.6)
    assert _lsq_model(d) is None
    mode["amplitude"] = 1e-3
    assert _lsq_model(d) is not None
