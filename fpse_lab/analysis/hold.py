"""The release where the held model fits best: the piston held, then let go.

A plucked piston is held and let go. Until the release its position is frozen; from then on it
decays; sensor drift runs on through the hold. Released at sample r, the record around it is

    y_j = c_0 + d(t_j) + sum_i Re[(a_i - i b_i) exp(s_i max(t_j, t_r))] + L(max(t_j, t_r)) + n_j,

with s_i = -sigma_i + i omega_i the decay's modes, d the baseline's drift and L the limit cycle
of the decay's model, n the noise: every held sample sits at the level the decay starts from.
For each candidate r near a first release (the change point's), with the modes' rates fixed at
the decay model's, the offset and the amplitudes are solved by generalised least squares
under the AR noise model of the window's residual (noise.py), and the release is the r of the
lowest cost: the exact likelihood of the held model, profiled over its linear parameters.
That is what the change point, which costs every sample against one extrapolated model with the
noise taken as white, cannot do: under coloured noise the hold's last samples look like the
decay's start and a release a sample or two early puts them into the fit (at zeta 0.5 and
60 dB one sample is four standard errors of zeta).

The cost is not smooth in a continuous release: each sample that joins the hold adds a kink of
the size of its noise, so a local search from a wrong start stays there; the profile over whole
samples does not, and every candidate is evaluated (``profile``: all of them from one set of
prefix and suffix sums, exact under the AR noise model). ``held_release`` returns None when
the samples before the best release do not fit a frozen level (a hand moving the piston, a
pluck of a piston still swinging).

``release_search`` is for when there is no decay model to take the rates from: a heavily
damped decay at low SNR is over by the time a model can be fitted after the release for sure.
It profiles the rates too: the lowest cost over every candidate release of the held model of
one damped mode (white noise), on a grid of damping ratios and frequencies, then refined by a
simplex; the identification then starts from that release and those rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fpse_lab.analysis.decay import legendre_basis
from fpse_lab.analysis.dsp import chi2_sf, nelder_mead
from fpse_lab.analysis.noise import fit_ar, white, whiten

HOLD_ALPHA = 1e-3  # the held samples' chi-square test: below this p they are no hold
NEAR = 8  # the candidates first evaluated: within an eighth of the reach of the first release
SEARCH_ZETAS = np.geomspace(0.01, 0.9, 10)  # ``release_search``'s grid: damping ratios ...
SEARCH_STEP = 1.12  # ... and frequencies this factor apart


@dataclass(frozen=True)
class HeldRelease:
    """The release ``index`` (a sample of the record: the first that moves), the chi-square
    test's p of the held samples before it in the window, and the profile cost's drop from
    the first release's (whitened, in units of the noise's innovation variance: its likelihood
    ratio)."""

    index: int
    hold_p: float
    gain: float


def held_release(y: np.ndarray, r0: int, fit, block: int, fs: float, lo: int, hi: int,
                 reach: int) -> HeldRelease | None:
    """The release in [r0 - reach, r0 + reach] (inside ``y[lo:hi]``, samples at rate ``fs``)
    where the held model (module docstring) of ``fit``'s rates fits ``y[lo:hi]`` best. ``fit``
    is the decay's model of the samples from ``r0`` on (``DecayModel.raw_fit``: t = 0 at the
    centre of its first block of ``block`` samples). None if the samples before it are no hold,
    or no candidate has a finite cost."""
    st = fit.structure
    k = st.n_modes
    if k < 1 or not lo < r0 < hi:
        return None
    t = (np.arange(lo, hi) - r0 - (block - 1) / 2) / fs
    x = np.asarray(y[lo:hi], dtype=float)
    nb = st.baseline_order + 1
    if nb > 1:
        x = x - legendre_basis(t, st.baseline_order, fit.t_range)[:, 1:] @ fit.beta[1:nb]
    with np.errstate(over="ignore", invalid="ignore"):  # a fast mode extrapolated far back overflows
        E = np.exp(t[:, None] * (-fit.theta[0:2 * k:2] + 1j * fit.theta[1:2 * k:2]))
    columns = [np.ones(t.size), *E.real.T, *E.imag.T]  # the held model's linear columns
    if st.sustained:  # the limit cycle: fixed, a column whose coefficient is 1
        j, w = nb + 2 * k, fit.theta[2 * k]
        columns.append(fit.beta[j] * np.cos(w * t) + fit.beta[j + 1] * np.sin(w * t))
    X = np.column_stack(columns)
    m = 1 + 2 * k
    noise = fit_ar(residuals(x, X, m, r0 - lo, None), m)
    p = noise.order
    first, last = max(r0 - reach, lo + p + 1), min(r0 + reach, hi - p - 2 * m)
    if last < first:
        return None
    # every candidate within NEAR of the first release; all of them if the best is at its edge
    near = max(4, reach // NEAR)
    idx = np.arange(max(first, r0 - near), min(last, r0 + near) + 1) - lo
    costs = profile(x, X, m, idx, noise)
    i = int(np.argmin(costs))
    if (i == 0 and idx[0] > first - lo) or (i == idx.size - 1 and idx[-1] < last - lo):
        idx = np.arange(first, last + 1) - lo
        costs = profile(x, X, m, idx, noise)
        i = int(np.argmin(costs))
    if not np.isfinite(costs[i]):
        return None
    r = int(idx[i])
    ew = residuals(x, X, m, r, noise)
    s2 = float(ew @ ew) / max(x.size - m, 1)
    hold_p = chi2_sf(float(ew[:r] @ ew[:r]) / s2, r) if r else 1.0
    if hold_p < HOLD_ALPHA:
        return None
    here = np.flatnonzero(idx == r0 - lo)
    at0 = float(costs[here[0]]) if here.size else float(np.sum(residuals(x, X, m, r0 - lo, noise) ** 2))
    return HeldRelease(lo + r, hold_p, (at0 - float(costs[i])) / s2)


@dataclass(frozen=True)
class SearchedRelease:
    """``release_search``'s answer: the release ``index`` (a sample of the record), the mode's
    decay rate ``sigma`` and damped frequency ``omega_d`` (per second), the cost there (the
    residual sum of squares) and the noise variance it implies."""

    index: int
    sigma: float
    omega_d: float
    cost: float
    noise_var: float  # the cost over the window's samples less the parameters

    def gain(self, other: "SearchedRelease") -> float:
        """The cost's drop from ``other`` (a search of the same window) in noise variances:
        the likelihood ratio (white noise) of this release over that one."""
        return (other.cost - self.cost) / self.noise_var


def release_search(y: np.ndarray, lo: int, hi: int, first: int, last: int, fs: float,
                   band_hz: tuple[float, float]) -> SearchedRelease | None:
    """The release in [first, last] where the held model (module docstring) of one damped
    mode and an offset fits ``y[lo:hi]`` (samples at rate ``fs``) best, its rates profiled: the
    lowest cost over the candidates on a grid of SEARCH_ZETAS and of frequencies SEARCH_STEP
    apart in ``band_hz`` (but at least a cycle in the window and at most fs/4), refined from
    the grid's best by Nelder-Mead on log sigma and log omega_d inside those bounds (damping
    ratio at most the grid's highest). White noise: the release's place, not its errors (the
    decay's model then finds the noise's colour). None if no candidate has a finite cost."""
    first, last = max(first, lo), min(last, hi - 7)
    f_lo = max(band_hz[0], fs / (hi - lo))
    f_hi = min(band_hz[1], fs / 4)
    if last < first or not 0 < f_lo < f_hi:
        return None
    x = np.asarray(y[lo:hi], dtype=float)
    t = (np.arange(lo, hi) - first) / fs  # t = 0 at the first candidate: held rows at most 1
    idx = np.arange(first, last + 1) - lo
    ones, unit = np.ones(t.size), white(1.0)
    w_lo, w_hi = math.log(2 * math.pi * f_lo), math.log(2 * math.pi * f_hi)
    z_hi = float(SEARCH_ZETAS[-1])

    def costs(p):
        E = np.exp(t * complex(-math.exp(p[0]), math.exp(p[1])))
        return profile(x, np.column_stack([ones, E.real, E.imag]), 3, idx, unit)

    def best(p):
        if not w_lo <= p[1] <= w_hi or math.exp(p[0] - p[1]) > z_hi / math.sqrt(1 - z_hi**2):
            return 1e300  # outside the bounds: sigma / omega_d is zeta / sqrt(1 - zeta^2)
        c = float(np.min(costs(p)))
        return c if math.isfinite(c) else 1e300

    grid = [(math.log(z * w), math.log(w * math.sqrt(1 - z * z)))
            for z in SEARCH_ZETAS
            for w in np.geomspace(2 * math.pi * f_lo, 2 * math.pi * f_hi,
                                  1 + int(math.ceil(math.log(f_hi / f_lo) / math.log(SEARCH_STEP))))
            if math.log(w * math.sqrt(1 - z * z)) >= w_lo]
    start = min(grid, key=best)
    p = nelder_mead(best, start, xatol=1e-4, fatol=1e-9)
    c = costs(p)
    i = int(np.argmin(c))
    if not np.isfinite(c[i]):
        return None
    return SearchedRelease(lo + int(idx[i]), math.exp(p[0]), math.exp(p[1]), float(c[i]),
                           float(c[i]) / max(x.size - 6, 1))


def held_design(X: np.ndarray, r: int) -> np.ndarray:
    """The held model's design released at row r: the rows before r held at row r's."""
    out = X.copy()
    out[:r] = X[r]
    return out


def residuals(x: np.ndarray, X: np.ndarray, m: int, r: int, noise=None) -> np.ndarray:
    """The residual (whitened under ``noise``; None: as it is) of ``x`` less the least-squares
    fit of the held model released at row r: design ``X``'s first ``m`` columns, its further
    column (the limit cycle, if any) with coefficient 1."""
    Z = held_design(X, r)
    d = x - Z[:, m:].sum(axis=1)
    if noise is not None:
        Z, d = whiten(Z[:, :m], noise), whiten(d, noise)
    else:
        Z = Z[:, :m]
    return d - Z @ _solve(Z.T @ Z, Z.T @ d)  # a few columns: the normal equations


def profile(x: np.ndarray, X: np.ndarray, m: int, idx: np.ndarray, noise) -> np.ndarray:
    """The whitened residual sum of squares of ``residuals`` at every release row of ``idx`` at
    once, each in O(p^2) after O(N) sums, not O(N): whitening is the FIR filter
    e_i = v_i - sum_l phi_l v_(i-l) (rows >= p), so of the design released at r only the
    rows r..r+p-1 mix held and moving rows; before them each whitened row is the whitened
    constant's times the held row, after them the whitened moving design's. Their Gram matrices
    are prefix and suffix sums. Rows of ``idx`` must be >= p (the filter's stationary start
    then lies in the hold)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _profile(x, X, m, idx, noise)


def _profile(x, X, m, idx, noise):
    phi = np.asarray(noise.coefficients, dtype=float)
    p = phi.size
    n, q = X.shape
    xw = whiten(x, noise)
    A = np.column_stack([whiten(X, noise), xw])  # moving rows, and the data
    # the Gram of the moving rows from each candidate's r + p on: the rows after the last
    # candidate's once, then suffix sums over the candidates' range
    a, b = int(idx.min()) + p, int(idx.max()) + p
    mid = A[a:b]
    suffix = np.concatenate([np.cumsum((mid[:, :, None] * mid[:, None, :])[::-1], axis=0)[::-1],
                             np.zeros((1, q + 1, q + 1))]) + A[b:].T @ A[b:]
    ones = whiten(np.ones(b), noise)[:b - p]  # the whitened constant (the held rows' factor)
    head = np.column_stack([ones**2, ones * xw[:b - p], xw[:b - p] ** 2])
    pre = np.concatenate([[np.zeros(3)], np.cumsum(head, axis=0)])
    h = X[idx]  # C x q: the held rows
    c11, c12, c22 = pre[idx, 0], pre[idx, 1], pre[idx, 2]
    G = suffix[idx + p - a].copy()  # C x (q+1) x (q+1)
    G[:, :q, :q] += c11[:, None, None] * h[:, :, None] * h[:, None, :]
    G[:, :q, q] += c12[:, None] * h
    G[:, q, :q] += c12[:, None] * h
    G[:, q, q] += c22
    for j in range(p):  # the mixed rows r + j: moving rows r..r+j, held rows before r
        z = A[idx + j].copy()
        for lag in range(j + 1, p + 1):
            z[:, :q] -= phi[lag - 1] * (h - X[idx + j - lag])
        G += z[:, :, None] * z[:, None, :]
    # the residual of d = x - lc (the limit cycle's column m, coefficient 1) on the first m columns
    Gzz, Gzd, Gdd = G[:, :m, :m], G[:, :m, q], G[:, q, q]
    if q > m:
        Gzd = Gzd - G[:, :m, m]
        Gdd = Gdd - 2 * G[:, m, q] + G[:, m, m]
    # a candidate where a fast mode extrapolated back overflows costs infinitely much
    ok = np.isfinite(Gzz).all(axis=(1, 2)) & np.isfinite(Gzd).all(axis=1) & np.isfinite(Gdd)
    cost = np.full(idx.size, np.inf)
    beta = _solve(Gzz[ok], Gzd[ok][:, :, None])[:, :, 0]
    cost[ok] = Gdd[ok] - np.einsum("ci,ci->c", Gzd[ok], beta)
    return cost


def _solve(G: np.ndarray, b: np.ndarray) -> np.ndarray:
    """G^-1 b for Gram matrices G (stacked or not), by the pseudo-inverse where one is singular
    (a column may vanish: a mode at zero frequency has no sine)."""
    try:
        return np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(G, hermitian=True) @ b
