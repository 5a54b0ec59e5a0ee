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
    _model(ax_z, s, "zeta", label=True)
    _model(ax_f, s, "fn_hz", label=True)
    _trend(ax_z, s)
    ax_z.set_xlim(*_shown_range(s))
    _onsets(ax_z, s)
    _onsets(ax_f, s, labels=False)
    ax_f.set_xlabel("hot-end temperature [°C]")
    ax_z.legend(fontsize=8, loc="best")
    if s.data.get("model_curve"):
        ax_f.legend(fontsize=8, loc="best")
    return fig


def _model(ax, s, key, label: bool) -> None:
    """The linearised engine model of the run's setup over the measured range, where there is one."""
    curve = s.data.get("model_curve")
    if curve and curve.get(key):
        ax.plot(curve["hot_end_c"], curve[key], color="C2", lw=1.2, ls="--", zorder=1,
                label="engine model, linearised" if label else None)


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


def _shown_range(s) -> tuple[float, float]:
    """The temperatures that matter: the measured steps, the measured onset and its interval when
    they lie near the data (an extrapolation far beyond them is annotated at the edge instead),
    and the model's onset when it is comparably near."""
    temps = [st["hot_end_c"] for st in s.steps if st["hot_end_c"] is not None] or [0.0, 100.0]
    lo, hi = min(temps), max(temps)
    near = max(hi - lo, 50.0)  # how far beyond the data an extrapolation is still shown
    o = s.onset or {}
    extra = [v for v in (o.get("hot_end_c"), *(o.get("ci_c") or ())) if v is not None and lo - near <= v <= hi + near]
    if s.model_onset_c is not None and lo - near <= s.model_onset_c <= hi + near:
        extra.append(s.model_onset_c)
    lo, hi = min([lo, *extra]), max([hi, *extra])
    pad = 0.08 * max(hi - lo, 20.0)
    return lo - pad, hi + pad


def _trend(ax, s):
    tr = (s.onset or {}).get("trend")
    temps = [st["hot_end_c"] for st in s.steps if st["hot_end_c"] is not None]
    if not tr or not temps:
        return
    t = np.linspace(*_shown_range(s), 200)
    a, b = tr["intercept"], tr["slope_per_c"]
    (vaa, vab), (_, vbb) = tr["cov"]
    y = a + b * t
    band = 1.96 * np.sqrt(np.maximum(vaa + 2 * t * vab + t * t * vbb, 0.0))
    ax.plot(t, y, color="C3", lw=1.0, label="linear trend")
    ax.fill_between(t, y - band, y + band, color="C3", alpha=0.15, lw=0, label="95 % band of the trend")


def _onsets(ax, s, labels=True):
    o = s.onset or {}
    low, high = (o.get("ci_c") or [None, None])
    x0, x1 = ax.get_xlim()
    t0 = o.get("hot_end_c")
    if t0 is not None and not x0 <= t0 <= x1:  # an extrapolation far beyond the data: said at the edge
        if labels:
            ax.annotate(f"trend reaches zero at {t0:.0f} °C\n(extrapolated, off the plot)", xy=(1.0, 0.5),
                        xycoords="axes fraction", xytext=(-8, 0), textcoords="offset points", ha="right",
                        va="center", fontsize=8, color="C3",
                        arrowprops={"arrowstyle": "->", "color": "C3"} if t0 > x1 else None)
        low = high = None
    elif t0 is not None:
        ax.axvline(t0, color="C3", lw=1.2, ls="--",
                   label=f"measured onset {t0:.1f} °C" + ("" if o.get("reached") else " (extrapolated)")
                   if labels else None)
    if low is not None and high is not None:
        ax.axvspan(low, high, color="C3", alpha=0.1, label="its 95 % interval" if labels else None)
    elif low is not None:
        ax.axvline(low, color="C3", lw=0.8, ls=":", label=f"onset above {low:.1f} °C" if labels else None)
        ax.annotate("", xy=(low + 0.04 * (ax.get_xlim()[1] - ax.get_xlim()[0]), 0.9), xytext=(low, 0.9),
                    xycoords=("data", "axes fraction"), arrowprops={"arrowstyle": "->", "color": "C3"})
    if s.model_onset_c is not None and x0 <= s.model_onset_c <= x1:
        ax.axvline(s.model_onset_c, color="C2", lw=1.2, ls="--",
                   label=f"model onset {s.model_onset_c:.1f} °C" if labels else None)
