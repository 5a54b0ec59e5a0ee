"""Small signal-processing and statistics helpers of identification, on numpy alone.

Why not scipy: ``fpse-lab identify`` of a short run spends most of its time importing
(measured on the 2-core machine, best of 5: numpy + h5py 0.13 s; + scipy.signal 1.35 s, since
it imports scipy.stats; + scipy.optimize 0.59 s; + scipy.special or scipy.linalg 0.37 s). What
identification needs from them is small and is here, each checked against scipy in the tests:

* ``chi2_sf``, ``chi2_logsf``, ``chi2_isf``: the chi-square survival function, its logarithm (regularised upper incomplete
  gamma Q(k/2, x/2), series and Lentz continued fraction; Press et al., *Numerical Recipes*,
  3rd ed., 6.2) and its inverse (bisection);
* ``savgol_coefficients`` / ``savgol``: Savitzky-Golay smoothing and derivatives (the local
  polynomial least-squares fit; the first and last half windows from the polynomial fitted to
  the first and last window, like scipy's ``mode="interp"``);
* ``zero_phase_lowpass``: the magnitude response |H|^2 of a Butterworth low-pass of order n
  (what a forward-backward filter gives) applied in the frequency domain;
* ``analytic_signal``: x + i H[x] by FFT, zero-padded so that the ends do not wrap;
* ``peaks``: local maxima (the middle of a flat top) at least ``distance`` samples apart,
  higher ones first (scipy.signal.find_peaks with ``distance``);
* ``runs``: [start, stop) of the runs of True in a mask; ``window_max``: a running maximum;
* ``median``: numpy's median of a 1-D array, faster; ``detrended``: x less its least-squares line;
* ``nelder_mead``: the downhill simplex minimiser (scipy.optimize's ``Nelder-Mead``, its
  coefficients, first simplex and stopping rule).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


# --------------------------------------------------------------------------- statistics

def chi2_sf(x: float, dof: float) -> float:
    """P(X > x) for X chi-square with ``dof`` degrees of freedom."""
    if not (x > 0):
        return 1.0
    if dof <= 0:
        return 0.0
    return gammaincc(dof / 2.0, x / 2.0)


def chi2_logsf(x: float, dof: float) -> float:
    """ln P(X > x) for X chi-square with ``dof`` degrees of freedom, without underflow."""
    if not (x > 0):
        return 0.0
    a, h = dof / 2.0, x / 2.0
    if h < a + 1.0:
        return math.log(max(gammaincc(a, h), 1e-300))
    return -h + a * math.log(h) - math.lgamma(a) + math.log(_gamma_fraction(a, h))


def chi2_isf(p: float, dof: float) -> float:
    """The x with chi2_sf(x, dof) = p (bisection on the monotone survival function; exact for
    two degrees of freedom, where the survival function is exp(-x/2); p to 3 significant
    digits, cached)."""
    if dof == 2:
        return -2.0 * math.log(p)
    return _chi2_isf(float(f"{p:.3g}"), float(dof))


@lru_cache(maxsize=1024)
def _chi2_isf(p: float, dof: float) -> float:
    lo, hi = 0.0, max(10.0, 4.0 * dof)
    while chi2_sf(hi, dof) > p:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_sf(mid, dof) > p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-10 * hi:
            break
    return 0.5 * (lo + hi)


def gammaincc(a: float, x: float) -> float:
    """Regularised upper incomplete gamma function Q(a, x) = Gamma(a, x) / Gamma(a)."""
    if x <= 0:
        return 1.0
    if not math.isfinite(x):
        return 0.0
    log_front = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1.0:  # series for P(a, x)
        term = total = 1.0 / a
        ap = a
        for _ in range(10_000):
            ap += 1.0
            term *= x / ap
            total += term
            if abs(term) < abs(total) * 1e-16:
                break
        return max(0.0, 1.0 - total * math.exp(log_front))
    return min(1.0, math.exp(log_front) * _gamma_fraction(a, x))


def _gamma_fraction(a: float, x: float) -> float:
    """The continued fraction of Q(a, x) = exp(-x) x^a / Gamma(a) * fraction, x >= a + 1
    (modified Lentz)."""
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-16:
            break
    return h


def median(x: np.ndarray, axis: int | None = None):
    """``np.median`` of the float array ``x``, the same value, from one partition (numpy's
    median partitions at three places and checks for masked arrays, which takes several times
    as long: it is run on every block of the envelope and on every decay's record). ``axis``
    None: of the 1-D ``x``, a float; an axis: the medians along it, an array (NaN where a NaN
    is among the values, as numpy's)."""
    if axis is None:
        n = x.size
        if n == 0 or np.isnan(x).any():
            return math.nan
        k = n // 2
        p = np.partition(x, k)
        return float(p[k]) if n % 2 else float((p[:k].max() + p[k]) / 2)
    n = x.shape[axis]
    k = n // 2
    p = np.moveaxis(np.partition(x, k, axis=axis), axis, -1)
    m = p[..., k] if n % 2 else (p[..., :k].max(axis=-1) + p[..., k]) / 2
    return np.where(np.isnan(x).any(axis=axis), math.nan, m)


def robust_std(x: np.ndarray) -> float:
    """The standard deviation of Gaussian ``x`` from its median absolute deviation (1.4826 MAD):
    blind to the few samples of a decay or a spike among noise."""
    return 1.4826 * median(np.abs(x - median(x)))


def detrended(x: np.ndarray) -> np.ndarray:
    """x (evenly spaced samples) less its least-squares straight line."""
    u = np.arange(x.size) - (x.size - 1) / 2
    return x - x.mean() - u * (float(u @ x) / float(u @ u))


# --------------------------------------------------------------------------- filters

def savgol_coefficients(window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Weights c with (filtered)[n] = sum_k c[k] x[n - m + k], m = window // 2 (window odd)."""
    m = window // 2
    u = np.arange(-m, m + 1, dtype=float)
    A = np.vander(u, order + 1, increasing=True)
    return np.linalg.pinv(A)[deriv] * math.factorial(deriv) / delta**deriv


def savgol(x: np.ndarray, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Savitzky-Golay filter of ``x`` (odd ``window`` samples, polynomial ``order``), its
    ``deriv``-th derivative for sample spacing ``delta``."""
    x = np.asarray(x, dtype=float)
    m = window // 2
    c = savgol_coefficients(window, order, deriv, delta)
    out = np.convolve(x, c[::-1], mode="same")
    if x.size >= window:  # the ends from the polynomial of the first and last window
        u = np.arange(window, dtype=float) - m
        A = np.vander(u, order + 1, increasing=True)
        for sl, pos in ((slice(0, window), np.arange(0, m) - m), (slice(-window, None), np.arange(1, m + 1))):
            coef = np.linalg.lstsq(A, x[sl], rcond=None)[0]
            poly = np.polynomial.Polynomial(coef).deriv(deriv) if deriv else np.polynomial.Polynomial(coef)
            vals = poly(pos) / delta**deriv
            if sl.start == 0:
                out[:m] = vals
            else:
                out[-m:] = vals
    return out


def fast_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (a length numpy's FFT is fast at)."""
    best = 1 << max(0, int(math.ceil(math.log2(max(n, 1)))))
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            v = p35
            while v < n:
                v *= 2
            best = min(best, v)
            p35 *= 3
        p5 *= 5
    return best


def zero_phase_lowpass(x: np.ndarray, cutoff_hz: float, sample_rate_hz: float, order: int = 4,
                       pad: int = 0) -> np.ndarray:
    """``x`` low-passed by |H(f)|^2 = 1 / (1 + (f / cutoff)^(2 order)) (a Butterworth of
    ``order`` applied forwards and backwards), in the frequency domain; the ends are extended
    by ``pad`` samples of odd reflection before zero padding."""
    x = np.asarray(x, dtype=float)
    pad = int(min(pad, x.size - 1))
    if pad > 0:
        x = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]])
    n = fast_length(2 * x.size)
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    X = np.fft.rfft(x, n) / (1.0 + (f / cutoff_hz) ** (2 * order))
    y = np.fft.irfft(X, n)[: x.size]
    return y[pad: y.size - pad] if pad > 0 else y


def analytic_signal(x: np.ndarray) -> np.ndarray:
    """x + i H[x] by FFT, zero-padded to at least twice the length so that the transform's
    periodic wrap-around does not fold one end of the record onto the other."""
    x = np.asarray(x, dtype=float)
    n = fast_length(2 * x.size)
    X = np.fft.rfft(x, n)
    Z = np.zeros(n, dtype=complex)
    half = n // 2
    Z[0] = X[0]
    Z[1:half] = 2 * X[1:half]
    Z[half] = X[half]  # n is even
    return np.fft.ifft(Z)[: x.size]


# --------------------------------------------------------------------------- peaks and runs

def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``x`` (the middle of a flat top; not the end samples)."""
    x = np.asarray(x, dtype=float)
    if x.size < 3:
        return np.empty(0, dtype=int)
    change = np.concatenate([[True], x[1:] != x[:-1]])
    starts = np.flatnonzero(change)
    v = x[starts]
    stops = np.append(starts[1:], x.size) - 1
    k = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] > v[2:])) + 1
    return (starts[k] + stops[k]) // 2


def peaks(x: np.ndarray, distance: int = 1) -> np.ndarray:
    """Local maxima of ``x`` at least ``distance`` samples apart (a higher one wins), sorted."""
    idx = local_maxima(x)
    if distance <= 1 or idx.size < 2:
        return idx
    # each maximum's neighbours closer than ``distance`` ([lo, hi) in idx) found at once; the
    # loop, highest first, on Python lists (one small step per maximum)
    los = np.searchsorted(idx, idx - distance, side="right").tolist()
    his = np.searchsorted(idx, idx + distance, side="left").tolist()
    keep = [True] * idx.size
    for i in np.argsort(-np.asarray(x)[idx], kind="stable").tolist():
        if keep[i]:
            lo, hi = los[i], his[i]
            keep[lo:hi] = [False] * (hi - lo)
            keep[i] = True
    return idx[np.array(keep, dtype=bool)]


def window_max(x: np.ndarray, w: int) -> np.ndarray:
    """max(x[i:i + w]) for every i = 0 .. x.size - w, by doubling: maxima over spans of 1, 2, 4
    ... samples, the last two (overlapping) spans making w (log2 w passes, not w)."""
    out, span = x, 1
    while 2 * span <= w:
        out = np.maximum(out[:-span], out[span:])
        span *= 2
    if span < w:
        out = np.maximum(out[:out.size - (w - span)], out[w - span:])
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in ``mask``."""
    mask = np.asarray(mask)
    if mask.all():  # the usual record: no NaN in it
        return [(0, mask.size)] if mask.size else []
    d = np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


# --------------------------------------------------------------------------- minimisation

def nelder_mead(f, x0, xatol: float = 1e-4, fatol: float = 1e-4, max_iter: int | None = None) -> np.ndarray:
    """The minimiser of ``f`` near ``x0`` by the downhill simplex (Nelder & Mead, Computer
    Journal 7, 308-313, 1965) as scipy.optimize runs it: reflection 1, expansion 2, contraction
    and shrink 1/2, the first simplex ``x0`` with each coordinate in turn 5 % larger (0.00025 if
    zero), stopped when every vertex is within ``xatol`` of the best in each coordinate and
    within ``fatol`` of it in value (or after ``max_iter``, 200 per dimension)."""
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    max_iter = 200 * n if max_iter is None else max_iter
    sim = np.tile(x0, (n + 1, 1))
    for k in range(n):
        sim[k + 1, k] = 1.05 * x0[k] if x0[k] != 0 else 0.00025
    fs = np.array([f(v) for v in sim])
    for _ in range(max_iter):
        order = np.argsort(fs, kind="stable")
        sim, fs = sim[order], fs[order]
        if np.max(np.abs(sim[1:] - sim[0])) <= xatol and np.max(np.abs(fs[0] - fs[1:])) <= fatol:
            break
        centre = sim[:-1].mean(axis=0)
        xr = 2 * centre - sim[-1]
        fr = f(xr)
        if fr < fs[0]:
            xe = 3 * centre - 2 * sim[-1]
            fe = f(xe)
            sim[-1], fs[-1] = (xe, fe) if fe < fr else (xr, fr)
            continue
        if fr < fs[-2]:
            sim[-1], fs[-1] = xr, fr
            continue
        if fr < fs[-1]:  # outside contraction
            xc = 1.5 * centre - 0.5 * sim[-1]
            fc = f(xc)
            if fc <= fr:
                sim[-1], fs[-1] = xc, fc
                continue
        else:  # inside contraction
            xc = 0.5 * centre + 0.5 * sim[-1]
            fc = f(xc)
            if fc < fs[-1]:
                sim[-1], fs[-1] = xc, fc
                continue
        sim[1:] = sim[0] + 0.5 * (sim[1:] - sim[0])  # shrink towards the best
        fs[1:] = [f(v) for v in sim[1:]]
    return sim[int(np.argmin(fs))]
