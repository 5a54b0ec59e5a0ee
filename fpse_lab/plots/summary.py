"""The summary figure: zeta(T) and f_n(T) against the hot-end temperature, with the onset.

Top: every decay's damping ratio (small grey points with their errors), each temperature
step's weighted mean (error bars), the linear trend with its 95 % band, zero, the measured
onset and its interval (or the bound the data give) and the model's predicted onset. Bottom:
the natural frequency the same way. Sustained oscillations (limit cycles) are marked on the
axis: there the engine already runs by itself.
"""

from __future__ import annotations

import numpy as np

from .common import caption, new_figure


def summary_figure(s):
    """The figure of a ``SummaryResult`` (two panels sharing the temperature axis).

    Examples
    --------
    >>> import fpse_lab as fl
    >>> fig = fl.plots.summary_figure(fl.summary("data/sweep.h5"))  # doctest: +SKIP
    """
    fig = new_figure(9, 7.5)
    runs = sorted({r["run"] or r["source"] for r in s.rows})
    temps = [st["hot_end_c"] for st in s.steps if st["hot_end_c"] is not None]
    title = "fpse-lab summary: damping ratio and natural frequency against the hot-end temperature"
    if temps:
        title += f"\nhot end {min(temps):.1f} to {max(temps):.1f} °C in {len(temps)} step(s)"
    caption(fig, title, run=", ".join(runs[:3]) + (f" and {len(runs) - 3} more" if len(runs) > 3 else ""),
            setup=s.data.get("setup_name"))
    ax_z, ax_f = fig.subplots(2, 1, sharex=True)
    _panel(ax_z, s, "zeta", "zeta_stderr", "damping ratio zeta")
    _panel(ax_f, s, "fn_hz", "fn_stderr_hz", "natural frequency f_n [Hz]")
    ax_z.axhline(0.0, color="k", lw=0.8)
    _trend(ax_z, s)
    _onsets(ax_z, s)
    _onsets(ax_f, s, labels=False)
    ax_f.set_xlabel("hot-end temperature [°C]")
    ax_z.legend(fontsize=8, loc="best")
    return fig


def _panel(ax, s, key, se_key, label):
    rows = [r for r in s.rows if r["hot_end_c"] is not None and r[key] is not None]
    if rows:
        ax.errorbar([r["hot_end_c"] for r in rows], [r[key] for r in rows],
                    yerr=[r[se_key] or 0.0 for r in rows], fmt=".", ms=3, color="0.6", elinewidth=0.6,
                    label="each decay", zorder=2)
    steps = [st for st in s.steps if st["hot_end_c"] is not None and st[key] is not None]
    if steps:
        ax.errorbar([st["hot_end_c"] for st in steps], [st[key] for st in steps],
                    yerr=[st[se_key] or 0.0 for st in steps],
                    xerr=[st["hot_end_spread_c"] or 0.0 for st in steps], fmt="o", ms=5, color="C0",
                    capsize=3, label="step mean", zorder=3)
    lc = [st["hot_end_c"] for st in s.steps if st["self_oscillating"] and st["hot_end_c"] is not None]
    for i, t in enumerate(lc):
        ax.axvline(t, color="C1", lw=1.2, ls="-.", label="limit cycle (self-oscillating)" if i == 0 else None)
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)


def _trend(ax, s):
    tr = (s.onset or {}).get("trend")
    temps = [st["hot_end_c"] for st in s.steps if st["hot_end_c"] is not None]
    if not tr or not temps:
        return
    lo = min(temps + [v for v in (s.onset.get("ci_c") or []) if v is not None] + [s.onset.get("hot_end_c") or min(temps)])
    hi = max(temps + [v for v in (s.onset.get("ci_c") or []) if v is not None] + [s.onset.get("hot_end_c") or max(temps)])
    pad = 0.05 * (hi - lo or 10.0)
    t = np.linspace(lo - pad, hi + pad, 200)
    a, b = tr["intercept"], tr["slope_per_c"]
    (vaa, vab), (_, vbb) = tr["cov"]
    y = a + b * t
    band = 1.96 * np.sqrt(np.maximum(vaa + 2 * t * vab + t * t * vbb, 0.0))
    ax.plot(t, y, color="C3", lw=1.0, label="linear trend")
    ax.fill_between(t, y - band, y + band, color="C3", alpha=0.15, lw=0, label="95 % band of the trend")


def _onsets(ax, s, labels=True):
    o = s.onset or {}
    low, high = (o.get("ci_c") or [None, None])
    if o.get("hot_end_c") is not None:
        ax.axvline(o["hot_end_c"], color="C3", lw=1.2, ls="--",
                   label=f"measured onset {o['hot_end_c']:.1f} °C" + ("" if o.get("reached") else " (extrapolated)")
                   if labels else None)
    if low is not None and high is not None:
        ax.axvspan(low, high, color="C3", alpha=0.1, label="its 95 % interval" if labels else None)
    elif low is not None:
        ax.axvline(low, color="C3", lw=0.8, ls=":", label=f"onset above {low:.1f} °C" if labels else None)
        ax.annotate("", xy=(low + 0.04 * (ax.get_xlim()[1] - ax.get_xlim()[0]), 0.9), xytext=(low, 0.9),
                    xycoords=("data", "axes fraction"), arrowprops={"arrowstyle": "->", "color": "C3"})
    if s.model_onset_c is not None:
        ax.axvline(s.model_onset_c, color="C2", lw=1.2, ls="--",
                   label=f"model onset {s.model_onset_c:.1f} °C" if labels else None)
