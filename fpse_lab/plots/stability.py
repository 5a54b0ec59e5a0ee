"""The stability figure: how the linearised engine's two modes change with the hot-end temperature,
the load damping and each sweep.

One row per parameter, two panels per row: the damping ratio of each mode (log axis: the
piston's 0.2-0.3 and the displacer's 1e-4 are both readable; a symmetric-log axis through zero
when a mode turns unstable, with the line zeta = 0 where it starts to self-oscillate) and the
natural frequency of each mode. The temperature runs in degC from the cold end to what matters
(the TEC's limit, the setup's hot end, past the onset); markers say in words what they are.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, NullFormatter

from ..app.stability import CELSIUS, ModeCurves, StabilityResult
from ..parameters import PARAMETERS
from .common import caption, new_figure

COLORS = {"piston": "tab:blue", "displacer": "tab:orange"}


def _zeta_axis(ax, curves: ModeCurves) -> None:
    """Log axis for positive damping ratios, symmetric-log through zero when one is negative."""
    z = np.concatenate([v[np.isfinite(v)] for v in curves.damping_ratio.values()] or [np.array([1.0])])
    if z.size and np.all(z > 0):
        ax.set_yscale("log")
        lo, hi = z.min(), z.max()
        ax.set_ylim(10 ** math.floor(math.log10(lo) - 0.1), 10 ** math.ceil(math.log10(hi) + 0.1))
        ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=12))
        ax.yaxis.set_minor_formatter(NullFormatter())
    else:  # a mode turns unstable: symmetric log through zero, at most four decades a side
        mag = np.abs(z[z != 0])
        top = math.ceil(math.log10(mag.max())) if mag.size else 0
        bottom = math.ceil(math.log10(-z.min())) if z.min() < 0 else top
        lin_exp = max(math.floor(math.log10(np.percentile(mag, 10))) if mag.size else top - 3, top - 6)
        ax.set_yscale("symlog", linthresh=10.0 ** lin_exp)
        step = max(1, math.ceil((top - lin_exp) / 3))
        decades = range(lin_exp, top + 1, step)
        ax.set_yticks([-10.0 ** e for e in decades if e <= bottom][::-1] + [0.0] + [10.0 ** e for e in decades])
        ax.set_ylim(-10.0 ** max(bottom, lin_exp), 10.0 ** top)
        ax.yaxis.set_minor_formatter(NullFormatter())
        zero = ax.axhline(0.0, color="k", lw=0.8, label="zeta < 0: the mode grows (self-oscillation)")
        ax.legend(handles=[zero], fontsize="small", loc="lower right")


def _row(axes, curves: ModeCurves, xlabel: str, log_x: bool) -> None:
    ax_z, ax_f = axes
    for name in ("piston", "displacer"):
        ax_z.plot(curves.values, curves.damping_ratio[name], color=COLORS[name], label=f"{name} mode")
        ax_f.plot(curves.values, curves.natural_frequency_hz[name], color=COLORS[name], label=f"{name} mode")
    _zeta_axis(ax_z, curves)
    ax_z.set_ylabel("damping ratio zeta")
    ax_f.set_ylabel("natural frequency [Hz]")
    fmax = max(float(np.nanmax(v)) for v in curves.natural_frequency_hz.values())
    ax_f.set_ylim(0.0, 1.15 * fmax)
    for ax in axes:
        ax.set_xlabel(xlabel)
        if log_x:
            ax.set_xscale("log")
        ax.grid(True, which="major", lw=0.3)


def _vline(axes, x: float, label: str, **style) -> None:
    for ax in axes:
        ax.axvline(x, label=label, **style)


def stability_figure(result: StabilityResult) -> Figure:
    """The stability figure of a :func:`fpse_lab.app.stability.stability` result.

    Parameters
    ----------
    result : StabilityResult

    Returns
    -------
    matplotlib.figure.Figure
        Rows: hot-end temperature (degC), load damping, then one per sweep; columns: damping
        ratio and natural frequency of each mode. Not saved: the caller decides where it goes.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> fig = fl.plots.stability_figure(fl.stability("configs/config2.yaml"))
    >>> len(fig.axes)
    4
    """
    p = result.params
    rows = 2 + len(result.sweeps)
    fig = new_figure(11.0, 3.3 * rows + 0.6)
    axes = fig.subplots(rows, 2, squeeze=False)

    hot = result.curves["hot_temperature_c"]
    _row(axes[0], hot, "hot-end temperature [°C]", log_x=False)
    _vline(axes[0], p.t_h - CELSIUS, f"setup hot end ({p.t_h - CELSIUS:.0f} °C)", color="0.4", ls=":")
    if result.tec_max_k is not None and result.tec_max_k - CELSIUS <= hot.values[-1]:
        _vline(axes[0], result.tec_max_k - CELSIUS, f"TEC upper limit ({result.tec_max_k - CELSIUS:.0f} °C)",
               color="tab:red", ls="--", lw=0.9)
    if result.onset_c is not None:
        _vline(axes[0], result.onset_c, f"model onset of self-oscillation ({result.onset_c:.0f} °C)",
               color="k", ls="-.", lw=0.9)
    onset = ("model onset of self-oscillation at %.0f °C" % result.onset_c if result.onset_c is not None else
             "no onset of self-oscillation up to %.0f °C" % result.onset_range_c[1])
    axes[0, 0].set_title(f"hot-end temperature: {onset}", fontsize="medium")

    damp = result.curves["linear_damping"]
    _row(axes[1], damp, "load damping f_l [N s/m]", log_x=True)
    if p.f_l > 0:
        _vline(axes[1], p.f_l, f"setup load damping ({p.f_l:.3g} N s/m)", color="0.4", ls=":")
    lin = result.hopf.get("linear_damping")
    if lin is not None and lin.found and math.isfinite(lin.value):
        _vline(axes[1], lin.value, f"Hopf point: self-oscillates {lin.unstable} {lin.value:.2g} N s/m",
               color="k", ls="-.", lw=0.9)
    axes[1, 0].set_title(f"load damping at the setup's hot end ({p.t_h - CELSIUS:.0f} °C)", fontsize="medium")

    for row, sw in zip(axes[2:], result.sweeps):
        par = PARAMETERS.get(sw.sweep.parameter)
        label = par.description if par is not None else sw.sweep.key
        unit = par.unit if par is not None else ""
        _row(row, sw.curves, label + (f" [{unit}]" if unit and unit != "1" else ""), log_x=sw.sweep.log)
        for h in sw.hopf_points:
            _vline(row, h.value, f"Hopf point ({h.mode} mode, unstable {h.unstable})", color="k", ls="-.", lw=0.9)
        row[0].set_title(f"sweep {sw.sweep.text}", fontsize="medium")

    for ax in axes[:, 1]:  # both panels of a row draw the same lines: one legend a row
        ax.legend(fontsize="small", loc="best")
    caption(fig, "Linearised engine model: damping and frequency of its two modes", setup=result.setup,
            hot_end_c=result.hot_end_c)
    return fig
