"""The engine-fit figure: the fitted model over the measured decay, with the residuals below.

One column per channel fitted, two rows per decay: displacement (data as dots, the fitted model
as a line, in mm) and the residual data - model (mm, the same unit), with the fit's R^2 and
parameters in the panel title.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from ..app.fit import DecayFit, EngineFit
from .common import caption, new_figure

MAX_DECAYS = 8  # decays drawn (the rest are fitted and reported, not drawn)


def _plain_ticks(ax) -> None:
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_scientific(False)
    ax.yaxis.set_major_formatter(fmt)


def _params_text(d: DecayFit) -> str:
    parts = []
    for n, e in d.parameters.items():
        if e.value is None:
            parts.append(f"{n} not separable")
        else:
            parts.append(f"{n} = {e.value:.4g} ± {e.stderr:.2g} {e.unit if e.unit != '1' else ''}".rstrip())
    return ", ".join(parts)


def fit_figure(result: EngineFit) -> Figure:
    """The engine model fitted over each decay, with its residuals.

    Parameters
    ----------
    result : EngineFit
        From :func:`fpse_lab.app.fit.fit_engine`.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels per decay drawn (at most ``MAX_DECAYS``): displacement in mm (data and model)
        and the residual in mm. Not saved: the caller decides where it goes.
    """
    decays = [d for ch in result.channels.values() for d in ch.decays][:MAX_DECAYS]
    fig = new_figure(10.0, 3.6 * len(decays) + 0.8)
    axes = fig.subplots(2 * len(decays), 1, squeeze=False, height_ratios=[3, 1] * len(decays))[:, 0]
    for i, d in enumerate(decays):
        ax, res = axes[2 * i], axes[2 * i + 1]
        for c in d.curves:
            ax.plot(c.t_s, c.data_m * 1e3, ".", ms=3, color="0.25", label="measured")
            ax.plot(c.t_s, c.model_m * 1e3, "-", lw=1.2, color="tab:orange", label="engine model, fitted")
            res.plot(c.t_s, c.residual_m * 1e3, ".", ms=2, color="tab:red", label="measured - model")
        res.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("displacement [mm]")
        res.set_ylabel("residual [mm]")
        res.set_xlabel("time in the run [s]")
        _plain_ticks(res)
        ax.legend(fontsize="small", loc="upper right")
        ax.set_title(f"{d.label}: R² = {d.r2:.4f}, residual rms {d.residual_rms * 1e3:.3g} mm\n{_params_text(d)}",
                     fontsize="small")
        for a in (ax, res):
            a.grid(True, lw=0.3)
    caption(fig, "Engine model fitted to the free decays", run=result.run, setup=result.setup_name,
            hot_end_c=result.hot_end_c)
    return fig
