"""The noise model of a fit: white or autoregressive, estimated from the fit's residuals.

A probe's noise is rarely white: an anti-alias filter near the band, mains pickup and the
amplifier's 1/f corner colour it. Least squares that assumes white noise is then no longer
efficient and, worse, its standard errors are wrong (too small when the noise is low-pass).
Here the noise is modelled as a stationary AR(p) process,

    n_t = phi_1 n_{t-1} + ... + phi_p n_{t-p} + e_t,   e_t white with variance s_e^2,

fitted to the residuals by Yule-Walker (Levinson-Durbin), the order chosen by the Bayesian
information criterion (AIC would model white noise as AR in a quarter of records); then the
fit is repeated on *prewhitened* data and model (generalised least squares, Box & Jenkins,
*Time Series Analysis*, ch. 9; the Cochrane-Orcutt / Prais-Winsten iteration, exact for the
first p samples through the innovations of the Levinson-Durbin recursion), which is efficient
and whose covariance s_e^2 (J_w^T J_w)^-1 is honest. The Ljung-Box test (Ljung & Box,
Biometrika 65(2), 297-303, 1978) says whether the residuals are white; when even the whitened
residuals are not, the errors are widened to those of the Newey-West sandwich (Econometrica
55(3), 703-708, 1987); never narrowed, since from tens of samples the sandwich is biased low.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from fpse_lab.analysis.dsp import chi2_sf

MAX_AR_ORDER = 6
LJUNG_BOX_LAGS = 20


@dataclass(frozen=True)
class NoiseModel:
    """AR(p) noise (p = 0: white). ``std`` is the standard deviation of the noise itself,
    ``innovation_std`` that of the white innovations e_t; ``coefficients`` are phi_1..phi_p."""

    std: float
    innovation_std: float
    coefficients: tuple[float, ...] = ()
    ljung_box_p: float = math.nan  # of the residuals this model was fitted to

    @property
    def order(self) -> int:
        return len(self.coefficients)

    @property
    def white(self) -> bool:
        return not self.coefficients

    def describe(self) -> str:
        return "white" if self.white else f"AR({self.order})"

    def relative_psd(self, omega: float) -> float:
        """The noise's power spectral density at ``omega`` (rad per sample) over that of white
        noise of the same variance: s_e^2 / |1 - sum phi_k e^(-i k omega)|^2 / std^2."""
        if self.white or self.std <= 0:
            return 1.0
        a = 1.0 - sum(c * np.exp(-1j * (k + 1) * omega) for k, c in enumerate(self.coefficients))
        return float(self.innovation_std**2 / abs(a) ** 2 / self.std**2)

    def as_dict(self) -> dict:
        from fpse_lab.jsonio import finite_or_none as f
        return {"model": self.describe(), "std": f(self.std), "innovation_std": f(self.innovation_std),
                "ar_coefficients": [f(c) for c in self.coefficients], "ljung_box_p": f(self.ljung_box_p)}


def white(std: float) -> NoiseModel:
    return NoiseModel(std=float(std), innovation_std=float(std))


def ar1_with_corner(std: float, corner_hz: float, sample_rate_hz: float) -> NoiseModel:
    """AR(1) noise of stationary std ``std`` whose spectrum has its -3 dB corner near ``corner_hz``
    (phi = exp(-2 pi f_c / f_s), the discrete first-order low-pass)."""
    phi = math.exp(-2 * math.pi * corner_hz / sample_rate_hz)
    return NoiseModel(std=float(std), innovation_std=float(std) * math.sqrt(1 - phi**2), coefficients=(phi,))


def autocovariance(r: np.ndarray, max_lag: int) -> np.ndarray:
    """Biased sample autocovariance of ``r`` (mean removed) at lags 0..max_lag, by FFT."""
    r = np.asarray(r, dtype=float) - np.mean(r)
    n = r.size
    m = 1 << int(math.ceil(math.log2(2 * n)))
    F = np.fft.rfft(r, m)
    return np.fft.irfft(F * np.conj(F), m)[: max_lag + 1] / n


def levinson(gamma: np.ndarray, order: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Levinson-Durbin: the predictor coefficients of every order 0..order and their prediction
    error variances, from autocovariances gamma[0..order]."""
    phis = [np.empty(0)]
    v = np.empty(order + 1)
    v[0] = gamma[0]
    phi = np.empty(0)
    for k in range(1, order + 1):
        if v[k - 1] <= 0:
            raise np.linalg.LinAlgError("autocovariance is not positive definite")
        kappa = (gamma[k] - phi @ gamma[1:k][::-1]) / v[k - 1] if k > 1 else gamma[1] / v[0]
        phi = np.append(phi - kappa * phi[::-1], kappa)
        v[k] = v[k - 1] * (1 - kappa**2)
        phis.append(phi.copy())
    return phis, v


def fit_ar(residual: np.ndarray, n_params: int = 0, max_order: int = MAX_AR_ORDER) -> NoiseModel:
    """The AR model of ``residual`` (order 0..max_order by the BIC, Yule-Walker), with the
    Ljung-Box p-value of the residual itself. ``n_params`` is the number of parameters of the
    fit that made the residual (its degrees of freedom are n - n_params)."""
    r = np.asarray(residual, dtype=float)
    n = r.size
    max_order = int(min(max_order, max(0, n // 20)))
    gamma = autocovariance(r, max(max_order, LJUNG_BOX_LAGS))
    dof = max(n - n_params, 1)
    var0 = gamma[0] * n / dof
    p_white = ljung_box(gamma, n, n_params)
    if gamma[0] <= 0:
        return NoiseModel(0.0, 0.0, (), p_white)
    try:
        phis, v = levinson(gamma, max_order)
    except np.linalg.LinAlgError:
        return NoiseModel(math.sqrt(var0), math.sqrt(var0), (), p_white)
    bic = n * np.log(np.maximum(v, 1e-300)) + math.log(n) * np.arange(max_order + 1)
    p = int(np.argmin(bic))
    if p == 0:  # the BIC prefers white noise
        return NoiseModel(math.sqrt(var0), math.sqrt(var0), (), p_white)
    phi = phis[p]
    if np.max(np.abs(np.roots(np.concatenate([[1.0], -phi])))) >= 0.999:
        return NoiseModel(math.sqrt(var0), math.sqrt(var0), (), p_white)  # not stationary
    innov = v[p] * n / dof
    return NoiseModel(math.sqrt(innov / (v[p] / gamma[0])), math.sqrt(innov), tuple(float(c) for c in phi), p_white)


def plainly_white(r: np.ndarray, lags: int = MAX_AR_ORDER) -> bool:
    """Whether no sample autocorrelation of ``r`` at lags 1..``lags`` reaches 0.8 sqrt(ln(n) / n):
    ``fit_ar``'s BIC adds an order only for a partial autocorrelation beyond sqrt(ln(n) / n), so
    where this holds it would choose white noise but for a rare case (a few dot products, not
    its FFT: the check of every decay's samples costs little)."""
    r = np.asarray(r, dtype=float)
    n = r.size
    if n < 3:
        return True
    r = r - r.mean()
    g0 = float(r @ r)
    if g0 <= 0:
        return True
    limit = 0.8 * math.sqrt(math.log(n) / n) * g0
    return all(abs(float(r[h:] @ r[:-h])) < limit for h in range(1, min(lags, n - 1) + 1))


def ljung_box(gamma: np.ndarray, n: int, n_params: int = 0, lags: int = LJUNG_BOX_LAGS) -> float:
    """p-value of the Ljung-Box test that a series with autocovariances ``gamma`` is white."""
    h = int(min(lags, gamma.size - 1, n // 5))
    if h < 1 or gamma[0] <= 0:
        return math.nan
    rho = gamma[1:h + 1] / gamma[0]
    q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, h + 1))))
    return chi2_sf(q, h)


@lru_cache(maxsize=64)
def _unit_autocovariance(phi: tuple[float, ...]) -> np.ndarray:
    """Autocovariances at lags 0..p of the stationary AR(p) process with coefficients ``phi``
    and unit innovation variance (the Yule-Walker equations, solved for gamma)."""
    p = len(phi)
    A = np.zeros((p + 1, p + 1))
    for k in range(p + 1):
        A[k, k] += 1.0
        for j in range(1, p + 1):
            A[k, abs(k - j)] -= phi[j - 1]
    b = np.zeros(p + 1)
    b[0] = 1.0
    return np.linalg.solve(A, b)


def ar_autocovariance(noise: NoiseModel, max_lag: int) -> np.ndarray:
    """Autocovariances at lags 0..max_lag of ``noise`` (its AR process: gamma_h = sum_k phi_k
    gamma_(h-k) beyond lag p)."""
    phi = np.asarray(noise.coefficients, dtype=float)
    p = phi.size
    g = np.zeros(max_lag + 1)
    first = _unit_autocovariance(tuple(noise.coefficients)) * noise.innovation_std**2
    g[:min(p, max_lag) + 1] = first[:max_lag + 1]
    for h in range(p + 1, max_lag + 1):
        g[h] = phi @ g[h - 1::-1][:p]
    return g


def block_mean_noise(noise: NoiseModel, k: int, max_order: int = MAX_AR_ORDER) -> NoiseModel:
    """The noise of means of ``k`` consecutive samples of ``noise``, as an AR model of the means:
    their autocovariances gamma_b(m) = sum_(|d| < k) (k - |d|) gamma(m k + d) / k^2 exactly,
    then Yule-Walker (Levinson) of the lowest order whose prediction error is within 0.2 % of
    order ``max_order``'s. White noise stays white (its variance over k)."""
    if noise.white:
        scale = math.sqrt(max(k, 1))
        return replace(noise, std=noise.std / scale, innovation_std=noise.innovation_std / scale)
    if k <= 1:
        return noise
    g = ar_autocovariance(noise, (max_order + 1) * k)
    d = np.arange(-(k - 1), k)
    w = (k - np.abs(d)) / k**2
    gb = np.array([np.sum(w * g[np.abs(m * k + d)]) for m in range(max_order + 1)])
    phis, v = levinson(gb, max_order)
    p = next(q for q in range(max_order + 1) if v[q] <= 1.002 * v[max_order])
    coefficients = tuple(float(c) for c in phis[p])
    return NoiseModel(math.sqrt(gb[0]), math.sqrt(v[p]), coefficients, noise.ljung_box_p)


@lru_cache(maxsize=64)
def _stationary_start(phi: tuple[float, ...]) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Predictors of orders 0..p-1 and the relative innovation variances v_k / v_p for the
    first p samples of a stationary AR(p) process with coefficients ``phi``."""
    phis, v = levinson(_unit_autocovariance(phi), len(phi))
    return tuple(phis), v / v[len(phi)]


def whiten(v: np.ndarray, noise: NoiseModel) -> np.ndarray:
    """The innovations of ``v`` (1-D, or 2-D with time along axis 0) under the AR model of
    ``noise``: e_n = v_n - sum_k phi_k v_(n-k) (an FIR filter), exact for the first p samples
    (the Levinson predictors of lower order, scaled to the same innovation variance), so no
    sample is dropped. White noise of the model becomes white noise of variance
    innovation_std^2; a white model leaves ``v`` as it is."""
    if noise.white:
        return v
    phi = noise.coefficients
    p = len(phi)
    v = np.asarray(v, dtype=float)
    out = v.copy()
    n = v.shape[0]
    for k, c in enumerate(phi, start=1):
        if k < n:
            out[p:] -= c * v[p - k:n - k]
    phis, rel = _stationary_start(tuple(phi))
    for k in range(min(p, n)):
        pred = phis[k] @ v[k - 1::-1][:k] if k else 0.0
        out[k] = (v[k] - pred) / math.sqrt(rel[k])
    return out


def newey_west(Jw: np.ndarray, ew: np.ndarray, bread: np.ndarray) -> np.ndarray:
    """Newey-West (Bartlett kernel) covariance of least-squares parameters: ``bread`` is
    (Jw^T Jw)^-1, ``Jw`` the (whitened) Jacobian, ``ew`` the (whitened) residuals; bandwidth
    floor(4 (n/100)^(2/9)) (Newey & West 1994)."""
    n = ew.size
    g = Jw * ew[:, None]
    L = int(4 * (n / 100) ** (2 / 9))
    S = g.T @ g
    for lag in range(1, L + 1):
        G = g[lag:].T @ g[:-lag]
        S += (1 - lag / (L + 1)) * (G + G.T)
    return bread @ S @ bread * n / max(n - Jw.shape[1], 1)
