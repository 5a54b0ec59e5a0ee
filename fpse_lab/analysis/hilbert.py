"""Hilbert-transform free-vibration analysis: damping and frequency as functions of amplitude.

FREEVIB (Feldman, "Non-linear system vibration analysis using Hilbert transform - I. Free
vibration analysis method 'FREEVIB'", Mechanical Systems and Signal Processing 8(2), 119-127,
1994): from the analytic signal A(t) exp(i phi(t)) of a free decay, with omega = phi',

    omega_0^2 = omega^2 - A''/A + 2 (A'/A)^2 + (A'/A)(omega'/omega)     (natural frequency)
    h_0       = -A'/A - omega' / (2 omega)                               (damping, 1/s)

so zeta = h_0 / omega_0 at each instant. Plotted against A these are the backbone (frequency)
and damping curves of a nonlinear spring or damper; for a linear system both are flat. The
derivatives are Savitzky-Golay derivatives over one period of ln A and phi; two periods at each
end of the record are dropped (end effects of the transform and of the filter), and so is
where the envelope is small against the transform's tail from the abrupt start of the record:
it needs at least six periods and light damping (zeta below about 0.2).
The single (linear) estimate is the weighted regression of ln A and phi on t over the usable
part: slopes -sigma and omega_d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fpse_lab.analysis.dsp import analytic_signal, savgol, zero_phase_lowpass
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable


@dataclass(frozen=True)
class Backbone:
    """``mode``: linear estimate; the arrays are the backbone binned by envelope amplitude."""

    mode: ModeEstimate
    amplitude: np.ndarray
    fn_hz: np.ndarray
    fn_stderr_hz: np.ndarray
    zeta: np.ndarray
    zeta_stderr: np.ndarray
    usable_s: float  # duration of the record used


def freevib(x: np.ndarray, sample_rate_hz: float, noise: float, fd_hint_hz: float,
            *, n_bins: int = 8, min_snr: float = 10.0) -> Backbone:
    """FREEVIB on a single-mode, offset-free decay ``x`` (subtract offset and other modes first).

    ``noise`` is the white-noise std of ``x``; the record is low-passed at 3 ``fd_hint_hz``
    (zero phase) and used where the envelope exceeds ``min_snr`` times the remaining noise.
    """
    fs = float(sample_rate_hz)
    x = np.asarray(x, dtype=float)
    period = int(round(fs / fd_hint_hz))
    cutoff = 3.0 * fd_hint_hz
    if cutoff < 0.45 * fs and x.size > 4 * period:
        x = zero_phase_lowpass(x, cutoff, fs, order=4, pad=period)
        band = 2 * cutoff / fs
    else:
        band = 1.0
    z = analytic_signal(x)
    window = period | 1  # odd, about one period
    if x.size < 6 * window or window < 5:
        raise NotIdentifiable(f"{x.size} samples are too few for the Hilbert analysis (need 6 periods)")
    ln_a = np.log(np.abs(z))
    phi = np.unwrap(np.angle(z))
    d = 1.0 / fs
    da = savgol(ln_a, window, 3, deriv=1, delta=d)
    dda = savgol(ln_a, window, 3, deriv=2, delta=d)
    w = savgol(phi, window, 3, deriv=1, delta=d)
    dw = savgol(phi, window, 3, deriv=2, delta=d)
    amp = np.exp(savgol(ln_a, window, 3))
    band_noise = noise * math.sqrt(band)
    usable = np.zeros(x.size, dtype=bool)
    usable[2 * period:-2 * period] = True
    usable &= amp > min_snr * band_noise
    # the record starts abruptly at amplitude A0, and the envelope of its analytic signal keeps
    # an error of about A0 / (8 omega t) from that start (measured: 0.10-0.13 A0 / (omega t) at
    # 1-8 periods); it is used only where that stays below an eighth of the envelope, which is
    # what limits FREEVIB to light damping (zeta below about 0.2)
    t_from_start = np.arange(1, x.size + 1) / fs
    a0 = amp[:period].max()
    usable &= amp > a0 / (2 * math.pi * fd_hint_hz * t_from_start)
    # keep the leading run: after the envelope first reaches the floor the rest is noise
    if usable.any():
        first = int(np.argmax(usable))
        rest = usable[first:]
        end = first + (int(np.argmin(rest)) if not rest.all() else rest.size)
        usable[:] = False
        usable[first:end] = True
    n = int(usable.sum())
    if n < 2 * period:
        raise NotIdentifiable(f"only {n / fs:.3g} s of the envelope above {min_snr:g} x noise (need 2 periods)")
    # samples within one filter/smoothing correlation length are not independent
    corr = max(1.0, min(window, 1.0 / band))
    a_dot = da[usable]
    a_ddot = dda[usable] + a_dot**2
    om, om_dot = w[usable], dw[usable]
    w0 = np.sqrt(np.clip(om**2 - a_ddot + 2 * a_dot**2 + a_dot * om_dot / om, 0, None))
    h0 = -a_dot - om_dot / (2 * om)
    t = np.arange(x.size)[usable] / fs
    weights = amp[usable] ** 2
    sigma, var_sigma = _weighted_slope(t, ln_a[usable], weights, corr)
    omega, var_omega = _weighted_slope(t, phi[usable], weights, corr)
    mode = ModeEstimate.from_sigma_omega(-sigma, omega, np.diag([var_sigma, var_omega]))
    a_used = amp[usable]
    edges = np.geomspace(a_used.min(), a_used.max(), n_bins + 1)
    which = np.clip(np.searchsorted(edges, a_used, side="right") - 1, 0, n_bins - 1)
    rows = []
    for b in range(n_bins):
        sel = (which == b) & (w0 > 0)
        m = int(sel.sum())
        if m < window:
            continue
        n_eff = max(1.0, m / corr)
        fn_b = w0[sel] / (2 * math.pi)
        zeta_b = h0[sel] / w0[sel]
        rows.append((math.sqrt(edges[b] * edges[b + 1]), fn_b.mean(), fn_b.std() / math.sqrt(n_eff),
                     zeta_b.mean(), zeta_b.std() / math.sqrt(n_eff)))
    cols = np.array(rows, dtype=float).reshape(-1, 5).T
    return Backbone(mode, cols[0], cols[1], cols[2], cols[3], cols[4], usable_s=n / fs)


def _weighted_slope(t: np.ndarray, y: np.ndarray, w: np.ndarray, corr: float) -> tuple[float, float]:
    """Slope of a weighted line fit and its variance from the residual scatter, with the sample
    count reduced by the correlation length ``corr`` (samples)."""
    W = w / w.sum()
    tm = np.sum(W * t)
    ym = np.sum(W * y)
    stt = np.sum(W * (t - tm) ** 2)
    slope = np.sum(W * (t - tm) * (y - ym)) / stt
    r = y - ym - slope * (t - tm)
    n_eff = max(3.0, t.size / corr)
    var = np.sum(W * r**2) / stt / (n_eff - 2)
    return float(slope), float(var)
