"""The identification report figure: one row per channel.

Panels: the best-determined decay with the least-squares model; ln(peak-to-peak height) against
time with the log-decrement regression; the magnitude spectrum with the interpolated peak and
the half-power points; the Hilbert backbone (natural frequency and damping ratio against
amplitude). Matplotlib is imported here only (Agg canvas, no pyplot state).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from fpse_lab.analysis.decay import DampedSinusoid, model, pack
from fpse_lab.analysis.segment import read_block_means
from fpse_lab.analysis.channel import Channel

MAX_PLOT_POINTS = 20000


def plot_report(result: dict, channels: Mapping[str, Channel], path) -> None:
    """Write the report of an ``identify`` result for ``channels`` to ``path`` (format from its suffix)."""
    from matplotlib.figure import Figure

    names = list(result["channels"])
    fig = Figure(figsize=(16, 3.6 * max(1, len(names))), layout="constrained")
    axes = np.atleast_2d(fig.subplots(max(1, len(names)), 4, squeeze=False))
    fig.suptitle(f"fpse-lab identify: {result.get('source', '')}")
    for row, name in zip(axes, names):
        ch_result = result["channels"][name]
        d = _segment_decay(ch_result)
        record = _decay_record(ch_result, d, channels[name])
        _plot_decay(row[0], name, ch_result, d, record)
        _plot_log_peaks(row[1], d)
        _plot_spectrum(row[2], ch_result, d, record)
        _plot_backbone(row[3], ch_result["units"], d)
    fig.savefig(path)


def _segment_decay(ch_result: dict) -> dict | None:
    """The decay whose details are drawn: that of the segment the channel's decay comes from
    (a combined decay keeps only the combined numbers)."""
    d = ch_result.get("decay")
    if not d:
        return None
    return ch_result["segments"][d["segment"]]["decay"]


def _decay_record(ch_result: dict, d: dict | None, ch: Channel):
    """(t, x) of the decay as analysed, or of the longest segment; None without segments."""
    if d:
        start_s, duration = d["start_s"], d["duration_s"]
    elif ch_result.get("segments"):
        seg = max(ch_result["segments"], key=lambda r: r["stop_s"] - r["start_s"])
        start_s, duration = seg["start_s"], seg["stop_s"] - seg["start_s"]
    else:
        return None
    fs = ch.sample_rate_hz
    start = max(0, int(round((start_s - ch.t0_s) * fs)))
    stop = min(len(ch), start + int(round(duration * fs)))
    q = max(1, math.ceil((stop - start) / MAX_PLOT_POINTS))
    x = read_block_means(ch, start, stop, q)
    t = ch.t0_s + (start + np.arange(x.size) * q + (q - 1) / 2) / fs
    return t, x


def _plot_decay(ax, name, ch_result, d, record):
    title = f"{name} [{ch_result['units']}]: {ch_result['regime']}"
    c = ch_result.get("decay")
    if c:
        title += f"\nzeta {c['zeta']:.4g} ± {c['zeta_stderr']:.2g}, fn {c['fn_hz']:.4g} Hz ({c['method']})"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ch_result["units"])
    if record is None:
        ax.text(0.5, 0.5, "no oscillation", ha="center", transform=ax.transAxes)
        return
    t, x = record
    ax.plot(t, x, ".", ms=1.5, color="0.4", label="data")
    lsq = d["methods"]["least_squares"] if d else {}
    if lsq.get("modes") and lsq.get("t0_s") is not None:
        modes = [DampedSinusoid(m["amplitude"], m["phase_rad"], m["sigma_per_s"], m["omega_rad_s"])
                 for m in lsq["modes"]]
        ax.plot(t, model(t - lsq["t0_s"], pack(lsq["offset"], modes)), color="C3", lw=1, label="least squares")
    ax.legend(fontsize=7, loc="upper right")


def _plot_log_peaks(ax, d):
    ax.set_title("log decrement: ln(peak-to-peak)", fontsize=9)
    ax.set_xlabel("half cycle")
    ld = d["methods"]["log_decrement"] if d else {}
    pairs = ld.get("pairs")
    if not pairs:
        ax.text(0.5, 0.5, ld.get("error", "n/a"), ha="center", wrap=True, fontsize=8, transform=ax.transAxes)
        return
    h = np.array(pairs["height"], dtype=float)
    used = np.array(pairs["used"], dtype=bool)
    k = np.arange(h.size)
    ax.plot(k[~used], np.log(h[~used]), "x", color="0.6", label="skipped")
    ax.plot(k[used], np.log(h[used]), "o", ms=3, color="C0", label="used")
    k = k[used]
    ax.plot(k, ld["intercept"] - ld["decrement"] / 2 * k, color="C3", lw=1,
            label=f"delta {ld['decrement']:.4g} ± {ld['decrement_stderr']:.2g}")
    ax.legend(fontsize=7)


def _plot_spectrum(ax, ch_result, d, record):
    ax.set_title("spectrum (rectangular window)", fontsize=9)
    ax.set_xlabel("frequency [Hz]")
    s = ch_result.get("spectrum")
    if record is None or not s:
        ax.text(0.5, 0.5, "n/a", ha="center", transform=ax.transAxes)
        return
    t, x = record
    fs = 1.0 / (t[1] - t[0]) if t.size > 1 else 1.0
    n = 1 << int(math.ceil(math.log2(x.size))) + 3
    X = np.abs(np.fft.rfft(x - x.mean(), n))
    f = np.fft.rfftfreq(n, 1 / fs)
    peak = s["peak_hz"]
    keep = (f > 0) & (f <= 4 * peak) if peak else f > 0
    ax.semilogy(f[keep], X[keep], color="0.3", lw=0.8)
    if peak:
        ax.axvline(peak, color="C3", lw=0.8, label=f"peak {peak:.4g} Hz")
    hp = (d or {}).get("methods", {}).get("half_power", {})
    if hp.get("f1_hz"):
        ax.axvspan(hp["f1_hz"], hp["f2_hz"], color="C1", alpha=0.2, label=f"half power, zeta {hp['zeta']:.3g}")
    for m in s.get("modes", []):
        if m.get("fd_hz"):
            ax.axvline(m["fd_hz"], color="C2", lw=0.6, ls="--")
    ax.legend(fontsize=7)


def _plot_backbone(ax, units, d):
    ax.set_title("Hilbert backbone (FREEVIB)", fontsize=9)
    ax.set_xlabel(f"amplitude [{units}]")
    hb = d["methods"]["hilbert"] if d else {}
    bb = hb.get("backbone")
    if not bb or not bb["amplitude"]:
        why = hb.get("error", "no amplitude bin holds a full period")
        ax.text(0.5, 0.5, why, ha="center", wrap=True, fontsize=8, transform=ax.transAxes)
        return
    a = np.array(bb["amplitude"], dtype=float)
    ax.errorbar(a, bb["fn_hz"], yerr=np.array(bb["fn_stderr_hz"], dtype=float), fmt="o-", ms=3, color="C0")
    ax.set_ylabel("natural frequency [Hz]", color="C0")
    ax.set_xscale("log")
    ax2 = ax.twinx()
    ax2.errorbar(a, bb["zeta"], yerr=np.array(bb["zeta_stderr"], dtype=float), fmt="s-", ms=3, color="C1")
    ax2.set_ylabel("damping ratio", color="C1")
