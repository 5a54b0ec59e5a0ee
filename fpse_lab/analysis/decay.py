"""Free-decay estimators: the logarithmic decrement and damped-sinusoid least squares.

The model of a free decay with a probe rest offset ``c`` is a sum of damped modes

    x(t) = c + sum_i exp(-sigma_i t) (a_i cos(omega_i t) + b_i sin(omega_i t)) + white noise,

parameter vector ``p = [c, a_1, b_1, sigma_1, omega_1, a_2, ...]``. The same model and its
Jacobian give the Cramer-Rao bound (crb.py).

* ``fit_damped_sinusoids``: Gauss-Newton / Levenberg-Marquardt least squares of the model, the
  maximum-likelihood estimator in white Gaussian noise (Bard, *Nonlinear Parameter Estimation*,
  1974; for damped exponentials e.g. Kumaresan & Tufts, IEEE Trans. ASSP 30(6), 1982, who
  compare their estimators with this one and its bound). Standard errors from the Jacobian,
  ``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual variance.
* ``log_decrement``: the thesis's method (section 5.2, which gives zeta = 0.31 and 0.21 "by the
  logarithmic decrement method"), done properly: peak heights taken peak-to-peak between
  successive extrema (so the probe offset cancels exactly), each extremum refined by a local
  quadratic fit, extrema whose neighbourhood is cut by the record edge skipped, pairs near the
  noise floor skipped, and a generalised least-squares line through ln(height) over every
  usable pair (successive pairs share an extremum, so their errors are correlated), not two
  peaks. Textbook form: Inman, *Engineering Vibration*, 4th ed., section 1.6.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fpse_lab.analysis.dsp import peaks
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable


MAX_NFEV = 200  # from a start near the solution a fit takes 5-50 evaluations; more is a wandering mode


@dataclass(frozen=True)
class DampedSinusoid:
    """One mode, ``A exp(-sigma t) cos(omega t - phase)``; sigma < 0 grows."""

    amplitude: float
    phase_rad: float
    sigma_per_s: float
    omega_rad_s: float


def pack(offset: float, modes: Sequence[DampedSinusoid]) -> np.ndarray:
    """Parameter vector ``[c, a_1, b_1, sigma_1, omega_1, ...]`` of the model."""
    p = [offset]
    for m in modes:
        p += [m.amplitude * math.cos(m.phase_rad), m.amplitude * math.sin(m.phase_rad),
              m.sigma_per_s, m.omega_rad_s]
    return np.array(p, dtype=float)


def unpack(p: np.ndarray) -> tuple[float, tuple[DampedSinusoid, ...]]:
    modes = tuple(
        DampedSinusoid(math.hypot(a, b), math.atan2(b, a), s, w)
        for a, b, s, w in np.reshape(p[1:], (-1, 4))
    )
    return float(p[0]), modes


def model(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The model at times ``t`` [s] for parameter vector ``p`` (see ``pack``)."""
    t = np.asarray(t, dtype=float)
    st, beta, theta = _from_packed(p)
    return Terms(t, theta, st).basis() @ beta


def jacobian(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d model / d p, shape (len(t), len(p)), columns in the order of ``pack``."""
    t = np.asarray(t, dtype=float)
    st, beta, theta = _from_packed(p)
    J = Terms(t, theta, st).jacobian(beta)
    return J[:, _packed_order(st)]


def _from_packed(p: np.ndarray):
    p = np.asarray(p, dtype=float)
    rows = np.reshape(p[1:], (-1, 4))
    st = Structure(0, rows.shape[0], False)
    beta = np.concatenate([[p[0]], rows[:, :2].ravel()])
    return st, beta, rows[:, 2:].ravel()


def _packed_order(st: "Structure") -> np.ndarray:
    """Columns of the structured Jacobian [c, a_i, b_i ..., sigma_i, omega_i ...] in pack's order."""
    k = st.n_modes
    order = [0]
    for i in range(k):
        order += [1 + 2 * i, 2 + 2 * i, 1 + 2 * k + 2 * i, 2 + 2 * k + 2 * i]
    return np.array(order)


def mode_estimates(p: np.ndarray, cov: np.ndarray) -> tuple[ModeEstimate, ...]:
    """zeta, f_n, f_d and their standard errors for every mode of ``p`` with covariance ``cov``."""
    out = []
    for i, (_, _, s, w) in enumerate(np.reshape(p[1:], (-1, 4))):
        k = 3 + 4 * i
        out.append(ModeEstimate.from_sigma_omega(s, w, cov[k:k + 2, k:k + 2]))
    return tuple(out)


def parameter_covariance(J: np.ndarray, noise_var: float) -> np.ndarray:
    """``noise_var (J^T J)^-1``, computed on column-scaled J for conditioning."""
    return noise_var * inverse_normal(J)


def inverse_normal(J: np.ndarray) -> np.ndarray:
    """(J^T J)^-1 on column-scaled J (for conditioning), by pseudo-inverse."""
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    return np.linalg.pinv(Js.T @ Js) / np.outer(scale, scale)


# --------------------------------------------------------------------------- structured model

@dataclass(frozen=True)
class Structure:
    """What a decay record is made of: a polynomial baseline of ``baseline_order`` (0: the
    probe's rest offset; 1: plus a linear drift; 2: a curved one), ``n_modes`` damped modes and,
    if ``sustained``, one undamped sinusoid at its own frequency (a limit cycle the decay
    settles into). The model is linear in the baseline coefficients and the mode amplitudes
    (``beta``) and nonlinear in ``theta`` = [sigma_1, omega_1, ..., sigma_k, omega_k, (omega_lc)].
    The baseline is a Legendre series in u = 2 (t - t_0) / (t_end - t_0) - 1."""

    baseline_order: int = 0
    n_modes: int = 1
    sustained: bool = False

    @property
    def n_linear(self) -> int:
        return self.baseline_order + 1 + 2 * self.n_modes + 2 * int(self.sustained)

    @property
    def n_nonlinear(self) -> int:
        return 2 * self.n_modes + int(self.sustained)

    @property
    def n_params(self) -> int:
        return self.n_linear + self.n_nonlinear

    def describe(self) -> str:
        base = {0: "offset", 1: "offset + linear drift", 2: "offset + quadratic drift"}.get(
            self.baseline_order, f"offset + drift of order {self.baseline_order}")
        modes = f"{self.n_modes} damped mode{'s' if self.n_modes > 1 else ''}"
        return f"{modes} + {base}" + (" + a sustained oscillation (limit cycle)" if self.sustained else "")


class Terms:
    """The exp / cos / sin terms of a structured model at times ``t``, computed once and shared
    by the basis, the model and the Jacobian. ``baseline`` (the Legendre columns, which do not
    depend on theta) may be passed in when the same times are evaluated many times."""

    def __init__(self, t: np.ndarray, theta: np.ndarray, st: Structure, t_range: tuple[float, float] | None = None,
                 baseline: np.ndarray | None = None):
        self.t, self.theta, self.st = t, np.asarray(theta, dtype=float), st
        self.t_range = t_range if t_range is not None else ((t[0], t[-1]) if t.size else (0.0, 1.0))
        self._baseline = baseline
        k = st.n_modes
        with np.errstate(over="ignore", invalid="ignore"):  # trial steps may grow without bound
            e = np.exp(t[:, None] * (-self.theta[0:2 * k:2] + 1j * self.theta[1:2 * k:2]))
        self.e = e  # exp((-sigma + i omega) t): the basis is its real and imaginary part
        self.ec, self.es = e.real, e.imag
        if st.sustained:
            wl = t * self.theta[2 * k]
            self.lc, self.ls = np.cos(wl), np.sin(wl)

    def baseline_basis(self) -> np.ndarray:
        if self._baseline is None:
            self._baseline = legendre_basis(self.t, self.st.baseline_order, self.t_range)
        return self._baseline

    def oscillating_basis(self) -> np.ndarray:
        """The columns that depend on theta: (e cos, e sin) per mode, then (cos, sin) of the limit cycle."""
        st = self.st
        out = np.empty((self.t.size, 2 * st.n_modes + 2 * int(st.sustained)))
        out[:, 0:2 * st.n_modes:2], out[:, 1:2 * st.n_modes:2] = self.ec, self.es
        if st.sustained:
            out[:, -2], out[:, -1] = self.lc, self.ls
        return out

    def basis(self) -> np.ndarray:
        """Phi, N x n_linear: baseline, then (e cos, e sin) per mode, then (cos, sin) of the limit cycle."""
        return np.concatenate([self.baseline_basis(), self.oscillating_basis()], axis=1)

    def nonlinear_derivatives(self, beta: np.ndarray) -> np.ndarray:
        """d (Phi beta) / d theta, N x n_nonlinear."""
        st, t = self.st, self.t
        nb = st.baseline_order + 1
        k = st.n_modes
        a, b = beta[nb:nb + 2 * k:2], beta[nb + 1:nb + 2 * k:2]
        D = np.empty((t.size, st.n_nonlinear))
        with np.errstate(over="ignore", invalid="ignore"):
            # a e cos + b e sin = Re[(a - i b) e]: d/d sigma = Re[-t (a - i b) e], d/d omega = Re[i t (a - i b) e]
            z = (t[:, None] * self.e) * (a - 1j * b)
            D[:, 0:2 * k:2] = -z.real
            D[:, 1:2 * k:2] = -z.imag
        if st.sustained:
            al, bl = beta[nb + 2 * k], beta[nb + 2 * k + 1]
            D[:, 2 * k] = t * (bl * self.lc - al * self.ls)
        return D

    def jacobian(self, beta: np.ndarray) -> np.ndarray:
        """Full Jacobian [d/d beta, d/d theta]."""
        return np.concatenate([self.basis(), self.nonlinear_derivatives(beta)], axis=1)


def legendre_basis(t: np.ndarray, order: int, t_range: tuple[float, float]) -> np.ndarray:
    """Legendre polynomials P_0..P_order of u = 2 (t - t_0) / (t_1 - t_0) - 1, N x (order + 1)."""
    t0, t1 = t_range
    span = t1 - t0 if t1 > t0 else 1.0
    u = 2 * (np.asarray(t, dtype=float) - t0) / span - 1
    out = np.empty((u.size, order + 1))
    out[:, 0] = 1.0
    if order >= 1:
        out[:, 1] = u
    for n in range(2, order + 1):  # Bonnet's recursion
        out[:, n] = ((2 * n - 1) * u * out[:, n - 1] - (n - 1) * out[:, n - 2]) / n
    return out


@dataclass(frozen=True)
class StructuredFit:
    """A fit of a ``Structure`` to a record: ``beta`` (linear), ``theta`` (nonlinear), the full
    covariance in the order [beta, theta], the noise model it was fitted with, and its fit."""

    structure: Structure
    beta: np.ndarray
    theta: np.ndarray
    cov: np.ndarray
    noise: object  # noise.NoiseModel
    residual: np.ndarray  # data - model (not whitened)
    whitened_rss: float
    n_samples: int
    nfev: int
    covariance_kind: str  # "gls" or "newey_west" (gls widened to the sandwich)
    whitened_ljung_box_p: float
    t_range: tuple[float, float] = (0.0, 1.0)  # first and last sample time: the baseline's u = -1, 1
    whitened_residual: np.ndarray | None = None
    whitened_jacobian: np.ndarray | None = None  # N x n_params, the order of ``cov``
    jacobian: np.ndarray | None = None  # the same, not whitened (``terms(t).jacobian(beta)`` at the record's times)
    local_cov: np.ndarray | None = None  # the fit's own covariance where ``cov`` was widened (None: ``cov``)

    @property
    def curvature_cov(self) -> np.ndarray:
        """The covariance from the fit's local curvature (what extrapolating it is uncertain by),
        also where ``cov`` was deliberately widened (a limit cycle at the decay's frequency)."""
        return self.cov if self.local_cov is None else self.local_cov

    @property
    def bic(self) -> float:
        n = self.n_samples
        return n * math.log(max(self.whitened_rss / n, 1e-300)) + self.structure.n_params * math.log(n)

    @property
    def innovation_variance(self) -> float:
        """Whitened residual variance per degree of freedom."""
        return self.whitened_rss / max(self.n_samples - self.structure.n_params, 1)

    def mode(self, i: int) -> ModeEstimate:
        memo = self.__dict__.setdefault("_modes", {})  # a fit is frozen: each mode is made once
        if i not in memo:
            j = self.structure.n_linear + 2 * i
            memo[i] = ModeEstimate.from_sigma_omega(self.theta[2 * i], self.theta[2 * i + 1], self.cov[j:j + 2, j:j + 2])
        return memo[i]

    def amplitude(self, i: int) -> tuple[float, float, float]:
        """Amplitude, its stderr and phase (rad) at t = 0 of mode i (i = n_modes: the limit cycle)."""
        memo = self.__dict__.setdefault("_amplitudes", {})  # made once, as ``mode``: the main mode's choice asks often
        if i not in memo:
            j = self.structure.baseline_order + 1 + 2 * i
            a, b = self.beta[j], self.beta[j + 1]
            amp = math.hypot(a, b)
            g = np.array([a, b]) / amp if amp > 0 else np.zeros(2)
            var = float(g @ self.cov[j:j + 2, j:j + 2] @ g)
            memo[i] = amp, math.sqrt(max(var, 0.0)), math.atan2(b, a)
        return memo[i]

    def predict(self, t: np.ndarray) -> np.ndarray:
        return self.terms(t).basis() @ self.beta

    def terms(self, t: np.ndarray) -> "Terms":
        return Terms(np.asarray(t, dtype=float), self.theta, self.structure, self.t_range)

    def baseline(self, t: np.ndarray) -> np.ndarray:
        """The fitted baseline (offset and drift) at times ``t``."""
        return self.terms(t).baseline_basis() @ self.beta[: self.structure.baseline_order + 1]

    def omega_lc(self) -> tuple[float, float]:
        """Angular frequency of the limit cycle and its stderr."""
        st = self.structure
        j = st.n_linear + 2 * st.n_modes
        return float(self.theta[2 * st.n_modes]), math.sqrt(max(self.cov[j, j], 0.0))


def linear_amplitudes(t: np.ndarray, x: np.ndarray, rates: Sequence[tuple[float, float]]) -> np.ndarray:
    """Offset and amplitudes that best fit ``x`` for fixed (sigma, omega) pairs, as the ``p`` of
    ``pack``: the linear half of the model (``Terms.basis`` with an offset baseline) solved alone."""
    theta = np.array([v for pair in rates for v in pair], dtype=float)
    basis = Terms(np.asarray(t, dtype=float), theta, Structure(baseline_order=0, n_modes=len(rates))).basis()
    coef = np.linalg.lstsq(basis, x, rcond=None)[0]
    p = [coef[0]]
    for i, (s, w) in enumerate(rates):
        p += [coef[1 + 2 * i], coef[2 + 2 * i], s, w]
    return np.array(p)


STEP_TOL = 1e-6  # stop when a step moves theta by less than 1e-3 of its standard error
SCALE_FLOOR = 1e-6  # no parameter's damping scale below this fraction of the largest one's
RANK_TOL = 1e-10  # a design column this small beside the largest after QR (relative): the design is rank-deficient


def fit_structure(t: np.ndarray, y: np.ndarray, theta0, st: Structure, noise=None,
                  max_nfev: int = MAX_NFEV, iterate: bool = True, max_steps: int | None = None) -> StructuredFit:
    """Generalised least squares of structure ``st`` by variable projection (Golub & Pereyra,
    SIAM J. Numer. Anal. 10(2), 1973; Kaufman's Jacobian, BIT 15, 1975): for given nonlinear
    ``theta`` the linear coefficients are a linear least-squares solution, so only theta is
    iterated, by Levenberg-Marquardt (Marquardt, J. SIAM 11(2), 1963; Moré's scaling) from
    ``theta0``, until a step moves theta by less than a thousandth of its standard error.
    ``noise`` is a noise.NoiseModel (None: white): data and model are prewhitened with it. The
    covariance is s_e^2 (J_w^T J_w)^-1 of the full parameter vector (s_e^2 from the whitened
    residual), widened to the Newey-West sandwich's largest variance ratio of a nonlinear
    parameter when even the whitened residual fails the Ljung-Box test. ``iterate=False``: the
    fit at ``theta0`` (linear coefficients solved); ``max_steps``: at most that many accepted
    steps (from a start next to the minimum: a refit of the same decay's model to a slightly
    longer record), converged or not. Raises NotIdentifiable without convergence."""
    from fpse_lab.analysis.noise import autocovariance, ljung_box, newey_west, white, whiten

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    noise = noise if noise is not None else white(1.0)
    n = t.size
    if n <= st.n_params:
        raise NotIdentifiable(f"{n} samples for {st.n_params} parameters")
    t_range = (float(t[0]), float(t[-1]))
    yw = whiten(y, noise)
    base = legendre_basis(t, st.baseline_order, t_range)
    base_w = whiten(base, noise)
    nfev = 0

    def evaluate(theta):
        nonlocal nfev
        nfev += 1
        terms = Terms(t, theta, st, t_range, base)
        Pw = np.concatenate([base_w, whiten(terms.oscillating_basis(), noise)], axis=1)
        if not np.all(np.isfinite(Pw)):
            return None
        q, r = np.linalg.qr(Pw)
        d = np.abs(np.diag(r))
        if d.min() <= RANK_TOL * d.max():  # a zero or repeated column (omega 0, a rate twice): QR's
            # column for it is an arbitrary unit vector the residual would lose; the column space's
            # basis from the SVD instead, with r = S V^T on it (q @ r is still the design)
            u, sv, vt = np.linalg.svd(Pw, full_matrices=False)
            keep = sv > sv[0] * max(Pw.shape) * np.finfo(float).eps
            q, r = u[:, keep], sv[keep, None] * vt[keep]
        qty = q.T @ yw
        ew = yw - q @ qty
        return terms, q, r, qty, ew, float(ew @ ew)

    theta = np.asarray(theta0, dtype=float).copy()
    cur = evaluate(theta)
    if cur is None:
        raise NotIdentifiable("least squares: the start is not finite")
    lam = 1e-3
    largest = None  # each parameter's largest curvature so far (its damping scale)
    converged = not iterate
    steps = 0
    with np.errstate(all="ignore"):
        while iterate and nfev < max_nfev:
            terms, q, r, qty, ew, cost = cur
            beta = _triangular_solve(r, qty)
            Dw = whiten(terms.nonlinear_derivatives(beta), noise)
            J = q @ (q.T @ Dw) - Dw  # d ew / d theta (Kaufman)
            A = J.T @ J
            g = J.T @ ew
            # Moré's scaling (MINPACK's lmder; Moré, LNM 630, 1978): each parameter damped by the
            # largest curvature it has had, floored at SCALE_FLOOR of the largest. Scaled by its
            # curvature of the moment alone, a parameter the cost is flat in (a frequency near
            # 0) is damped by nothing: its steps are rejected until lambda stops every other
            # parameter, and the tiny step that then lowers the cost looks like convergence.
            curvature = np.diag(A)
            largest = curvature if largest is None else np.fmax(largest, curvature)
            scale = np.fmax(largest, SCALE_FLOOR * np.nanmax(largest, initial=0.0))
            scale[scale <= 0] = 1.0
            s2 = cost / max(n - st.n_params, 1)
            accepted = False
            while nfev < max_nfev:
                try:
                    step = -np.linalg.solve(A + lam * np.diag(scale), g)
                except np.linalg.LinAlgError:
                    lam *= 10
                    continue
                new = evaluate(theta + step)
                if new is not None and new[5] <= cost:
                    accepted = True
                    break
                lam *= 10
                if lam > 1e12:
                    break
            if not accepted:
                # no step lowers the cost: at a minimum if the Gauss-Newton step is already tiny
                converged = bool(np.all(np.isfinite(g))) and _small(A, g, s2)
                break
            theta = theta + step
            cur = new
            lam = max(lam / 10, 1e-12)
            steps += 1
            if (float(step @ A @ step) <= STEP_TOL * s2 or cost - new[5] <= 1e-14 * cost
                    or (max_steps is not None and steps >= max_steps)):
                converged = True
                break
    if not converged or not np.all(np.isfinite(theta)):
        raise NotIdentifiable(f"least squares did not converge in {max_nfev} evaluations")
    k = st.n_modes
    # Above the samples' Nyquist frequency a mode is its alias: at the sample times it is the
    # same signal (a mode at the block-mean rate is a slow exponential, not a fast mode whose
    # amplitude the block means' gain would blow up). Fold every omega into [0, pi / dt].
    folded = theta.copy()
    folded[1:2 * k:2] = np.abs(theta[1:2 * k:2])  # however the samples are spaced (gaps too): omega >= 0
    if n > 2 and k:
        dt = (t[-1] - t[0]) / (n - 1)
        if dt > 0 and abs((t[1] - t[0]) - dt) <= 1e-6 * dt:
            band = math.pi / dt
            w = theta[1:2 * k:2]
            # only those outside: inside, the fold is w again but for its rounding (and a refit)
            folded[1:2 * k:2] = np.where((w < 0) | (w > band), np.abs(np.mod(w + band, 2 * band) - band), w)
    flipped = bool(np.any(folded[1:2 * k:2] != theta[1:2 * k:2]) or (st.sustained and theta[2 * k] < 0))
    theta = folded  # (omega -> -omega with b -> -b is the same signal)
    if st.sustained:
        theta[2 * k] = abs(theta[2 * k])
    if flipped:
        cur = evaluate(theta)
    if cur is None:
        raise NotIdentifiable("least squares gave no finite amplitudes")
    terms, q, r, qty, ew, rss = cur
    beta = _triangular_solve(r, qty)
    if not np.all(np.isfinite(beta)):
        raise NotIdentifiable("least squares gave no finite amplitudes")
    D = terms.nonlinear_derivatives(beta)
    Jw = np.concatenate([q @ r, whiten(D, noise)], axis=1)
    dof = n - st.n_params
    bread = inverse_normal(Jw)
    p_white = ljung_box(autocovariance(ew, 20), ew.size, st.n_params)
    cov, kind = rss / dof * bread, "gls"
    if p_white < 1e-3:
        # Residuals still not white: the errors of the nonlinear parameters widened to the
        # Newey-West sandwich's, never narrowed (from few samples the sandwich is biased low).
        nw = newey_west(Jw, ew, bread)
        nl = np.arange(st.n_linear, st.n_params)
        ratio = float(np.max(np.diag(nw)[nl] / np.diag(cov)[nl])) if nl.size else 1.0
        if ratio > 1.0:
            cov, kind = cov * ratio, "newey_west"
    basis = terms.basis()
    residual = y - basis @ beta
    # The noise model's shape is the one given; its scale is what the residuals say.
    s_e = math.sqrt(rss / dof) if dof > 0 else noise.innovation_std
    if noise.innovation_std > 0 and math.isfinite(s_e):
        noise = dataclasses.replace(noise, std=noise.std * s_e / noise.innovation_std, innovation_std=s_e)
    return StructuredFit(st, beta, theta, cov, noise, residual, rss, int(n), int(nfev), kind, p_white,
                         t_range, ew, Jw, np.concatenate([basis, D], axis=1))


def _triangular_solve(r: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(r, b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(r, b, rcond=None)[0]


def _small(A: np.ndarray, g: np.ndarray, s2: float) -> bool:
    try:
        step = np.linalg.lstsq(A, -g, rcond=None)[0]
    except np.linalg.LinAlgError:
        return False
    return float(step @ A @ step) <= 100 * STEP_TOL * s2


@dataclass(frozen=True)
class SinusoidFit:
    """Least-squares fit of ``c + sum of damped modes``; ``modes[i]`` belongs to ``components[i]``."""

    params: np.ndarray
    cov: np.ndarray
    offset: float
    offset_stderr: float
    components: tuple[DampedSinusoid, ...]
    amplitude_stderr: tuple[float, ...]
    modes: tuple[ModeEstimate, ...]
    residual_std: float
    n_samples: int
    nfev: int

    def predict(self, t: np.ndarray) -> np.ndarray:
        return model(np.asarray(t, dtype=float), self.params)


def fit_damped_sinusoids(t: np.ndarray, x: np.ndarray, rates: Sequence[tuple[float, float]], *,
                         noise=None) -> SinusoidFit:
    """Maximum-likelihood fit of an offset plus damped modes started at ``rates``.

    ``t`` are the sample times [s] (gaps allowed, e.g. where NaN samples were dropped, with
    white noise), ``rates`` the starting (sigma [1/s], omega_d [rad/s]) of each mode; amplitudes
    and offset are solved linearly at every step (``fit_structure``). ``noise`` (a
    noise.NoiseModel, default white) prewhitens the fit. Raises NotIdentifiable when the fit
    does not converge within MAX_NFEV evaluations.
    """
    st = Structure(0, len(rates), False)
    f = fit_structure(t, x, np.ravel(rates), st, noise)
    k = st.n_modes
    p = np.empty(1 + 4 * k)
    p[0] = f.beta[0]
    p[1::4], p[2::4] = f.beta[1:1 + 2 * k:2], f.beta[2:2 + 2 * k:2]
    p[3::4], p[4::4] = f.theta[0::2], f.theta[1::2]
    order = _packed_order(st)
    cov = f.cov[np.ix_(order, order)]
    offset, components = unpack(p)
    dof = f.n_samples - p.size
    return SinusoidFit(
        params=p,
        cov=cov,
        offset=offset,
        offset_stderr=math.sqrt(cov[0, 0]),
        components=components,
        amplitude_stderr=tuple(_amplitude_stderr(p, cov, i) for i in range(len(components))),
        modes=mode_estimates(p, cov),
        residual_std=math.sqrt(float(f.residual @ f.residual) / dof),
        n_samples=f.n_samples,
        nfev=f.nfev,
    )


def _amplitude_stderr(p: np.ndarray, cov: np.ndarray, i: int) -> float:
    k = 1 + 4 * i
    a, b = p[k], p[k + 1]
    amp = math.hypot(a, b)
    if amp == 0:
        return math.inf
    g = np.array([a, b]) / amp
    return math.sqrt(max(float(g @ cov[k:k + 2, k:k + 2] @ g), 0.0))


@dataclass(frozen=True)
class LogDecrement:
    """Result of ``log_decrement``.

    ``extrema_t_s``/``extrema_value`` are all refined extrema inside the record; pair ``k`` is
    the peak-to-peak height between extrema ``k`` and ``k+1`` at time ``pair_t_s[k]``; ``used``
    marks the pairs in the regression ``ln(height) = intercept - decrement_half * k``.
    """

    mode: ModeEstimate
    decrement: float  # per full cycle, delta = ln(x_k / x_{k+1 period})
    decrement_stderr: float
    extrema_t_s: np.ndarray
    extrema_value: np.ndarray
    pair_t_s: np.ndarray
    pair_height: np.ndarray
    used: np.ndarray
    intercept: float
    chi2_dof: float


def log_decrement(x: np.ndarray, sample_rate_hz: float, noise_std: float, fd_hint_hz: float,
                  *, min_snr: float = 10.0) -> LogDecrement:
    """Logarithmic decrement from every usable half cycle of a free decay.

    ``noise_std`` is the white-noise standard deviation of ``x`` (it sets the noise floor and
    the weights), ``fd_hint_hz`` a rough damped frequency (from the spectrum) that sets the
    minimum spacing of extrema and the refinement window. A pair is usable while its
    peak-to-peak height is at least ``min_snr`` times its noise; the regression stops at the
    first pair below that. Returns zeta = delta / sqrt(4 pi^2 + delta^2) and f_n, f_d from the
    extremum times (successive extrema of a damped sinusoid are exactly half a damped period
    apart, and their heights fall by exp(-sigma T_d / 2)).
    """
    x = np.asarray(x, dtype=float)
    noise_std = max(noise_std, 1e-9 * float(np.ptp(x)))  # a noiseless record still has weights
    period = sample_rate_hz / fd_hint_hz  # samples
    idx = _alternating_extrema(x, period)
    edge = period / 4
    idx = idx[(idx >= edge) & (idx <= x.size - 1 - edge)]
    half = max(1, int(round(period / 12)))
    t_ext, v_ext, var_t, var_v = _refine_extrema(x, idx, half, noise_std)
    t_ext /= sample_rate_hz
    var_t /= sample_rate_hz**2
    if t_ext.size < 3:
        raise NotIdentifiable(f"only {t_ext.size} extrema away from the record edges")
    h = np.abs(np.diff(v_ext))
    h_var = var_v[:-1] + var_v[1:]
    snr_ok = h >= min_snr * np.sqrt(h_var)
    used = np.zeros(h.size, dtype=bool)
    if snr_ok.any():
        first = int(np.argmax(snr_ok))
        stop = first + (int(np.argmin(snr_ok[first:])) if not snr_ok[first:].all() else h.size - first)
        used[first:stop] = True
    if used.sum() < 2:
        raise NotIdentifiable(f"{int(used.sum())} peak-to-peak pair(s) above {min_snr:g} x noise; need 2")
    k = np.flatnonzero(used)
    # covariance of ln h: var of both extrema on the diagonal, the shared one off it
    C = np.diag(h_var[k] / h[k] ** 2)
    shared = var_v[k[1:]] / (h[k[:-1]] * h[k[1:]])
    C += np.diag(shared, 1) + np.diag(shared, -1)
    X = np.column_stack([np.ones(k.size), -(k - k[0]).astype(float)])
    (intercept, lam), cov_b, chi2_dof = _gls(X, np.log(h[k]), C)
    # damped frequency from the times of the extrema in the used pairs
    e = np.arange(k[0], k[-1] + 2)
    Xt = np.column_stack([np.ones(e.size), (e - e[0]).astype(float)])
    (_, half_period), cov_t, _ = _gls(Xt, t_ext[e], np.diag(var_t[e]))
    fd = 1.0 / (2.0 * half_period)
    var_fd = cov_t[1, 1] / (4.0 * half_period**4)
    sigma, omega = 2.0 * lam * fd, 2.0 * math.pi * fd
    G = np.array([[2.0 * fd, 2.0 * lam], [0.0, 2.0 * math.pi]])
    cov_so = G @ np.diag([cov_b[1, 1], var_fd]) @ G.T
    return LogDecrement(
        mode=ModeEstimate.from_sigma_omega(sigma, omega, cov_so),
        decrement=2.0 * lam,
        decrement_stderr=2.0 * math.sqrt(cov_b[1, 1]),
        extrema_t_s=t_ext,
        extrema_value=v_ext,
        pair_t_s=t_ext[:-1],
        pair_height=h,
        used=used,
        intercept=float(intercept + lam * k[0]),
        chi2_dof=chi2_dof,
    )


def _gls(X: np.ndarray, y: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Generalised least squares with data covariance C; the parameter covariance is scaled by
    chi2/dof when that exceeds 1 (scatter beyond the noise: second modes, nonlinearity)."""
    Ci = np.linalg.inv(C)
    A = X.T @ Ci @ X
    cov = np.linalg.inv(A)
    beta = cov @ X.T @ Ci @ y
    r = y - X @ beta
    dof = y.size - X.shape[1]
    chi2_dof = float(r @ Ci @ r) / dof if dof > 0 else math.nan
    if dof > 0 and chi2_dof > 1.0:
        cov = cov * chi2_dof
    return beta, cov, chi2_dof


def _alternating_extrema(x: np.ndarray, period: float) -> np.ndarray:
    """Indices of maxima and minima at least 0.7 period apart each, merged so they alternate."""
    distance = max(1, int(0.7 * period))
    maxima = peaks(x, distance)
    minima = peaks(-x, distance)
    idx = np.concatenate([maxima, minima])
    kind = np.concatenate([np.ones(maxima.size), -np.ones(minima.size)])
    order = np.argsort(idx)
    out: list[int] = []
    last_kind = 0.0
    v = x.tolist()  # Python floats: the loop indexes single samples
    for i, k in zip(idx[order].tolist(), kind[order].tolist()):
        if k == last_kind:  # two maxima (or minima) in a row: keep the more extreme
            if k * v[i] > k * v[out[-1]]:
                out[-1] = i
            continue
        out.append(i)
        last_kind = k
    return np.array(out, dtype=int)


@functools.lru_cache(maxsize=16)
def _quadratic_window(half: int) -> tuple[np.ndarray, np.ndarray]:
    """(U^T U)^-1 and the least-squares operator (U^T U)^-1 U^T of a quadratic over the samples
    -half..half (U: columns 1, u, u^2): the same for every extremum of a record, made once per
    window (read-only)."""
    u = np.arange(-half, half + 1, dtype=float)
    U = np.column_stack([np.ones_like(u), u, u**2])
    UtU_inv = np.linalg.inv(U.T @ U)
    P = UtU_inv @ U.T
    UtU_inv.flags.writeable = P.flags.writeable = False
    return UtU_inv, P


def _refine_extrema(x: np.ndarray, idx: np.ndarray, half: int, noise_std: float):
    """Vertex time and value of a quadratic fitted over +-half samples around each index, with
    their noise variances (first-order propagation). Times are in samples."""
    UtU_inv, P = _quadratic_window(half)
    idx = idx[(idx >= half) & (idx < x.size - half)]
    windows = x[idx[:, None] + np.arange(-half, half + 1)]
    c0, c1, c2 = P @ windows.T
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(c2 != 0, -c1 / (2 * c2), 0.0)
    vertex = np.clip(vertex, -half, half)
    value = c0 + c1 * vertex + c2 * vertex**2
    g_v = np.stack([np.ones_like(c0), vertex, vertex**2], axis=1)  # d value / d c at the vertex
    with np.errstate(divide="ignore", invalid="ignore"):
        g_t = np.stack([np.zeros_like(c0), -1 / (2 * c2), c1 / (2 * c2**2)], axis=1)
    var_v = noise_std**2 * np.einsum("ij,ij->i", g_v @ UtU_inv, g_v)
    var_t = noise_std**2 * np.einsum("ij,ij->i", g_t @ UtU_inv, g_t)
    return idx + vertex, value, var_t, var_v
