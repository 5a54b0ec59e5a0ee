"""Chapter-3 reduced gas-spring model of the free-piston Stirling engine (Ulusoy's engine plus a
spring on the power piston).

Everything here is nondimensional, as in the thesis: displacements in units of half the piston
stroke ``l_p / 2`` (eq. A.7-A.8) and time ``tau = omega_design * t`` with the design frequency
of Appendix A (30 Hz, so ``omega_design = 2 pi 30 rad/s``, eq. A.17-A.18).  A nondimensional
angular frequency ``Omega`` (rad per unit tau) is therefore ``Omega * 30`` Hz.

State ``x = (x1, x2, x3, x4) = (x_d, xdot_d, x_p, xdot_p)`` (eq. 3.2-3.5).  The model is
eq. 3.11 (eq. 3.1/3.8 plus the cubic spring of eq. 3.10)::

    x1' = x2
    x2' = k1 x1 + c1 x2 + k2 x3 + c2 x4 + eps1 HOT1 + eps2 HOT2
    x3' = x4
    x4' = k3 x1 + (k4 - kp/m_p) x3 + (fl/m_p) x4 - (fc/m_p) x3^2 x4 + eps3 HOT3 - kc x3^3

Choices made where the thesis is ambiguous (see docs/gas_spring.md):

* **Coefficients.**  Appendix C's Matlab uses the unrounded Jacobian entries
  (k1, c1, k2, c2 = -.389, -1.598, -1.302, 1.182; k3 = 0.614, k4 = -1.056, m_p = 0.257);
  eq. 3.8 prints them rounded (-0.38, -1.60, -1.30, 1.20; 0.62, -1.06, 0.26).  Both are
  available (``coefficients="appendix_c"`` is the default, ``"eq_3_8"`` the rounded set).
* **Cubic spring.**  ``-kc x3^3`` enters exactly as printed in eq. 3.11, *not* divided by
  m_p (unlike ``kp/m_p``).  Dividing by 0.26 does not give the thesis's Fig. 3.7 amplitudes
  either (1.47 / 2.00 instead of 2.82 / 3.89).
* **Pressure loss.**  The printed polynomial Delta P (section 3, after eq. 3.7) is *not* added
  to the equations a second time.  Its linear part, times A_d/m_d (eq. A.26), is already the
  velocity column of the Jacobian: c1 / (-0.028) = 57.1 and c2 / 0.021 = 56.3, and the
  displacer equation has no other velocity dependence (F and P_s depend on positions only).
  Its cubic part, times the same factor (51-57 with the printed rounding), is HOT1.  So
  ``eps1`` switches the nonlinear pressure loss and ``HOT1`` is how it enters.
  :func:`pressure_loss` evaluates the printed polynomial for reference only.

The limit cycles, spectra and amplitude maps of section 3.2 are measured on these simulations
in ``fpse_lab.analysis.limit_cycle`` (with analysis's spectral peak); figures are in
``fpse_lab.plots.gas_spring``. Pure functions, small frozen dataclasses out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from .hopf import find_crossings
from .integrate import IntegrationError

__all__ = [
    "DESIGN_FREQUENCY_HZ",
    "Coefficients",
    "COEFFICIENTS",
    "PRESSURE_LOSS_COEFFS",
    "HOT1_COEFFS",
    "HOT2_COEFFS",
    "HOT3_COEFFS",
    "get_coefficients",
    "jacobian",
    "eigenvalues",
    "root_locus",
    "HopfPoint",
    "hopf_point",
    "pressure_loss",
    "hot1",
    "hot2",
    "hot3",
    "rhs",
    "simulate",
    "window_times",
    "simulate_grid",
    "to_hz",
]

#: Design frequency of Ulusoy's engine (Appendix A); nondimensional time is omega_design * t.
DESIGN_FREQUENCY_HZ = 30.0


@dataclass(frozen=True)
class Coefficients:
    """Linear coefficients of eq. 3.8/3.9 (row 2: k1 c1 k2 c2; row 4: k3 0 k4; mass m_p)."""

    name: str
    k1: float
    c1: float
    k2: float
    c2: float
    k3: float
    k4: float
    m_p: float


#: The two coefficient sets: Appendix C's Matlab (unrounded) and eq. 3.8 (rounded).
COEFFICIENTS: dict[str, Coefficients] = {
    "appendix_c": Coefficients("appendix_c", -0.389, -1.598, -1.302, 1.182, 0.614, -1.056, 0.257),
    "eq_3_8": Coefficients("eq_3_8", -0.38, -1.60, -1.30, 1.20, 0.62, -1.06, 0.26),
}

# Polynomials as {(power of x_a, power of x_b): coefficient}.
#: Printed pressure-loss polynomial (chapter 3, after eq. 3.7), powers of (x2, x4).
PRESSURE_LOSS_COEFFS = {
    (1, 0): -0.028, (3, 0): -0.511, (0, 1): 0.021,
    (2, 1): 1.197, (1, 2): -0.979, (0, 3): 0.269,
}
#: HOT1 of eq. 3.8 (nonlinear pressure loss in the displacer equation), powers of (x2, x4).
HOT1_COEFFS = {(3, 0): -26.21, (2, 1): 66.38, (1, 2): -53.21, (0, 3): 15.31}
#: HOT2 of eq. 3.8 (nonlinear Schmidt pressure and gas spring, displacer), powers of (x1, x3).
HOT2_COEFFS = {
    (2, 0): 0.002, (3, 0): -0.001, (1, 1): -0.007, (2, 1): -0.002,
    (0, 2): -0.006, (1, 2): -0.003, (0, 3): -0.002,
}
#: HOT3 of eq. 3.8 (nonlinear Schmidt pressure, power piston), powers of (x1, x3).
HOT3_COEFFS = {
    (2, 0): 0.025, (3, 0): -0.004, (1, 1): -0.085, (2, 1): -0.02,
    (0, 2): -0.074, (1, 2): -0.035, (0, 3): -0.02,
}


def _poly(coeffs: dict[tuple[int, int], float], a, b):
    out = 0.0
    for (i, j), c in coeffs.items():
        out = out + c * a**i * b**j
    return out


def pressure_loss(x2, x4):
    """The printed nondimensional pressure-loss polynomial Delta P(x2, x4) (chapter 3).

    For reference only: its linear part is already in the Jacobian (c1, c2) and its cubic part
    is HOT1 (both times A_d/m_d, eq. A.26), so the model does not add it again.
    """
    return _poly(PRESSURE_LOSS_COEFFS, x2, x4)


def hot1(x2, x4):
    """HOT1 of eq. 3.8: cubic pressure-loss terms in the displacer equation."""
    return _poly(HOT1_COEFFS, x2, x4)


def hot2(x1, x3):
    """HOT2 of eq. 3.8: higher-order Schmidt-pressure and gas-spring terms (displacer)."""
    return _poly(HOT2_COEFFS, x1, x3)


def hot3(x1, x3):
    """HOT3 of eq. 3.8: higher-order Schmidt-pressure terms (power piston)."""
    return _poly(HOT3_COEFFS, x1, x3)


def get_coefficients(coefficients: str | Coefficients = "appendix_c") -> Coefficients:
    """Return a :class:`Coefficients` set by name (``"appendix_c"`` or ``"eq_3_8"``)."""
    if isinstance(coefficients, Coefficients):
        return coefficients
    try:
        return COEFFICIENTS[coefficients]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown coefficient set {coefficients!r}; use one of {sorted(COEFFICIENTS)}"
        ) from None


def to_hz(omega, design_frequency_hz: float = DESIGN_FREQUENCY_HZ):
    """Nondimensional angular frequency Omega -> Hz.

    Time is scaled by the design angular frequency (tau = 2 pi f_design t, eq. A.17-A.18), so
    x = sin(Omega tau) oscillates at Omega * 2 pi f_design rad/s, i.e. Omega * f_design Hz.
    """
    if np.ndim(omega):
        return np.asarray(omega, dtype=float) * design_frequency_hz
    return float(omega) * design_frequency_hz


# --------------------------------------------------------------------------- linear analysis


def jacobian(kp: float = 0.0, fl: float = 0.0, coefficients: str | Coefficients = "appendix_c") -> np.ndarray:
    """Jacobian of eq. 3.11 at the origin, eq. 3.9 (4x4).

    ``kp`` is the nondimensional linear spring (eq. 3.6, A.25) and ``fl`` the linear load
    (eq. 3.7, A.23; negative values take energy out).  The cubic terms (fc, kc, HOT1-3) do
    not contribute at the origin.
    """
    c = get_coefficients(coefficients)
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [c.k1, c.c1, c.k2, c.c2],
            [0.0, 0.0, 0.0, 1.0],
            [c.k3, 0.0, c.k4 - kp / c.m_p, fl / c.m_p],
        ]
    )


def eigenvalues(kp: float = 0.0, fl: float = 0.0, coefficients: str | Coefficients = "appendix_c") -> np.ndarray:
    """Eigenvalues of eq. 3.9, sorted by real part then imaginary part (the last pair is the
    one with the largest real part, i.e. the pair that crosses at a Hopf point)."""
    return np.sort_complex(np.linalg.eigvals(jacobian(kp, fl, coefficients)))


def root_locus(
    vary: str,
    values: Sequence[float],
    kp: float = 0.0,
    fl: float = 0.0,
    coefficients: str | Coefficients = "appendix_c",
) -> np.ndarray:
    """Eigenvalues of eq. 3.9 as ``vary`` ("fl" or "kp") runs over ``values`` (Fig. 3.2-3.4).

    Returns a complex array of shape (len(values), 4), each row sorted as in
    :func:`eigenvalues`.  The other parameter is held at the given ``kp`` / ``fl``.
    """
    _check_vary(vary)
    values = np.atleast_1d(np.asarray(values, dtype=float))
    out = np.empty((values.size, 4), dtype=complex)
    for i, v in enumerate(values):
        args = {"kp": kp, "fl": fl, vary: float(v)}
        out[i] = eigenvalues(args["kp"], args["fl"], coefficients)
    return out


def _check_vary(vary: str) -> None:
    if vary not in ("fl", "kp"):
        raise ValueError(f"vary must be 'fl' or 'kp', not {vary!r}")


@dataclass(frozen=True)
class HopfPoint:
    """A crossing of the imaginary axis by a pair of eigenvalues of eq. 3.9.

    ``crossing_speed`` is d(Re lambda)/d(parameter) of the crossing pair (condition iii).
    The three booleans are the Hopf conditions of section 3.1 (Nayfeh and Balachandran):
    (i) an equilibrium at the origin, (ii) exactly one purely imaginary pair with all other
    eigenvalues off the imaginary axis, (iii) nonzero crossing speed.
    """

    parameter: str
    value: float
    kp: float
    fl: float
    eigenvalue: complex
    omega: float
    other_eigenvalues: tuple[complex, ...]
    crossing_speed: float
    equilibrium_at_origin: bool
    one_imaginary_pair: bool
    transversal: bool
    coefficients: str

    @property
    def is_hopf(self) -> bool:
        """All three conditions of section 3.1 hold."""
        return self.equilibrium_at_origin and self.one_imaginary_pair and self.transversal

    @property
    def frequency_hz(self) -> float:
        """Linear frequency at the crossing in Hz (design frequency of Appendix A)."""
        return float(to_hz(self.omega))


def _max_real(vary: str, value: float, kp: float, fl: float, coefficients) -> float:
    args = {"kp": kp, "fl": fl, vary: value}
    return float(np.max(np.linalg.eigvals(jacobian(args["kp"], args["fl"], coefficients)).real))


def hopf_point(
    vary: str = "fl",
    kp: float = 0.0,
    fl: float = 0.0,
    bracket: tuple[float, float] | None = None,
    coefficients: str | Coefficients = "appendix_c",
    xtol: float = 1e-13,
    axis_tol: float = 1e-8,
) -> HopfPoint:
    """Find where the critical eigenvalue pair of eq. 3.9 crosses the imaginary axis (sec. 3.1).

    ``vary`` ("fl" or "kp") is solved for within ``bracket`` (default (-1, 0) for fl and (0, 1)
    for kp, the ranges of Fig. 3.2-3.4) by the project's one crossing finder
    (``hopf.find_crossings``: Brent's method on the largest real part of the oscillatory
    eigenvalues); the other parameter is fixed at the given value. Raises ValueError when no
    pair crosses within the bracket. The crossing speed (condition iii) is the eigenvalue
    derivative (w^H dJ/d alpha v)/(w^H v) with the left and right eigenvectors (dJ/dfl = 1/m_p,
    dJ/dkp = -1/m_p at entry (4, 4)/(4, 3)). ``axis_tol`` is how close to the imaginary axis a
    real part counts as zero for condition (ii); ``xtol`` is the tolerance on the parameter.
    """
    _check_vary(vary)
    c = get_coefficients(coefficients)
    if bracket is None:
        bracket = (-1.0, 0.0) if vary == "fl" else (0.0, 1.0)
    lo, hi = float(bracket[0]), float(bracket[1])

    def jac(v: float) -> np.ndarray:
        return jacobian(kp, v, c) if vary == "fl" else jacobian(v, fl, c)

    crossings = find_crossings(jac, sorted((lo, hi)), xtol=xtol)
    if not crossings:
        fixed = f"kp={kp}" if vary == "fl" else f"fl={fl}"
        raise ValueError(
            f"no crossing of the imaginary axis for {vary} in [{lo}, {hi}] at {fixed} "
            f"({c.name} coefficients): the largest real part is {_max_real(vary, lo, kp, fl, c):+.4g} at "
            f"{vary}={lo} and {_max_real(vary, hi, kp, fl, c):+.4g} at {vary}={hi}; widen or move the bracket"
        )
    cross = crossings[0]
    kp_c, fl_c = (kp, cross.value) if vary == "fl" else (cross.value, fl)
    J = jac(cross.value)
    lam = np.linalg.eigvals(J)
    order = np.argsort(-lam.real, kind="stable")
    pair, rest = lam[order[:2]], lam[order[2:]]  # critical pair = largest real parts
    crit = cross.eigenvalue
    # (ii): the critical pair is a complex-conjugate pair on the axis, the others are off it
    one_pair = bool(
        crit.imag > axis_tol
        and np.allclose(pair.imag.min(), -crit.imag, rtol=1e-8, atol=axis_tol)
        and np.all(np.abs(pair.real) < axis_tol)
        and np.all(np.abs(rest.real) > axis_tol)
    )
    # (i): the origin is an equilibrium of the full nonlinear model, and an isolated one
    f0 = rhs(0.0, np.zeros(4), kp=kp_c, kc=1.0, fl=fl_c, fc=1.0, eps=(1, 1, 1), coefficients=c)
    equilibrium = bool(np.all(f0 == 0.0) and abs(np.linalg.det(J)) > 1e-12)
    return HopfPoint(
        parameter=vary,
        value=cross.value,
        kp=float(kp_c),
        fl=float(fl_c),
        eigenvalue=crit,
        omega=cross.omega,
        other_eigenvalues=cross.others,
        crossing_speed=cross.speed,
        equilibrium_at_origin=equilibrium,
        one_imaginary_pair=one_pair,
        transversal=bool(abs(cross.speed) > 1e-9),
        coefficients=c.name,
    )


# --------------------------------------------------------------------------- time response


def rhs(t, x, kp=0.0, kc=0.0, fl=0.0, fc=0.0, eps=(0.0, 0.0, 0.0), coefficients: str | Coefficients = "appendix_c"):
    """Right-hand side of eq. 3.11.

    ``x`` has shape (4,) or (4, N); the parameters broadcast against ``x[0]`` so a whole grid
    of parameter values is evaluated at once.  ``-kc x3^3`` enters as printed (not divided by
    m_p); ``-(fc/m_p) x3^2 x4`` is the cubic load of eq. A.6/A.22; HOT1 carries the nonlinear
    pressure loss (see the module docstring).  HOT1-3 are the polynomials of eq. 3.8
    (:data:`HOT1_COEFFS` ...), written out with shared powers for speed; the tests check
    them against :func:`hot1`, :func:`hot2`, :func:`hot3`.
    """
    c = coefficients if isinstance(coefficients, Coefficients) else get_coefficients(coefficients)
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    e1, e2, e3 = eps
    q3 = x3 * x3
    d2 = c.k1 * x1 + c.c1 * x2 + c.k2 * x3 + c.c2 * x4
    d4 = c.k3 * x1 + (c.k4 - kp / c.m_p) * x3 + (fl / c.m_p) * x4 - ((fc / c.m_p) * x4 + kc * x3) * q3
    if e1:
        s2, s4 = x2 * x2, x4 * x4
        d2 = d2 + e1 * (x2 * (-26.21 * s2 - 53.21 * s4) + x4 * (66.38 * s2 + 15.31 * s4))
    if e2 or e3:
        q1, p13 = x1 * x1, x1 * x3
        if e2:
            d2 = d2 + e2 * (q1 * (0.002 - 0.001 * x1 - 0.002 * x3) + q3 * (-0.006 - 0.003 * x1 - 0.002 * x3) - 0.007 * p13)
        if e3:
            d4 = d4 + e3 * (q1 * (0.025 - 0.004 * x1 - 0.02 * x3) + q3 * (-0.074 - 0.035 * x1 - 0.02 * x3) - 0.085 * p13)
    if np.ndim(d2) == 0 and np.ndim(d4) == 0:
        return np.array([x2, d2, x4, d4])
    return np.stack(np.broadcast_arrays(x2, d2, x4, d4))


def simulate(
    t_end: float,
    x0: Sequence[float] = (1.0, 0.0, 1.0, 0.0),
    kp: float = 0.0,
    kc: float = 0.0,
    fl: float = 0.0,
    fc: float = 0.0,
    eps: Sequence[float] = (0.0, 0.0, 0.0),
    coefficients: str | Coefficients = "appendix_c",
    t_eval: None | int | Sequence[float] | np.ndarray = None,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    method: str = "DOP853",
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. 3.11 from ``x0`` = (x_d, xdot_d, x_p, xdot_p) over [0, t_end].

    ``t_eval``: None for the solver's own steps, an int n for n evenly spaced samples on
    [0, t_end], or an array of times.  Returns ``(t, X)`` with X of shape (4, len(t)).
    Raises ``integrate.IntegrationError`` if the solver fails (e.g. the response diverges).
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,):
        raise ValueError(f"x0 must have 4 entries (x_d, xdot_d, x_p, xdot_p), got shape {x0.shape}")
    if isinstance(t_eval, (int, np.integer)):
        t_eval = np.linspace(0.0, t_end, int(t_eval))
    c = get_coefficients(coefficients)
    eps = tuple(float(e) for e in eps)
    sol = solve_ivp(
        rhs, (0.0, float(t_end)), x0, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
        args=(kp, kc, fl, fc, eps, c),
    )
    if not sol.success:
        raise IntegrationError(sol.t[-1] if sol.t.size else 0.0, t_end, f"eq. 3.11: {sol.message}")
    return sol.t, sol.y


# --------------------------------------------------------------------------- grids of engines


def window_times(t_end: float, window: float, dt_sample: float) -> np.ndarray:
    """Evenly spaced sample times of the last ``window`` units of a run to ``t_end``."""
    if not 0 < window < t_end:
        raise ValueError(f"window must be in (0, t_end={t_end}), got {window}")
    n = int(round(window / dt_sample)) + 1
    return np.linspace(t_end - window, t_end, n)


def _grid_rhs(kp: np.ndarray, kc: np.ndarray, fl: float, fc: float, eps, c: Coefficients):
    """:func:`rhs` for a flattened (4, N) grid state, with per-point kp, kc (shape (N,)).

    Same equations as :func:`rhs` (the tests check they agree), arranged for large N: the
    linear part is one matrix product and HOT2/HOT3 one product with their shared monomials
    x1^2, x1 x3, x3^2, x1^3, x1^2 x3, x1 x3^2, x3^3.
    """
    n = kp.size
    A = jacobian(0.0, fl, c)
    kpm = np.broadcast_to(np.asarray(kp, dtype=float) / c.m_p, (n,))
    kcb = np.broadcast_to(np.asarray(kc, dtype=float), (n,))
    e1, e2, e3 = (float(e) for e in eps)
    order = [(2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)]
    C23 = np.array([[e2 * HOT2_COEFFS[k] for k in order], [e3 * HOT3_COEFFS[k] for k in order]])
    h1 = [e1 * HOT1_COEFFS[k] for k in [(3, 0), (2, 1), (1, 2), (0, 3)]]
    fcm = fc / c.m_p
    M = np.empty((7, n))

    def f(t, y):
        X = y.reshape(4, n)
        x1, x2, x3, x4 = X
        out = A @ X
        q3 = x3 * x3
        out[3] -= kpm * x3 + (fcm * x4 + kcb * x3) * q3
        if e1:
            s2, s4 = x2 * x2, x4 * x4
            out[1] += x2 * (h1[0] * s2 + h1[2] * s4) + x4 * (h1[1] * s2 + h1[3] * s4)
        if e2 or e3:
            np.multiply(x1, x1, out=M[0])
            np.multiply(x1, x3, out=M[1])
            M[2] = q3
            np.multiply(M[0], x1, out=M[3])
            np.multiply(M[0], x3, out=M[4])
            np.multiply(q3, x1, out=M[5])
            np.multiply(q3, x3, out=M[6])
            out[1::2] += C23 @ M
        return out.ravel()

    return f


def simulate_grid(
    kp: np.ndarray,
    kc: np.ndarray,
    t_eval: np.ndarray,
    fl: float = -0.02,
    fc: float = 0.05,
    eps: Sequence[float] = (1.0, 1.0, 1.0),
    x0: Sequence[float] = (1.0, 0.0, 1.0, 0.0),
    coefficients: str | Coefficients = "appendix_c",
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> tuple[np.ndarray, int]:
    """Integrate eq. 3.11 for N engines with per-engine ``kp``, ``kc`` (shape (N,)) as ONE ODE system.

    The state (4, N) is flattened into a single :func:`scipy.integrate.solve_ivp` call whose
    right-hand side evaluates eq. 3.11 on all engines at once (``_grid_rhs``, the same equations
    as :func:`rhs`). solve_ivp's error norm is the RMS over all 4N components, so one engine's
    local error may be up to sqrt(4N) times the tolerance (the defaults are tight enough for
    amplitudes to 1e-6). Returns the states at ``t_eval``, shape (4, N, len(t_eval)), and the
    number of right-hand-side evaluations.
    """
    kp = np.atleast_1d(np.asarray(kp, dtype=float))
    kc = np.broadcast_to(np.asarray(kc, dtype=float), kp.shape)
    n = kp.size
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,):
        raise ValueError(f"x0 must have 4 entries (x_d, xdot_d, x_p, xdot_p), got shape {x0.shape}")
    c = get_coefficients(coefficients)
    f = _grid_rhs(kp, kc, fl, fc, tuple(float(e) for e in eps), c)
    y0 = np.repeat(x0[:, None], n, axis=1).ravel()
    t_eval = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(f, (0.0, float(t_eval[-1])), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise IntegrationError(sol.t[-1] if sol.t.size else 0.0, float(t_eval[-1]), f"eq. 3.11 grid: {sol.message}")
    return sol.y.reshape(4, n, -1), int(sol.nfev)
