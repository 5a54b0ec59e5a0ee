"""Spectral estimates: noise floor, interpolated spectral peak, half-power damping, matrix pencil.

* ``noise_std``: white-noise level from the median of a Hann-windowed periodogram over the upper
  part of the band, where a smooth signal leaves nothing (a periodogram bin of white noise is
  exponentially distributed, so median = ln 2 x mean).
* ``spectral_peak``: the rectangular-window DFT peak refined between bins with Candan's
  bias-corrected form of Jacobsen's three-sample estimator, delta = tan(pi/N)/(pi/N) *
  Re[(X[k-1] - X[k+1]) / (2 X[k] - X[k-1] - X[k+1])] (Candan, "Analysis and further improvement
  of fine resolution frequency estimation method from three DFT samples", IEEE Signal Processing
  Letters 20(9), 913-916, 2013; Jacobsen & Kootsookos, IEEE Signal Processing Magazine 24(3),
  2007). A free decay is its own taper: a window that goes to zero at the start would throw
  away the samples with the best signal-to-noise ratio, so the window is rectangular.
* ``half_power``: zeta = (f2 - f1) / (2 f_n) from the half-power points of the zero-padded
  magnitude spectrum (Ewins, *Modal Testing*, 2nd ed., 2000, section 4.3); a decay's spectrum
  is a Lorentzian of half-width sigma, so sigma = pi (f2 - f1). Biased for large zeta (the
  negative-frequency image) and for records cut before the decay has ended.
* ``matrix_pencil``: the modes of a sum of damped exponentials from the shift invariance of a
  Hankel matrix of the samples (Hua & Sarkar, "Matrix pencil method for estimating parameters
  of exponentially damped/undamped sinusoids in noise", IEEE Trans. ASSP 38(5), 814-824, 1990),
  which separates piston and displacer modes that overlap in the spectrum.

Standard errors of the peak and the half-power points are first-order propagation of white
noise through the DFT (each DFT value is linear in the samples). The matrix pencil's are the
Cramer-Rao bound at its estimate (it is close to efficient at high SNR; Hua & Sarkar 1990).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fpse_lab.analysis.crb import cramer_rao_bound
from fpse_lab.analysis.decay import DampedSinusoid
from fpse_lab.analysis.dsp import analytic_signal  # noqa: F401  (re-exported: spectrum.analytic_signal)
from fpse_lab.analysis.dsp import median, robust_std
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable

LOUD = 5.0  # a decay's loud part: above this many robust noise std


def noise_std(x: np.ndarray, signal_hz: float = 0.0, sample_rate_hz: float = 1.0) -> float:
    """White-noise standard deviation of ``x`` from the periodogram above max(fs/4, 3 signal_hz)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 16:
        raise NotIdentifiable(f"{n} samples are too few to estimate the noise")
    w = np.hanning(n)
    P = np.abs(np.fft.rfft((x - x.mean()) * w)) ** 2 / np.sum(w**2)
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    band = (f >= max(sample_rate_hz / 4, 3 * signal_hz)) & (f < 0.49 * sample_rate_hz)
    if band.sum() < 8:
        band = (f >= 1.5 * signal_hz) & (f < 0.49 * sample_rate_hz)
    if band.sum() < 4:
        raise NotIdentifiable("no band above the signal to measure the noise in")
    return float(math.sqrt(median(P[band]) / math.log(2)))


def noise_std_rel_error(n: int) -> float:
    """Relative standard error of ``noise_std`` on n white-noise samples: 1.8 / sqrt(n),
    measured by Monte Carlo (2000 records each of 1502 and 6000 samples: 4.7 % and 2.4 %)."""
    return 1.8 / math.sqrt(n)


@dataclass(frozen=True)
class Peak:
    freq_hz: float
    stderr_hz: float
    resolution_hz: float  # one DFT bin of the record


def loud_part(x: np.ndarray, shortest: int) -> np.ndarray:
    """x up to its last sample more than LOUD x the noise's robust std in its last quarter, at
    least ``shortest`` samples: a heavily damped decay is above the noise for a period or two
    of a record of seconds, and over the whole record its broad spectral peak is barely above
    the noise's. The quarter's strongest sinusoid (at its periodogram peak) is no noise: a
    limit cycle that follows the decay keeps the whole record loud."""
    tail = x[-max(4, x.size // 4):]
    pad = 8 * tail.size  # the peak to an eighth of a bin: the sinusoid is removed, not leaked
    k = int(np.argmax(np.abs(np.fft.rfft(tail - tail.mean(), pad))[1:])) + 1
    u = 2 * math.pi * k * np.arange(tail.size) / pad
    C = np.column_stack([np.ones(tail.size), np.cos(u), np.sin(u)])
    rest = tail - C @ np.linalg.lstsq(C, tail, rcond=None)[0]
    scale = robust_std(rest)
    loud = np.flatnonzero(np.abs(x) > LOUD * scale)
    end = int(loud[-1]) + 1 if loud.size else x.size
    return x[:max(end, shortest)]


def spectral_peak(x: np.ndarray, sample_rate_hz: float, noise: float, min_hz: float = 0.0,
                  max_hz: float | None = None, *, stderr: bool = True) -> Peak:
    """Frequency of the strongest spectral line in [min_hz, max_hz] (Candan 2013), with its
    stderr (NaN with ``stderr`` False: not computed)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    X = np.fft.rfft(x - x.mean())
    k0 = max(1, int(math.ceil(min_hz * n / sample_rate_hz)))
    k1 = X.size - 1 if max_hz is None else min(X.size - 1, int(max_hz * n / sample_rate_hz) + 1)
    if k1 <= k0 + 1:
        raise NotIdentifiable("record too short for a spectral peak")
    k = k0 + int(np.argmax(np.abs(X[k0:k1])))
    corr = math.tan(math.pi / n) / (math.pi / n)
    A, B, C = X[k - 1], X[k], X[k + 1]
    if not abs(B) > 0:
        raise NotIdentifiable("no spectral peak: the record is constant")
    D = 2 * B - A - C
    with np.errstate(over="ignore", invalid="ignore"):
        r = complex((A - C) / D) if D != 0 else 0j
    # within half a bin of the strongest one (where a sinusoid's peak is); a noise "peak" whose
    # neighbours nearly cancel D would be put anywhere, past the Nyquist frequency even
    delta = min(0.5, max(-0.5, corr * r.real)) if math.isfinite(r.real) else 0.0
    df = sample_rate_hz / n
    if not stderr:
        return Peak(freq_hz=(k + delta) * df, stderr_hz=math.nan, resolution_hz=df)
    # d delta / d x_n = corr * Re(sum_j dr/dX_j exp(-2 pi i j n / N)); the mean removal does not
    # change bins j >= 1, and bin 0 enters only for k = 1.
    grads = np.array([(2 * B - 2 * C), -2 * (A - C), (2 * A - 2 * B)]) / D**2
    nn = np.arange(n)
    g = sum(gj * np.exp(-2j * np.pi * (k - 1 + j) * nn / n) for j, gj in enumerate(grads))
    if k == 1:
        g = g - g.mean()
    var = noise**2 * corr**2 * float(np.sum(g.real**2))
    df = sample_rate_hz / n
    return Peak(freq_hz=(k + delta) * df, stderr_hz=math.sqrt(var) * df, resolution_hz=df)


@dataclass(frozen=True)
class HalfPower:
    mode: ModeEstimate
    f1_hz: float
    f2_hz: float
    peak_hz: float


def half_power(x: np.ndarray, sample_rate_hz: float, noise: float, pad: int = 16) -> HalfPower:
    """Damping from the half-power bandwidth of the strongest peak of the zero-padded spectrum.

    With g(f) = |X(f)|^2: the peak fp solves g'(fp) = 0 and the half-power points g(f_i) =
    g(fp)/2, so to first order dfp = -dg'(fp)/g''(fp) and df_i = (dg(fp)/2 - dg(f_i))/g'(f_i),
    where dg and dg' are linear in the noise samples.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    xm = x - x.mean()
    m = pad * (1 << int(math.ceil(math.log2(n))))
    P = np.abs(np.fft.rfft(xm, m)) ** 2
    f = np.fft.rfftfreq(m, 1.0 / sample_rate_hz)
    kp = int(np.argmax(P[1:-1])) + 1
    level = P[kp] / 2
    below = np.flatnonzero(P[:kp] < level)
    above = np.flatnonzero(P[kp:] < level)
    if below.size == 0 or above.size == 0:
        raise NotIdentifiable("the peak has no half-power point on one side")
    f1 = _crossing(f, P, below[-1], level)
    f2 = _crossing(f, P, kp + above[0] - 1, level)
    step = f[1] - f[0]
    curvature = (P[kp - 1] - 2 * P[kp] + P[kp + 1]) / step**2
    fp = f[kp] - step * (P[kp + 1] - P[kp - 1]) / (2 * step**2 * curvature)
    t = np.arange(n) / sample_rate_hz

    def linear_parts(fx):
        """g, dg/dx_n, g' and dg'/dx_n at frequency fx (derivatives of the mean-removed record)."""
        e = np.exp(-2j * np.pi * fx * t)
        de = -2j * np.pi * t * e
        X, dX = np.sum(xm * e), np.sum(xm * de)
        dg = 2 * np.real(np.conj(X) * e)
        dg1 = 2 * np.real(np.conj(e) * dX + np.conj(X) * de)
        return dg - dg.mean(), 2 * np.real(np.conj(X) * dX), dg1 - dg1.mean()

    dg_p, _, dg1_p = linear_parts(fp)
    dg_1, slope_1, _ = linear_parts(f1)
    dg_2, slope_2, _ = linear_parts(f2)
    d_fp = -dg1_p / curvature
    d_f1 = (dg_p / 2 - dg_1) / slope_1
    d_f2 = (dg_p / 2 - dg_2) / slope_2
    G = np.stack([math.pi * (d_f2 - d_f1), 2 * math.pi * d_fp])
    cov = noise**2 * G @ G.T
    return HalfPower(ModeEstimate.from_sigma_omega(math.pi * (f2 - f1), 2 * math.pi * fp, cov), f1, f2, fp)


def _crossing(f: np.ndarray, P: np.ndarray, i: int, level: float) -> float:
    return float(f[i] + (level - P[i]) / (P[i + 1] - P[i]) * (f[i + 1] - f[i]))


@dataclass(frozen=True)
class PencilMode:
    mode: ModeEstimate  # stderr fields are the Cramer-Rao bound at this estimate
    amplitude: float
    phase_rad: float


@dataclass(frozen=True)
class Pencil:
    modes: tuple[PencilMode, ...]  # largest amplitude first (identify puts its main mode first)
    offset: float
    order: int  # number of exponentials kept (two per mode, one per real pole)
    decimation: int


def matrix_pencil(x: np.ndarray, sample_rate_hz: float, noise: float, fd_hint_hz: float,
                  *, max_modes: int = 3, max_samples: int = 400, order: int | None = None) -> Pencil:
    """Damped modes and offset of ``x`` by the matrix pencil method.

    The record is shortened by block averaging (which maps every exponential exp(s t) onto
    another one with the same s, so frequencies and damping are unchanged) to at most
    ``max_samples`` samples, keeping at least 8 samples per period of ``fd_hint_hz``; beyond
    that, the first ``max_samples`` are used. The order is the number of singular values of the
    Hankel matrix above the largest one noise alone would give, sigma (sqrt(rows) + sqrt(cols)),
    unless ``order`` is given (e.g. 3 for the strongest mode and the offset, significant or not).
    """
    x = np.asarray(x, dtype=float)
    per_period = sample_rate_hz / fd_hint_hz
    q = max(1, min(int(math.ceil(x.size / max_samples)), int(per_period // 8)))
    n = (x.size // q) * q
    y = x[:n].reshape(-1, q).mean(axis=1)[:max_samples]
    fs = sample_rate_hz / q
    sig = noise / math.sqrt(q)
    N = y.size
    L = N // 3
    if L < 2 * max_modes + 2:
        raise NotIdentifiable(f"{N} samples are too few for the matrix pencil")
    Y = np.lib.stride_tricks.sliding_window_view(y, L + 1)  # (N-L) x (L+1) Hankel matrix
    # right singular vectors and singular values of Y from the eigenvectors of Y^T Y: only the
    # largest 2 max_modes + 2 are needed
    top = min(L + 1, 2 * max_modes + 2)
    eigval, eigvec = np.linalg.eigh(Y.T @ Y)
    eigval, eigvec = eigval[L + 1 - top:], eigvec[:, L + 1 - top:]
    s = np.sqrt(np.clip(eigval[::-1], 0, None))
    threshold = 1.5 * sig * (math.sqrt(N - L) + math.sqrt(L + 1))
    if order is None:
        order = int(np.clip(np.sum(s > threshold), 1, 2 * max_modes + 1))
    V = eigvec[:, ::-1][:, :order]
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
    # drop vanishing poles and ones growing by more than 1e6 over the record (noise, not a decay)
    z = z[(np.abs(z) > 1e-6) & (N * np.log(np.abs(z) + 1e-300) < math.log(1e6))]
    # complex amplitudes of all poles by least squares
    k = np.arange(N)
    Z = z[None, :] ** k[:, None]
    h, *_ = np.linalg.lstsq(Z, y.astype(complex), rcond=None)
    slow = (np.abs(z.imag) < 1e-9) & (np.abs(z - 1) < 0.25 * 2 * math.pi * q / per_period)
    offset = float(np.sum(h[slow].real))
    modes = []
    for zi, hi in zip(z, h):
        if zi.imag <= 1e-9:  # real poles (offset, drift) and the lower conjugate
            continue
        s_i = complex(np.log(zi)) * fs
        sigma, omega = -s_i.real, s_i.imag
        # amplitude and phase at t=0 of the original record (half a block in, for q > 1)
        t_shift = (q - 1) / (2 * sample_rate_hz)
        amp = 2 * abs(hi) * math.exp(sigma * t_shift)
        phase = -(math.atan2(hi.imag, hi.real) - omega * t_shift)
        modes.append((amp, phase, sigma, omega))
    if not modes:
        raise NotIdentifiable("no oscillating mode above the noise")
    modes.sort(key=lambda m: -m[0])
    modes = modes[:max_modes]
    comps = [DampedSinusoid(a, ph, s_, w) for a, ph, s_, w in modes]
    bounds = cramer_rao_bound(np.arange(n) / sample_rate_hz, offset, comps, noise)
    return Pencil(
        modes=tuple(PencilMode(b, c.amplitude, c.phase_rad) for b, c in zip(bounds, comps)),
        offset=offset,
        order=order,
        decimation=q,
    )
