"""The identification report figure: one row per decay.

Each row: the decay as recorded (displacement in mm, or the channel's own unit for a voltage)
with the least-squares model and its exponential envelope, the residuals below; ln of the
peak-to-peak heights with the log-decrement regression, its 95 % band and the peaks it used;
the magnitude spectrum with the peak, the half-power band and the matrix-pencil modes; and the
Hilbert backbone only where the analysis made one (the text output says why not otherwise).
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis.decay import DampedSinusoid, model, pack
from ..analysis.segment import read_block_means
from ..app.text import display_scale, num, pm
from .common import caption, new_figure

MAX_PLOT_POINTS = 20000
MAX_ROWS = 8  # decays drawn in one figure (evenly chosen); a PDF page each with ``pages``
LEAD_PERIODS = 1.5  # shown before the release, to see the pluck
ROW_HEIGHT_IN = 3.3


def decay_rows(result) -> list[tuple[str, object]]:
    """(channel name, Decay) of every identified decay, in channel then time order."""
    return [(name, d) for name, ch in result.channels.items() if ch.ok for d in ch.decays]


def identify_report(result, run=None, rows=None):
    """The report figure of an ``IdentifyResult``: one row per decay (at most MAX_ROWS, evenly
    chosen, when ``rows`` is not given), each with its data, model, envelope and residuals,
    log decrement, spectrum and (where it applies) Hilbert backbone.

    Parameters
    ----------
    result : IdentifyResult
    run : Run or Mapping[str, Channel], optional
        Where the samples are read (default: open ``result.source`` again).
    rows : list of (channel name, Decay), optional
        The decays to draw (default: all, at most MAX_ROWS).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import fpse_lab as fl
    >>> result = fl.identify("data/config2.h5")                 # doctest: +SKIP
    >>> fl.plots.identify_report(result).savefig("report.png")  # doctest: +SKIP
    """
    if run is None and result.source:
        from ..app.runs import open_run
        with open_run(result.source) as opened:
            return identify_report(result, opened, rows)
    channels = getattr(run, "channels", run) or {}
    all_rows = decay_rows(result)
    if rows is None:
        rows = all_rows if len(all_rows) <= MAX_ROWS else \
            [all_rows[i] for i in np.linspace(0, len(all_rows) - 1, MAX_ROWS).round().astype(int)]
    n = max(1, len(rows))
    fig = new_figure(16, ROW_HEIGHT_IN * n + 0.9)
    temps = [d.hot_end_c for _, d in rows if d.hot_end_c is not None]
    title = f"fpse-lab identify: {result.source or 'channels'}"
    if len(rows) < len(all_rows):
        title += f" ({len(rows)} of {len(all_rows)} decays shown)"
    one_temperature = bool(temps) and max(temps) - min(temps) < 2.0
    if temps and not one_temperature:
        title += f", hot end {min(temps):.1f} to {max(temps):.1f} °C"
    caption(fig, title, run=result.run_name, setup=result.setup_name,
            hot_end_c=float(np.mean(temps)) if one_temperature else None,
            hot_end_spread_c=float(np.std(temps)) if one_temperature and len(temps) > 1 else None)
    if not rows:
        ax = fig.add_subplot()
        why = "; ".join(f"{n}: {c.error or c.regime}" for n, c in result.channels.items())
        ax.text(0.5, 0.5, f"no decay identified ({why})", ha="center", va="center", wrap=True)
        ax.set_axis_off()
        return fig
    subfigs = np.atleast_1d(fig.subfigures(n, 1))
    ncols = 4 if any(_backbone(d) for _, d in rows) else 3  # the same columns in every row
    for sub, (name, d) in zip(subfigs, rows):
        _decay_row(sub, result.channels[name], d, channels.get(name), ncols)
    return fig


def pages(result, run=None) -> list:
    """One figure per decay (a PDF page each)."""
    return [identify_report(result, run, rows=[row]) for row in decay_rows(result)] or [identify_report(result, run)]


def _backbone(d) -> dict:
    """The Hilbert backbone of a decay, or {} where FREEVIB did not apply."""
    hilbert = d.methods.get("hilbert")
    backbone = (hilbert.data.get("backbone") or {}) if hilbert and not hilbert.error else {}
    return backbone if backbone.get("amplitude") else {}


def _decay_row(sub, ch, d, channel, ncols: int) -> None:
    backbone = _backbone(d)
    widths = [3.2, 1.6, 1.6, 1.6][:ncols]
    gs = sub.add_gridspec(2, ncols, height_ratios=[3, 1], width_ratios=widths)
    k, unit = display_scale(ch.units)
    seg = f"decay {d.segment}" if d.segment is not None else "decay"
    hot = f", hot end {d.hot_end_c:.1f} °C" if d.hot_end_c is not None else ""
    sub.suptitle(f"{ch.name} {seg}: zeta {pm(d.zeta, d.zeta_stderr)}, f_n {pm(d.fn_hz, d.fn_stderr_hz)} Hz "
                 f"({d.method}){hot}", fontsize="medium", x=0.01, ha="left")
    ax = sub.add_subplot(gs[0, 0])
    res = sub.add_subplot(gs[1, 0], sharex=ax)
    record = _record(channel, d) if channel is not None else None
    _plot_decay(ax, res, d, record, k, unit)
    _plot_log_decrement(sub.add_subplot(gs[:, 1]), d, k, unit)
    _plot_spectrum(sub.add_subplot(gs[:, 2]), d, record, k, unit)
    if backbone:  # left out (blank) where it does not apply; the text output says why
        _plot_backbone(sub.add_subplot(gs[:, 3]), backbone, k, unit)


def _shown_end(d) -> float:
    """Where the decay has sunk into the noise, plus a fifth of the decay shown: the rest of the
    record is flat and would squash the decay into a corner."""
    from ..app.identify import decay_active_end

    end = decay_active_end(d.data)
    if end is None:
        return d.t_end_s
    return min(d.t_end_s, end + 0.2 * (end - d.t_start_s))


def _record(channel, d):
    """(t, x) from a little before the release to where the decay ends in the noise,
    block-averaged to at most MAX_PLOT_POINTS points."""
    fs = float(channel.sample_rate_hz)
    lead = LEAD_PERIODS / d.fd_hz if d.fd_hz else 0.0
    start = max(0, int(math.floor((d.t_start_s - lead - channel.t0_s) * fs)))
    stop = min(len(channel), int(math.ceil((_shown_end(d) - channel.t0_s) * fs)))
    if stop - start < 2:
        return None
    q = max(1, math.ceil((stop - start) / MAX_PLOT_POINTS))
    x = read_block_means(channel, start, stop, q)
    t = channel.t0_s + (start + np.arange(x.size) * q + (q - 1) / 2) / fs
    return t, x


def _no_samples(ax) -> None:
    ax.text(0.5, 0.5, "samples not available", ha="center", transform=ax.transAxes)


def _lsq_model(d):
    """(t0, parameter vector, primary mode) of the least-squares fit, or None."""
    lsq = d.methods.get("least_squares")
    data = lsq.data if lsq and not lsq.error else {}
    keys = ("amplitude", "phase_rad", "sigma_per_s", "omega_rad_s")
    if not data.get("modes") or data.get("t0_s") is None or any(m.get(k) is None for m in data["modes"] for k in keys):
        return None  # a mode the fit could not give finite numbers for (null in the JSON): no curve
    modes = [DampedSinusoid(m["amplitude"], m["phase_rad"], m["sigma_per_s"], m["omega_rad_s"]) for m in data["modes"]]
    target = 2 * math.pi * (d.fd_hz or 0.0)
    primary = min(modes, key=lambda m: abs(m.omega_rad_s - target))
    return data["t0_s"], pack(data.get("offset") or 0.0, modes), primary, data.get("offset") or 0.0


def _plot_decay(ax, res, d, record, k, unit) -> None:
    ax.set_ylabel(f"displacement [{unit}]" if unit == "mm" else f"signal [{unit}]" if unit else "signal")
    res.set_xlabel("time [s]")
    res.set_ylabel(f"residual [{unit}]" if unit else "residual")
    if record is None:
        return _no_samples(ax)
    t, x = record
    ax.plot(t, k * x, ".", ms=1.5, color="0.45", label="data", zorder=1)
    fit = _lsq_model(d)
    ax.axvline(d.t_start_s, color="C2", lw=0.8, ls=":", label="release (fit start)")
    if fit is None:
        ax.text(0.02, 0.04, "no least-squares model (see the text output)", transform=ax.transAxes, fontsize=8)
        res.set_axis_off()
        ax.legend(fontsize=7, loc="upper right")
        return
    t0, p, primary, offset = fit
    inside = (t >= t0) & (t <= d.t_end_s)
    tt = t[inside]
    y = model(tt - t0, p)
    env = primary.amplitude * np.exp(-primary.sigma_per_s * (tt - t0))
    ax.plot(tt, k * y, color="C3", lw=1.0, label="least-squares model", zorder=3)
    ax.plot(tt, k * (offset + env), color="C0", lw=0.9, ls="--", label="envelope A e^(-zeta w_n t)", zorder=2)
    ax.plot(tt, k * (offset - env), color="C0", lw=0.9, ls="--", zorder=2)
    ax.legend(fontsize=7, loc="upper right")
    r = k * (x[inside] - y)
    res.plot(tt, r, ".", ms=1.2, color="0.35")
    res.axhline(0.0, color="C3", lw=0.8)
    if r.size:
        lim = 4 * float(np.nanstd(r)) or 1.0
        res.set_ylim(-lim, lim)


def _plot_log_decrement(ax, d, k, unit) -> None:
    ax.set_title("log decrement", fontsize=9)
    ax.set_xlabel("half cycles since the first peak")
    ax.set_ylabel(f"ln(peak-to-peak height / {unit})" if unit else "ln(peak-to-peak height)")
    ld = d.methods.get("log_decrement")
    pairs = ld.data.get("pairs") if ld and not ld.error else None
    if not pairs or not pairs.get("height"):
        why = ld.error if ld else "not run"
        ax.text(0.5, 0.5, why if why.startswith("not run") else f"not used:\n{why}", ha="center", va="center",
                wrap=True, fontsize=8, transform=ax.transAxes)
        return
    h = np.array(pairs["height"], dtype=float) * k
    used = np.array(pairs["used"], dtype=bool)
    idx = np.arange(h.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.log(h)
    ok = np.isfinite(y)
    delta, se = ld.data.get("decrement"), ld.data.get("decrement_stderr")
    a = (ld.data.get("intercept") or 0.0) + math.log(k) if k > 0 else 0.0
    ax.plot(idx[used & ok], y[used & ok], "o", ms=4, color="C0", label="peaks used", zorder=3)
    ax.plot(idx[~used & ok], y[~used & ok], "x", ms=3, color="0.65", label="skipped (near the noise)", zorder=2)
    ku = idx[used]
    if delta is not None and ku.size:
        kk = np.linspace(ku.min(), ku.max(), 50)
        line = a - delta / 2 * kk
        ax.plot(kk, line, color="C3", lw=1.0, label=f"delta = {pm(delta, se)}")
        if se:  # the slope's 95 % band, pivoting at the centroid of the peaks used
            half = 1.96 * se / 2 * np.abs(kk - ku.mean())
            ax.fill_between(kk, line - half, line + half, color="C3", alpha=0.2, lw=0, label="95 % band of the slope")
    yu = y[used & ok]
    if yu.size:  # the used peaks set the scale; skipped noise peaks beyond are clipped
        span = max(float(yu.max() - yu.min()), 0.5)
        ax.set_ylim(yu.min() - 0.35 * span, yu.max() + 0.15 * span)
        ax.set_xlim(-0.5, ku.max() + max(2.0, 0.3 * (ku.max() - ku.min())) + 0.5)
    ax.legend(fontsize=7, loc="upper right")


def _plot_spectrum(ax, d, record, k, unit) -> None:
    ax.set_title("magnitude spectrum (rectangular window)", fontsize=9)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"|X(f)| [{unit} s]" if unit else "|X(f)| [s]")
    if record is None:
        return _no_samples(ax)
    t, x = record
    keep = t >= d.t_start_s
    t, x = t[keep], x[keep]
    x = x[np.isfinite(x)]
    if x.size < 8:
        return
    dt = float(t[1] - t[0])
    n = 1 << (int(math.ceil(math.log2(x.size))) + 3)
    X = np.abs(np.fft.rfft(x - x.mean(), n)) * dt * k
    f = np.fft.rfftfreq(n, dt)
    top = 4 * (d.fn_hz or f[-1] / 4)
    show = (f > 0) & (f <= top)
    ax.semilogy(f[show], X[show], color="0.3", lw=0.8)
    if d.fd_hz:
        ax.axvline(d.fd_hz, color="C0", lw=0.8, ls=":", label=f"f_d {num(d.fd_hz, 4)} Hz ({d.method})")
    spectrum_peak = None
    for name in ("half_power",):
        hp = d.methods.get(name)
        if hp and not hp.error and hp.data.get("f1_hz"):
            ax.axvspan(hp.data["f1_hz"], hp.data["f2_hz"], color="C1", alpha=0.25,
                       label=f"half power: zeta {pm(hp.zeta, hp.zeta_stderr)}")
            spectrum_peak = hp.data.get("peak_hz")
    if spectrum_peak:
        ax.axvline(spectrum_peak, color="C3", lw=0.8, label=f"half-power peak {num(spectrum_peak, 4)} Hz")
    mp = d.methods.get("matrix_pencil")
    for i, m in enumerate(mp.data.get("modes", []) if mp and not mp.error else []):
        if m.get("fd_hz"):
            ax.axvline(m["fd_hz"], color="C2", lw=0.7, ls="--", label="matrix-pencil modes" if i == 0 else None)
    ax.legend(fontsize=7, loc="upper right")


def _plot_backbone(ax, bb, k, unit) -> None:
    ax.set_title("Hilbert backbone (FREEVIB)", fontsize=9)
    a = np.array(bb["amplitude"], dtype=float) * k
    ax.errorbar(a, bb["fn_hz"], yerr=np.array(bb["fn_stderr_hz"], dtype=float), fmt="o-", ms=3, color="C0")
    ax.set_xlabel(f"amplitude [{unit}]" if unit else "amplitude")
    ax.set_ylabel("natural frequency [Hz]", color="C0")
    ax2 = ax.twinx()
    ax2.errorbar(a, bb["zeta"], yerr=np.array(bb["zeta_stderr"], dtype=float), fmt="s-", ms=3, color="C1")
    ax2.set_ylabel("damping ratio", color="C1")

