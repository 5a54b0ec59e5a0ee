"""The first Lyapunov coefficient at a Hopf point, and the normal form's limit cycles.

``first_lyapunov(f, x0)`` is Kuznetsov's formula (*Elements of Applied Bifurcation Theory*,
3rd ed., eq. 3.20) for ``x' = f(x)`` at an equilibrium with a pair +-i w:

    l1 = Re(<p, C(q,q,qbar)> - 2 <p, B(q, A^-1 B(q,qbar))> + <p, B(qbar, (2 i w - A)^-1 B(q,q))>) / (2 w)

with B, C the second and third derivatives of f (fourth-order central differences along
polarised directions). A non-smooth term (the cooler's head loss 1/2 rho k_h u|u|, whose
second derivative jumps at u = 0) is left out of B and C and averaged instead: on the centre
manifold x = z q + conj(z q), z = rho e^(i theta), it adds K rho^e to d rho/dt (K = Re
mean_theta(<p, N(x)> e^(-i theta)) / rho^e, e = 2 for u|u|). So

    d rho/dt = sigma rho + K rho^e + w l1 rho^3:

with K < 0 the onset is supercritical whatever l1 (a small stable cycle whose amplitude grows
linearly past the Hopf point); with no non-smooth term the sign of l1 decides (l1 < 0
supercritical, amplitude ~ sqrt; l1 > 0 subcritical, a jump to a large cycle). q is normalised
so that its larger component among ``q_index`` is 1, so 2 rho is that component's amplitude.

``engine_lyapunov(p)`` applies it to the engine at rest: the smooth part is
``engine.smooth_deviation_rhs``, the rest of the cooler loss (A_d (dP - R u) / m_d on the
displacer) is the non-smooth term. ``cycles`` gives the amplitudes the normal form predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from . import engine, linear, schmidt
from .engine import EngineParams
from .hopf import critical_pair


def _second(f, x0, u, h):
    """f''(x0)[u, u] by the fourth-order central difference."""
    return (-f(x0 + 2 * h * u) + 16 * f(x0 + h * u) - 30 * f(x0) + 16 * f(x0 - h * u) - f(x0 - 2 * h * u)) / (12 * h * h)


def _third(f, x0, u, h):
    """f'''(x0)[u, u, u] by the fourth-order central difference."""
    return (-f(x0 + 3 * h * u) + 8 * f(x0 + 2 * h * u) - 13 * f(x0 + h * u) + 13 * f(x0 - h * u)
            - 8 * f(x0 - 2 * h * u) + f(x0 - 3 * h * u)) / (8 * h**3)


def _bilinear(f, x0, u, v, h):
    """B(u, v) for real u, v by polarisation."""
    return (_second(f, x0, u + v, h) - _second(f, x0, u - v, h)) / 4.0


def _trilinear(f, x0, u, v, w, h):
    """C(u, v, w) for real u, v, w by polarisation."""
    return (_third(f, x0, u + v + w, h) - _third(f, x0, u + v - w, h) - _third(f, x0, u - v + w, h)
            + _third(f, x0, u - v - w, h)) / 24.0


def _cbilinear(f, x0, a, b, h):
    """B(a, b) for complex vectors (B is real-bilinear, extended complex-bilinearly)."""
    ar, ai, br, bi = a.real, a.imag, b.real, b.imag
    return (_bilinear(f, x0, ar, br, h) - _bilinear(f, x0, ai, bi, h)
            + 1j * (_bilinear(f, x0, ar, bi, h) + _bilinear(f, x0, ai, br, h)))


def _ctrilinear(f, x0, a, b, c, h):
    out = 0j
    for pa, ra in ((1.0, a.real), (1j, a.imag)):
        for pb, rb in ((1.0, b.real), (1j, b.imag)):
            for pc, rc in ((1.0, c.real), (1j, c.imag)):
                if not (ra.any() and rb.any() and rc.any()):
                    continue
                out = out + pa * pb * pc * _trilinear(f, x0, ra, rb, rc, h)
    return out


@dataclass(frozen=True)
class Lyapunov:
    """Normal form d rho/dt = sigma rho + K rho^K_exponent + w l1 rho^3 at a Hopf point."""

    l1: float  # first Lyapunov coefficient of the smooth part, 1/(unit of q)^2
    omega: float  # rad/s
    q: np.ndarray  # critical eigenvector, larger displacement component 1
    nonsmooth: float  # K, the averaged non-smooth term (0 without one), units of 1/s per rho^(exponent-1)
    nonsmooth_exponent: float  # 2 for the head loss u|u|

    @property
    def onset(self) -> str:
        """'supercritical' (a small stable cycle) or 'subcritical' (a jump), or 'degenerate'."""
        if self.nonsmooth < 0:
            return "supercritical"
        if self.nonsmooth > 0:
            return "subcritical"
        if self.l1 < 0:
            return "supercritical"
        if self.l1 > 0:
            return "subcritical"
        return "degenerate"


def first_lyapunov(f: Callable[[np.ndarray], np.ndarray], x0, a: np.ndarray | None = None,
                   nonsmooth: Callable[[np.ndarray], np.ndarray] | None = None, scale=None,
                   q_index: Sequence[int] | None = None, step: float = 1e-3) -> Lyapunov:
    """First Lyapunov coefficient of ``x' = f(x)`` at an equilibrium ``x0`` with a pair +-i w.

    Parameters
    ----------
    f : callable
        ``f(x) -> ndarray``, smooth (C^3).
    x0 : array_like
        The equilibrium.
    a : ndarray, optional
        Jacobian of f at x0 (central differences if None).
    nonsmooth : callable, optional
        ``nonsmooth(x) -> ndarray``, a non-smooth term averaged over the cycle (module docstring).
    scale : array_like, optional
        Per component, the size over which f is nonlinear; differences step ``step * scale`` along q.
    q_index : sequence of int, optional
        Components among which the largest of q is normalised to 1 (all if None).
    step : float
        Relative difference step.

    Returns
    -------
    Lyapunov

    Raises
    ------
    ValueError
        The Jacobian has no eigenvalue pair with Im > 0.

    Examples
    --------
    Van der Pol at its Hopf point, x'' - (mu - x^2) x' + x = 0 at mu = 0: supercritical, with
    l1 = -1/2 when q's x component is 1.

    >>> import numpy as np
    >>> ly = first_lyapunov(lambda y: np.array([y[1], -y[0] - y[0] ** 2 * y[1]]), np.zeros(2), q_index=(0,))
    >>> round(ly.l1, 4), ly.onset
    (-0.5, 'supercritical')
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    scale = np.ones(n) if scale is None else np.asarray(scale, dtype=float)

    def fs(x):
        return np.asarray(f(x), dtype=float)

    if a is None:
        a = np.empty((n, n))
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1e-6 * scale[i]
            a[:, i] = (fs(x0 + e) - fs(x0 - e)) / (2 * e[i])
    w, vl, vr = scipy.linalg.eig(a, left=True, right=True)
    osc = np.where(w.imag > 0)[0]
    if osc.size == 0:
        raise ValueError("no eigenvalue pair +-i w at this point")
    i = osc[np.argmin(np.abs(w[osc].real))]
    omega = float(w[i].imag)
    q = vr[:, i]
    idx = list(range(n)) if q_index is None else list(q_index)
    q = q / q[idx[int(np.argmax(np.abs(q[idx])))]]
    pv = vl[:, i]
    pv = pv / np.conj(np.vdot(pv, q))  # p^H q = 1
    h = step / float(np.max(np.abs(q) / scale))

    qb = np.conj(q)
    h20 = _cbilinear(fs, x0, q, q, h)
    h11 = _cbilinear(fs, x0, q, qb, h)
    c = _ctrilinear(fs, x0, q, q, qb, h)
    r11 = np.linalg.solve(a.astype(complex), h11)
    r20 = np.linalg.solve(2j * omega * np.eye(n) - a, h20)
    total = np.vdot(pv, c) - 2 * np.vdot(pv, _cbilinear(fs, x0, q, r11, h)) + np.vdot(pv, _cbilinear(fs, x0, qb, r20, h))
    l1 = float(total.real / (2 * omega))

    k, expo = 0.0, 0.0
    if nonsmooth is not None:
        theta = np.linspace(0.0, 2 * math.pi, 4096, endpoint=False)
        rot = np.exp(1j * theta)

        def averaged(rho):
            xs = 2.0 * (q[:, None] * rho * rot[None, :]).real  # (n, len(theta))
            ns = np.array([np.asarray(nonsmooth(x0 + x), dtype=float) for x in xs.T])  # (len(theta), n)
            return float(np.mean((ns @ np.conj(pv)) * np.conj(rot)).real)

        rho1 = h  # the same small amplitude as the differences
        g1, g2 = averaged(rho1), averaged(2 * rho1)
        if g1 != 0.0 and g2 != 0.0 and g1 * g2 > 0:
            expo = math.log2(g2 / g1)
            k = g1 / rho1**expo
    return Lyapunov(l1, omega, q, k, expo)


def length_scale(p: EngineParams) -> float:
    """The displacement (m) over which the engine's forces are markedly nonlinear."""
    a, b = p.schmidt_ab()
    return min(p.z_d0, p.z_p0, 1.0 / abs(a) if a else math.inf, 1.0 / abs(b) if b else math.inf)


def engine_lyapunov(p: EngineParams, step: float = 1e-3) -> Lyapunov:
    """``first_lyapunov`` of the engine at rest; the head loss (and any turbulent friction) averaged.

    The smooth part is ``engine.smooth_deviation_rhs``; the rest of the cooler loss,
    A_d (dP - R u) / m_d on the displacer, is the non-smooth term. q is normalised on the larger
    displacement (x_d or x_p), so 2 rho is that piston's amplitude in m and l1 is in 1/m^2.
    """
    mu = p.viscosity
    r = linear.cooler_resistance(p)

    def nonsmooth(x):
        u = (p.a_p * x[3] - 2.0 * p.a_d * x[1]) / p.a_k
        dp = schmidt.pressure_drop(float(u), p.rho, mu, p.d_h, p.length, p.k_h, p.cf, p.n, p.friction_model) - r * u
        return np.array([0.0, p.a_d * dp / p.m_d, 0.0, 0.0])

    has_nonsmooth = p.k_h > 0 or p.friction_model == "turbulent"
    j = linear.jacobian(p)
    lam, _, _ = critical_pair(j)
    ell = length_scale(p)
    scale = np.array([ell, ell * abs(lam), ell, ell * abs(lam)])
    return first_lyapunov(engine.smooth_deviation_rhs(p), np.zeros(4), j, nonsmooth if has_nonsmooth else None,
                          scale, q_index=(0, 2), step=step)


def cycles(sigma: float, k: float, expo: float, wl1: float) -> list[tuple[float, bool]]:
    """Limit cycles of the normal form d rho/dt = sigma rho + k rho^expo + wl1 rho^3.

    Returns the positive roots rho of sigma + k rho^(expo-1) + wl1 rho^2 = 0 between 1e-10 and
    10, each with True if that cycle is stable.
    """
    def g(r):
        return sigma + (k * r ** (expo - 1) if k else 0.0) + wl1 * r * r

    grid = np.geomspace(1e-10, 10.0, 600)
    vals = np.array([g(r) for r in grid])
    out = []
    for i in np.where(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        r = brentq(g, grid[i], grid[i + 1], xtol=1e-16, rtol=1e-12)
        out.append((float(r), bool(vals[i] > 0)))  # g falls through zero: growth below, decay above
    return out
