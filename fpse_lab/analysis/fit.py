"""Fit the magnetic-spring engine model to free decays, in the time domain (pure: arrays in,
frozen dataclasses out).

The model is ``engine.simulate`` (thesis eq. 4.2-4.3) started at the fit window's first sample
with the state (x_d, v_d, x_p, v_p) = (0, 0, x_p0, v_p0): the finger of a pluck holds the power
piston still, so nothing has moved the displacer at the release (its only drive from the piston
is the cooler flow). The measured displacement is x_p + offset (the probe's zero). Fitted: the
free engine parameters (names of the registry ``fpse_lab.parameters`` with ``fit=True``) and,
per decay, x_p0, v_p0 and the offset.

Method: ``scipy.optimize.least_squares`` (trust-region reflective, bounds keep damping and
stiffness factors physical) on parameters scaled to O(1) -- each divided by its start value or,
for one starting at zero, by the size at which it matters -- with a forward-difference
Jacobian whose columns are simulated on the nominal run's own step sequence
(``integrate.dop853(steps=...)``), so they are smooth in the parameters. The start is the decay
estimate: the stiffness parameter that is free (gas-stiffness factor, extra stiffness or magnet
strength) is set so that the model's piston mode has the measured natural frequency, then the
load damping so that it has the measured damping ratio; x_p0, v_p0 and the offset come from a
linear least-squares fit of that damped sinusoid to the window (``analysis.decay``).

Signal measurement is analysis's: the noise level is ``spectrum.noise_std``, the frequency of a
window ``spectrum.spectral_peak``, the fit's own decay estimate ``decay.fit_damped_sinusoids``.

Uncertainty and identifiability: cov = s^2 (J^T J)^-1 with s^2 = RSS / (n - k) (Gauss-Newton
linearisation, white noise), from the SVD of the column-scaled Jacobian; the correlation
matrix follows. For each engine parameter the fit reports its relative standard error and its
variance inflation (the diagonal of (J_s^T J_s)^-1 with unit columns: how many times its variance
exceeds what it would be if the other parameters were known). Parameters the data cannot
separate are reported as such and not as numbers:

- a pair with |corr| > 0.98 (for example a magnet strength and the gas-stiffness factor: the
  decay sees only the piston's total stiffness, which is then reported instead, with its
  standard error);
- a direction of J^T J with a relative singular value below 1e-6 (a parameter the decay carries
  no information on).

A separable parameter whose standard error exceeds a fifth of its size is flagged
``poorly_determined``; its size is max(|value|, the size at which it matters to the decay: a
damping ratio of 0.01 at 1 Hz for f_l, f_c A^2 comparable with f_l for the cubic damping, ...), so a
parameter fitted near zero is judged by how tightly the decay bounds it. A small-amplitude decay of a linear oscillator carries two numbers
(natural frequency and damping ratio); only the amplitude dependence of the decay can separate
more than one stiffness and one damping parameter (cubic damping, head loss).

A magnet strength is the factor on M^2 R^4 (eq. 4.38): M and R are never separable, the fit
identifies only that product. The displacer is fixed at rest at the start: its state is not
identifiable from the piston's displacement alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import brentq, least_squares

from ..model import engine, integrate, linear
from ..model.engine import EngineParams
from ..parameters import PARAMETERS
from .decay import fit_damped_sinusoids, linear_amplitudes
from .modal import NotIdentifiable
from .spectrum import noise_std, spectral_peak

RTOL = 1e-8  # integration tolerances of the fit: far below any probe's noise (um)
ATOL = (1e-11, 1e-9, 1e-11, 1e-9)
CORRELATED = 0.98
SINGULAR = 1e-6  # relative singular value of the scaled Jacobian below which a direction is unidentified
POORLY = 0.2  # relative standard error above which a (separable) parameter is flagged poorly determined
STIFFNESS = ("gas_stiffness_factor", "extra_stiffness", "piston_magnet_strength")
DAMPING = ("linear_damping", "cubic_damping", "head_loss")


@dataclass(frozen=True)
class Parameter:
    """How a fit parameter (a registry entry with ``fit=True``) maps onto EngineParams."""

    name: str
    unit: str
    get: Callable[[EngineParams], float]
    set: Callable[[EngineParams, float], EngineParams]
    lower: float
    description: str


def parameters(base: EngineParams, factors: Mapping[str, float] | None = None) -> dict[str, Parameter]:
    """The fit parameters of the registry for an engine.

    ``factors`` gives the setup's value of each ``mapping="factor"`` parameter (a magnet's
    ``strength_factor``, default 1): the fitted value is relative to the same constant, so a
    fitted 1.0 means the setup's B0 and R as they are.
    """
    factors = dict(factors or {})
    out = {}
    for name, reg in PARAMETERS.items():
        if not reg.fit:
            continue
        unit = getattr(base, reg.field) / factors.get(name, 1.0) if reg.mapping == "factor" else 1.0

        def get(p, f=reg.field, u=unit):
            return getattr(p, f) / u

        def set_(p, v, f=reg.field, u=unit):
            return replace(p, **{f: u * v})

        out[name] = Parameter(name, reg.unit, get, set_, reg.lower, f"{reg.description} ({reg.setup_key})")
    return out


# --- the model -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Decay:
    """One decay window: times from its first sample (s), displacement samples (m), start state."""

    t: np.ndarray
    x: np.ndarray
    label: str = ""
    x_p0: float | None = None
    v_p0: float | None = None
    offset: float | None = None


def simulate_piston(p: EngineParams, t: np.ndarray, x_p0: float, v_p0: float, steps=None) -> integrate.Solution:
    """The piston displacement of ``engine`` from rest of the displacer, at times ``t``."""
    fun = engine.make_fast_rhs(p)
    return integrate.dop853(fun, t, (0.0, 0.0, x_p0, v_p0), RTOL, ATOL, vfun=engine.make_vector_rhs(p), steps=steps)


def piston_mode(p: EngineParams) -> linear.Mode | None:
    """The linearised engine's piston mode."""
    return next((m for m in linear.modes(p) if m.name == "piston"), None)


# --- start values ----------------------------------------------------------------------------

def start_values(p: EngineParams, free: Sequence[str], params: dict[str, Parameter], fn_hz: float | None,
                 zeta: float | None) -> EngineParams:
    """Set the free stiffness parameter to the measured natural frequency and the load damping
    to the measured damping ratio (the piston mode of the linearised engine)."""
    if fn_hz is None or not math.isfinite(fn_hz) or fn_hz <= 0:
        return p
    k_name = next((n for n in STIFFNESS if n in free), None)
    if k_name is not None:
        par = params[k_name]

        def mismatch(v):
            m = piston_mode(par.set(p, v))
            return (m.natural_frequency_hz if m and m.oscillatory else 0.0) - fn_hz

        v0 = par.get(p)
        lo, hi = (max(par.lower, v0 - 1000.0), v0 + 1000.0) if k_name == "extra_stiffness" else (
            max(par.lower, 1e-3 * max(v0, 1e-3)), 1e3 * max(v0, 1e-3))
        try:
            if mismatch(lo) * mismatch(hi) < 0:
                p = par.set(p, brentq(mismatch, lo, hi, xtol=1e-10, rtol=1e-10))
        except (ValueError, ZeroDivisionError):
            pass
    if "linear_damping" in free and zeta is not None and math.isfinite(zeta):
        for _ in range(3):  # f_l = 2 zeta omega_n m_p, corrected for the coupling
            m = piston_mode(p)
            if m is None:
                break
            wn = 2 * math.pi * m.natural_frequency_hz
            p = replace(p, f_l=max(0.0, p.f_l + 2 * p.m_p * wn * (zeta - m.damping_ratio)))
    return p


def _rates(fn_hz: float, zeta: float) -> tuple[float, float]:
    """(sigma, omega_d) of a mode with natural frequency ``fn_hz`` and damping ratio ``zeta``."""
    wn = 2 * math.pi * fn_hz
    zeta = min(max(zeta, -0.99), 0.99)
    return zeta * wn, wn * math.sqrt(1 - zeta * zeta)


def sinusoid_state(t: np.ndarray, x: np.ndarray, fn_hz: float, zeta: float) -> tuple[float, float, float]:
    """(x0, v0, offset) of x = c + e^(-sigma t)(a cos w t + b sin w t) for a known mode, by linear least squares."""
    sigma, wd = _rates(fn_hz, zeta)
    good = np.isfinite(x)
    c, a, b, _, _ = linear_amplitudes(t[good], x[good], [(sigma, wd)])
    return float(a), float(-sigma * a + wd * b), float(c)


def window_noise(x: np.ndarray, fs: float) -> float:
    """White-noise std of a window (``spectrum.noise_std`` on its finite samples; 0 if too short)."""
    x = x[np.isfinite(x)]
    try:
        return noise_std(x, 0.0, fs)
    except NotIdentifiable:
        return 0.0


def peak_frequency(x: np.ndarray, fs: float, min_hz: float = 0.3) -> float:
    """Frequency (Hz) of the strongest spectral line of ``x`` above ``min_hz`` (``spectrum.spectral_peak``)."""
    x = x[np.isfinite(x)]
    if x.size < 16:
        return math.nan
    try:
        return spectral_peak(x, fs, 0.0, min_hz=max(min_hz, 2.0 * fs / x.size)).freq_hz
    except NotIdentifiable:
        return math.nan


def window_end(x: np.ndarray, fs: float, noise: float, settle_s: float = 1.0, period_s: float | None = None) -> int:
    """Samples of a decay worth fitting: until it has sunk into the noise (the std over blocks of
    a period falls below 4 noise), plus ``settle_s`` of that quiet, and never past where the
    signal rises again (the finger of the next pluck)."""
    if period_s is None:
        f0 = peak_frequency(x[: int(3 * fs)], fs)
        period_s = 1.0 / f0 if f0 > 0 else 0.1
    block = max(16, int(max(0.1, period_s) * fs))
    n = x.size // block
    if n < 2:
        return x.size
    std = np.nanstd(x[:n * block].reshape(n, block), axis=1)
    loud = std > 4.0 * max(noise, 1e-300)
    quiet = np.where(~loud[1:])[0]
    if quiet.size == 0:
        return x.size
    k = quiet[0] + 1
    again = np.where(loud[k:])[0]
    end = (k + again[0]) * block if again.size else x.size
    return int(min(end, (k + 1) * block + int(settle_s * fs), x.size))


def damped_sinusoid(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(fn_hz, zeta) of the dominant damped mode: spectral peak, then ``decay.fit_damped_sinusoids``
    from three damping ratios (0.02, 0.1, 0.3), the best fit kept. NaN, NaN if none converges."""
    good = np.isfinite(x)
    t, x = t[good], x[good]
    if x.size < 16:
        return math.nan, math.nan
    f0 = peak_frequency(x, 1.0 / float(np.median(np.diff(t))))
    if not math.isfinite(f0):
        return math.nan, math.nan
    best = None
    for z0 in (0.02, 0.1, 0.3):
        try:
            fit = fit_damped_sinusoids(t - t[0], x, [_rates(f0, z0)])
        except (NotIdentifiable, np.linalg.LinAlgError, ValueError, FloatingPointError):
            continue
        if best is None or fit.residual_std < best.residual_std:
            best = fit
    if best is None:
        return math.nan, math.nan
    return best.modes[0].fn_hz, best.modes[0].zeta


# --- the fit ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FitResult:
    """A fit of the engine to one or more decays (engine parameters shared, a state per decay)."""

    names: list[str]  # fitted engine parameters, then x_p0[i], v_p0[i], offset[i] per decay
    values: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    start: np.ndarray
    params: EngineParams  # the fitted engine
    r2: float
    residual_rms: float
    residual_std: float  # s = sqrt(RSS / (n - k))
    n_samples: int
    nfev: int
    njev: int
    success: bool
    message: str
    not_separable: dict[str, str]  # name -> reason
    combinations: list[dict]
    singular_values: np.ndarray  # relative singular values of the scaled Jacobian (all fitted quantities)
    per_decay: list[dict]
    variance_inflation: np.ndarray  # per fitted quantity: (J_s^T J_s)^-1 diagonal, unit columns (1 = independent)
    engine_singular_values: np.ndarray  # relative singular values of the engine parameters' columns alone
    model: tuple[np.ndarray, ...]  # the fitted displacement (x_p + offset) at each decay's times
    scales: np.ndarray  # per fitted quantity, the size at which it matters to these decays (the fit's scaling)

    def relative_stderr(self, i: int) -> float:
        """stderr of quantity ``i`` relative to max(|value|, the size at which it matters): a parameter
        fitted near 0 (a cubic damping) is judged by how well it is bounded, not by its ratio to 0."""
        return float(self.stderr[i] / max(abs(self.values[i]), self.scales[i]))


class _Model:
    """Residuals and their Jacobian for decays sharing the engine parameters."""

    def __init__(self, base: EngineParams, free: list[str], params: dict[str, Parameter], decays: list[Decay],
                 scales: np.ndarray):
        self.base, self.free, self.params, self.decays, self.scales = base, free, params, decays, scales
        self.k = len(free)
        self.cache: tuple[bytes, list] | None = None
        self.nfev = 0

    def engine(self, phys: np.ndarray) -> EngineParams:
        p = self.base
        for name, v in zip(self.free, phys):
            p = self.params[name].set(p, float(v))
        return p

    def split(self, x: np.ndarray):
        v = x * self.scales
        return v[:self.k], v[self.k:].reshape(-1, 3)

    def _run(self, x: np.ndarray, steps=None):
        phys, states = self.split(x)
        p = self.engine(phys)
        out = []
        for d, (x0, v0, off) in zip(self.decays, states):
            sol = simulate_piston(p, d.t, x0, v0, None if steps is None else steps[len(out)])
            self.nfev += 1
            out.append((sol, sol.y[2] + off))
        return out

    def nominal(self, x: np.ndarray):
        key = x.tobytes()
        if self.cache is None or self.cache[0] != key:
            self.cache = (key, self._run(x))
        return self.cache[1]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        try:
            runs = self.nominal(x)
        except RuntimeError:
            return np.concatenate([np.full(d.x.size, 1e3 * (np.nanstd(d.x) + 1e-9)) for d in self.decays])
        return np.concatenate([np.nan_to_num(m - d.x, nan=0.0) for (_, m), d in zip(runs, self.decays)])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        runs = self.nominal(x)
        steps = [sol.steps for sol, _ in runs]
        sizes = [d.x.size for d in self.decays]
        rows = np.cumsum([0] + sizes)
        jac = np.zeros((rows[-1], x.size))
        for i in range(x.size):
            h = 1e-6 * max(abs(x[i]), 1.0)
            xp = x.copy()
            xp[i] += h
            if i < self.k:  # an engine parameter: every decay
                try:
                    pert = self._run(xp, steps)
                except RuntimeError:
                    continue
                for j, ((_, m0), (_, m1)) in enumerate(zip(runs, pert)):
                    jac[rows[j]:rows[j + 1], i] = (m1 - m0) / h
                continue
            j, which = divmod(i - self.k, 3)
            if which == 2:  # offset
                jac[rows[j]:rows[j + 1], i] = self.scales[i]
                continue
            phys, states = self.split(xp)
            x0, v0, off = states[j]
            sol = simulate_piston(self.engine(phys), self.decays[j].t, x0, v0, steps[j])
            self.nfev += 1
            jac[rows[j]:rows[j + 1], i] = (sol.y[2] + off - runs[j][1]) / h
        for j, d in enumerate(self.decays):  # missing samples carry no residual
            bad = ~np.isfinite(d.x)
            jac[rows[j]:rows[j + 1]][bad] = 0.0
        return jac


def _scale_of(name: str, value: float, p: EngineParams, amplitude: float) -> float:
    """The size at which a parameter matters to a decay of this amplitude (never below it)."""
    natural = {
        "linear_damping": 0.01 * 2 * p.m_p * 2 * math.pi,  # zeta 0.01 at 1 Hz
        "cubic_damping": max(p.f_l, 1e-3) / max(amplitude, 1e-6) ** 2,  # f_c A^2 comparable with f_l
        "extra_stiffness": max(abs(float(engine.linear_stiffness(p)[1, 1])), 1.0),
        "head_loss": 0.05,
    }.get(name, 0.01)
    return max(abs(value), natural) if math.isfinite(value) else natural


def fit_decays(base: EngineParams, decays: list[Decay], free: Sequence[str], params: dict[str, Parameter],
               start: EngineParams | None = None, max_nfev: int = 60) -> FitResult:
    """Fit ``free`` engine parameters (shared) and each decay's (x_p0, v_p0, offset) together."""
    free = list(free)
    unknown = [n for n in free if n not in params]
    if unknown:
        raise ValueError(f"unknown fit parameter(s) {', '.join(unknown)} (one of {', '.join(params)})")
    start = base if start is None else start
    amplitude = max(float(np.nanmax(np.abs(d.x - np.nanmedian(d.x)))) for d in decays)
    phys0 = np.array([params[n].get(start) for n in free], dtype=float)
    names = list(free)
    x0, scales, lower, upper = [], [], [], []
    for n, v in zip(free, phys0):
        s = _scale_of(n, v, start, amplitude)
        scales.append(s)
        x0.append(v / s)
        lower.append(params[n].lower / s)
        upper.append(math.inf)
    m = piston_mode(start)
    w = 2 * math.pi * (m.natural_frequency_hz if m else 1.0)
    for i, d in enumerate(decays):
        xs = max(amplitude, 1e-9)
        for n, v, s in ((f"x_p0[{i}]", d.x_p0, xs), (f"v_p0[{i}]", d.v_p0, w * xs), (f"offset[{i}]", d.offset, xs)):
            names.append(n)
            scales.append(s)
            x0.append((v or 0.0) / s)
            lower.append(-math.inf)
            upper.append(math.inf)
    scales = np.array(scales)
    x0 = np.clip(np.array(x0), np.array(lower), np.array(upper))
    model = _Model(base, free, params, decays, scales)
    sol = least_squares(model.residuals, x0, jac=model.jacobian, bounds=(lower, upper), method="trf",
                        x_scale=1.0, max_nfev=max_nfev, xtol=1e-10, ftol=1e-12, gtol=1e-10)
    x = sol.x
    r = model.residuals(x)
    jac = model.jacobian(x)
    data = np.concatenate([d.x for d in decays])
    good = np.isfinite(data)
    n, k = int(good.sum()), x.size
    rss = float(np.sum(r[good] ** 2))
    tss = float(np.sum((data[good] - np.mean(data[good])) ** 2))
    s2 = rss / max(n - k, 1)
    # Scaled Jacobian with unit columns for the conditioning; its SVD gives the covariance.
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    js = jac / norms
    _, sv, vt = np.linalg.svd(js, full_matrices=False)
    rel = sv / sv[0] if sv.size and sv[0] > 0 else np.zeros_like(sv)
    keep = rel > SINGULAR
    not_sep: dict[str, str] = {}
    for idx in np.where(~keep)[0]:  # unidentified directions: the parameters that load on them
        for i in np.where(np.abs(vt[idx]) > 0.3)[0]:
            not_sep.setdefault(names[i], f"the decay carries no information on it (relative singular value "
                                         f"{rel[idx]:.1e} of the scaled Jacobian)")
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]  # pseudo-inverse of js^T js
    cov_scaled = s2 * inv / np.outer(norms, norms)
    cov = cov_scaled * np.outer(scales, scales)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr[~np.isfinite(corr)] = 0.0
    np.fill_diagonal(corr, 1.0)
    values = x * scales
    combos = []
    for i in range(len(free)):
        for j in range(i + 1, len(free)):
            if abs(corr[i, j]) > CORRELATED:
                why = f"correlated with {names[j]} (corr {corr[i, j]:+.3f})"
                not_sep.setdefault(names[i], why)
                not_sep.setdefault(names[j], f"correlated with {names[i]} (corr {corr[i, j]:+.3f})")
    p_fit = model.engine(values[:len(free)])
    stiff = [n for n in free if n in STIFFNESS or n == "displacer_magnet_strength"]
    if any(n in not_sep for n in stiff):
        combos.append(_combination("piston_total_stiffness_n_per_m", "the piston's total linear stiffness "
                                   "k_mag + phi A_p P_m a + k_x: what the decay's frequency measures",
                                   lambda p: float(engine.linear_stiffness(p)[1, 1]), model, values, cov))
    damp = [n for n in free if n in DAMPING]
    if any(n in not_sep for n in damp):
        a2 = 0.5 * amplitude**2
        combos.append(_combination("piston_effective_damping_n_s_per_m", "f_l + f_c A^2/4 at the start amplitude A "
                                   f"({amplitude:.3g} m): the decay rate it measures",
                                   lambda p: p.f_l + p.f_c * a2 / 2, model, values, cov))
    if "piston_magnet_strength" in free:
        combos.append({"name": "piston_M2R4_factor", "description": "M and R of eq. 4.38 enter only as M^2 R^4: "
                       "piston_magnet_strength is that product relative to the setup's B0, R; M and R are not separable",
                       "value": None if "piston_magnet_strength" in not_sep else float(values[free.index("piston_magnet_strength")]),
                       "stderr": None if "piston_magnet_strength" in not_sep else float(se[free.index("piston_magnet_strength")])})
    per = []
    rows = np.cumsum([0] + [d.x.size for d in decays])
    for j, d in enumerate(decays):
        rj, xj = r[rows[j]:rows[j + 1]], d.x
        g = np.isfinite(xj)
        per.append({"label": d.label, "n_samples": int(g.sum()), "duration_s": float(d.t[-1] - d.t[0]),
                    "residual_rms": float(np.sqrt(np.mean(rj[g] ** 2))),
                    "r2": float(1 - np.sum(rj[g] ** 2) / np.sum((xj[g] - xj[g].mean()) ** 2))})
    vif = np.diag(inv)
    k_eng = len(free)
    if k_eng:
        sv_e = np.linalg.svd(js[:, :k_eng], compute_uv=False)
        rel_e = sv_e / sv_e[0] if sv_e[0] > 0 else np.zeros_like(sv_e)
    else:
        rel_e = np.zeros(0)
    try:
        curves = tuple(m for _, m in model.nominal(x))
    except RuntimeError:  # integrate.IntegrationError: the fitted engine cannot be simulated
        curves = tuple(np.full(d.x.size, np.nan) for d in decays)
    return FitResult(names, values, se, corr, x0 * scales, p_fit, 1 - rss / tss if tss > 0 else math.nan,
                     math.sqrt(rss / n), math.sqrt(s2), n, model.nfev, int(sol.njev or 0), bool(sol.success),
                     str(sol.message), not_sep, combos, rel, per, vif, rel_e, curves, scales)


def _combination(name: str, description: str, fn: Callable[[EngineParams], float], model: _Model, values: np.ndarray,
                 cov: np.ndarray) -> dict:
    """A function of the engine parameters with its standard error (delta method)."""
    k = model.k
    v0 = fn(model.engine(values[:k]))
    grad = np.zeros(values.size)
    for i in range(k):
        h = 1e-6 * max(abs(values[i]), 1e-9)
        vp = values.copy()
        vp[i] += h
        grad[i] = (fn(model.engine(vp[:k])) - v0) / h
    var = float(grad @ cov @ grad)
    return {"name": name, "description": description, "value": v0, "stderr": math.sqrt(var) if var >= 0 else None}
