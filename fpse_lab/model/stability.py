"""Stability of a setup's magnetic-spring engine (thesis chapter 4, and beyond the thesis).

What ``fpse-lab stability`` reports, in this order:

1. **Equilibrium** (eq. 4.4-4.5). Displacements are measured from mid-stroke (eq. 2.24), so
   F = 1 and P = P_m at rest and eq. 4.5 reduces to eq. 4.4: each magnet gap carries its
   piston's weight. The residual of the full equations at rest is reported as a check.
2. **Linearisation** of the two-degree-of-freedom engine (``engine.make_rhs``) about it,
   written out analytically (:func:`jacobian`, checked against finite differences in the
   tests): stiffness K (``engine.linear_stiffness``), damping C (:func:`linear_damping`):
   the load f_l, the displacer friction, and the laminar part of the cooler loss, which is the
   only velocity coupling from the piston to the displacer.
3. **Modes**: the eigenvalues, and for each pair the natural frequency |lambda|/2pi, the damping
   ratio -Re(lambda)/|lambda| and how much each piston moves in it. Each pair is named after
   the uncoupled oscillator (coupling entries of the Jacobian zeroed) it continues from, and its
   growth rate is split into that oscillator's own losses and the gas drive, everything the
   coupling adds (Re lambda - Re lambda_uncoupled).
4. **Hopf points**: the max real part of the oscillatory eigenvalues is scanned over the
   hot-end temperature (T_k < T_h <= T_k + 10^4 K), the load damping and, beyond the printed
   model, the diameter of a displacer rod (the A_r term of eq. 2.30, which couples the
   displacer to the piston's pressure swing); each sign change is refined with Brent's
   method. Without a laminar loss (``friction_model: turbulent``) and without a rod the
   Jacobian is block-triangular (NOTES.md, "The chapter-4 model cannot start itself"): the
   displacer's pair is fixed by its own magnet, undamped at every T_h, and there is no Hopf
   point; the report says so instead of searching.
5. **First Lyapunov coefficient** at each Hopf point (Kuznetsov, *Elements of Applied
   Bifurcation Theory*, eq. 3.20):

       l1 = Re(<p, C(q,q,qbar)> - 2 <p, B(q, A^-1 B(q,qbar))> + <p, B(qbar, (2 i w - A)^-1 B(q,q))>) / (2 w)

   with B, C the second and third derivatives of the smooth part of the right-hand side
   (fourth-order central differences along polarised directions). The cooler's head loss
   1/2 rho k_h u|u| is not smooth at u = 0 (its second derivative jumps), so it is left out of
   B and C and averaged instead: on the centre manifold x = z q + conj(z q), z = rho e^(i theta),
   it adds K rho^2 to d rho/dt (K = Re mean_theta(<p, N(x)> e^(-i theta)) / rho^2 < 0: it
   dissipates). So d rho/dt = sigma rho + K rho^2 + w l1 rho^3: with K < 0 the onset is
   supercritical whatever l1 (a small stable cycle whose amplitude grows linearly past the
   Hopf point); with k_h = 0 the sign of l1 decides (l1 < 0 supercritical: amplitude ~ sqrt;
   l1 > 0 subcritical: a jump to a large cycle). q is normalised so that its larger
   displacement component is 1, so 2 rho is that piston's amplitude in metres and l1 is in
   1/m^2.

Sweeps (``--sweep PARAM=LO:HI:N``) recompute the eigenvalues over one setup parameter (a root
locus); PARAM is a short name from :data:`PARAMETERS` or a setup key path such as
``engine.load.linear_damping_n_s_per_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from ..errors import UserError
from ..jsonio import plain as json_safe
from . import engine, magnetic, schmidt
from .engine import EngineParams

#: Short sweep names -> setup key path under ``engine`` (the fit uses the same names).
PARAMETERS: dict[str, tuple[str, ...]] = {
    "hot_temperature_k": ("hot_temperature_k",),
    "cold_temperature_k": ("cold_temperature_k",),
    "mean_pressure_pa": ("mean_pressure_pa",),
    "linear_damping": ("load", "linear_damping_n_s_per_m"),
    "cubic_damping": ("load", "cubic_damping_n_s_per_m3"),
    "head_loss": ("cooler", "head_loss"),
    "gas_stiffness_factor": ("effective", "gas_stiffness_factor"),
    "extra_stiffness": ("effective", "extra_stiffness_n_per_m"),
    "displacer_friction": ("displacer_friction_n_s_per_m",),
    "rod_diameter": ("rod", "diameter_m"),
    "piston_magnet_strength": ("piston", "magnet", "strength_factor"),
    "displacer_magnet_strength": ("displacer", "magnet", "strength_factor"),
    "piston_added_mass": ("piston", "added_mass_kg"),
    "displacer_added_mass": ("displacer", "added_mass_kg"),
    "expansion_volume": ("expansion_volume_m3",),
    "compression_volume": ("compression_volume_m3",),
}
#: Sweep names that are not a single setup key.
DERIVED = {"temperature_difference_k": "hot_temperature_k = cold_temperature_k + value"}

DT_MAX_K = 1.0e4  # hot-end scan: T_k < T_h <= T_k + DT_MAX_K
ROD_MAX_M = 0.02  # rod-diameter scan: 0 ... 20 mm
NEUTRAL = 1e-9  # |Re lambda| <= NEUTRAL |lambda| counts as on the imaginary axis
CELSIUS = 273.15


# --- linearisation ---------------------------------------------------------------------------

def linear_damping(p: EngineParams) -> np.ndarray:
    """2x2 damping matrix C (N s/m) of the linearised velocity forces, coords (x_d, x_p): f = -C v.

    The cooler loss dP = R u + O(u^2) with u = (A_p v_p - 2 A_d v_d)/A_k acts on the displacer
    as A_d dP (eq. 2.43); R = 32 mu L / d_h^2 for ``reynolds`` friction and 0 for
    ``turbulent`` (``schmidt.laminar_resistance``).
    """
    r = schmidt.laminar_resistance(p.rho, p.viscosity, p.d_h, p.length, p.friction_model)
    c_dd = p.a_d * r * 2.0 * p.a_d / p.a_k + p.c_d
    c_dp = -p.a_d * r * p.a_p / p.a_k
    return np.array([[c_dd, c_dp], [0.0, p.f_l]])


def jacobian(p: EngineParams) -> np.ndarray:
    """Analytic 4x4 Jacobian of ``engine.make_rhs`` at rest, state (x_d, v_d, x_p, v_p)."""
    k = engine.linear_stiffness(p)
    c = linear_damping(p)
    m = np.array([p.m_d, p.m_p])
    j = np.zeros((4, 4))
    j[0, 1] = j[2, 3] = 1.0
    for row, i in ((1, 0), (3, 1)):
        j[row, 0] = -k[i, 0] / m[i]
        j[row, 2] = -k[i, 1] / m[i]
        j[row, 1] = -c[i, 0] / m[i]
        j[row, 3] = -c[i, 1] / m[i]
    return j


def is_block_triangular(p: EngineParams) -> bool:
    """True when nothing couples the piston back to the displacer (no rod, no laminar loss)."""
    j = jacobian(p)
    return bool(j[1, 2] == 0.0 and j[1, 3] == 0.0)


@dataclass(frozen=True)
class Mode:
    """One eigenvalue pair (or real eigenvalue) of the linearised engine."""

    name: str  # "displacer" or "piston": the uncoupled oscillator the eigenvalue continues from
    oscillatory: bool  # False for a real eigenvalue
    eigenvalue: complex
    natural_frequency_hz: float  # |lambda| / 2 pi
    damped_frequency_hz: float  # Im(lambda) / 2 pi
    damping_ratio: float  # -Re(lambda) / |lambda|
    displacer_share: float  # |q_xd|^2 / (|q_xd|^2 + |q_xp|^2) of the right eigenvector
    budget: dict[str, float]  # Re(lambda) = own_losses + gas_drive, 1/s (see ``modes``)

    @property
    def growth_rate(self) -> float:
        return self.eigenvalue.real


COUPLING = ((1, 2), (1, 3), (3, 0), (3, 1))  # Jacobian entries that couple the two pistons


def uncoupled(j: np.ndarray) -> np.ndarray:
    """The Jacobian with the coupling entries zeroed: two independent oscillators."""
    j0 = j.copy()
    for i, k in COUPLING:
        j0[i, k] = 0.0
    return j0


def _match(j: np.ndarray, w: np.ndarray) -> list[tuple[str, complex]]:
    """Each eigenvalue's uncoupled oscillator (name, eigenvalue), by the nearest assignment."""
    from itertools import permutations
    j0 = uncoupled(j)
    base = [(complex(z), "displacer") for z in np.linalg.eigvals(j0[:2, :2])]
    base += [(complex(z), "piston") for z in np.linalg.eigvals(j0[2:, 2:])]
    best = min(permutations(range(4)), key=lambda perm: sum(abs(w[i] - base[perm[i]][0]) for i in range(4)))
    return [(base[best[i]][1], base[best[i]][0]) for i in range(4)]


def modes(p: EngineParams) -> list[Mode]:
    """Eigenvalues of the linearised engine, one ``Mode`` per pair (Im > 0) or real eigenvalue.

    Each is named after the uncoupled oscillator it continues from, and its growth rate is
    split into that oscillator's own losses (load f_l/2m_p on the piston; cooler loss and
    friction /2m_d on the displacer) and the gas drive: everything the coupling adds.
    """
    j = jacobian(p)
    w, vr = np.linalg.eig(j)
    match = _match(j, w)
    c = linear_damping(p)
    r = schmidt.laminar_resistance(p.rho, p.viscosity, p.d_h, p.length, p.friction_model)
    cooler = p.a_d * r * 2.0 * p.a_d / p.a_k
    out = []
    for i in np.argsort(-w.imag):
        lam = complex(w[i])
        mag = abs(lam)
        oscillatory = abs(lam.imag) > NEUTRAL * mag
        if oscillatory and lam.imag < 0:
            continue
        name, lam0 = match[i]
        if name == "piston":
            own = {"load_damping": -c[1, 1] / (2 * p.m_p), "cooler_loss": 0.0, "displacer_friction": 0.0}
        else:
            own = {"load_damping": 0.0, "cooler_loss": -cooler / (2 * p.m_d), "displacer_friction": -p.c_d / (2 * p.m_d)}
        budget = {"own_losses": lam0.real, **own, "gas_drive": lam.real - lam0.real}
        q = vr[:, i]
        share = abs(q[0]) ** 2 / (abs(q[0]) ** 2 + abs(q[2]) ** 2)
        out.append(Mode(name, bool(oscillatory), lam, mag / (2 * math.pi), abs(lam.imag) / (2 * math.pi),
                        -lam.real / mag if mag else 0.0, float(share), budget))
    return out


def growth_rate(p: EngineParams, oscillatory: bool = True) -> float:
    """Largest real part (1/s) among the oscillatory eigenvalues (or all of them)."""
    w = np.linalg.eigvals(jacobian(p))
    if oscillatory:
        w = w[np.abs(w.imag) > NEUTRAL * np.abs(w)]
        if w.size == 0:
            return -math.inf
    return float(np.max(w.real))


def _signed(x: float, lam_abs: float) -> int:
    return 0 if abs(x) <= NEUTRAL * lam_abs else (1 if x > 0 else -1)


# --- Hopf points -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Crossing:
    """A pair of eigenvalues crossing the imaginary axis as a parameter passes ``value``."""

    parameter: str
    value: float
    frequency_hz: float
    mode: str
    onset: str  # "above" (unstable for larger values) or "below"
    static_unstable: bool  # a real eigenvalue is positive there too (not a clean Hopf point)
    speed_per_s: float  # d Re(lambda) / d parameter, 1/s per unit


def _critical_pair(p: EngineParams) -> tuple[complex, np.ndarray]:
    w, v = np.linalg.eig(jacobian(p))
    osc = np.where(w.imag > NEUTRAL * np.abs(w))[0]
    i = osc[np.argmax(w[osc].real)]
    return complex(w[i]), v[:, i]


def find_crossings(make: Callable[[float], EngineParams], values: np.ndarray, parameter: str) -> list[Crossing]:
    """Hopf crossings of ``make(value)`` between consecutive ``values`` (refined with brentq)."""
    growth = np.array([growth_rate(make(v)) for v in values])
    scale = np.array([max(abs(l) for l in np.linalg.eigvals(jacobian(make(v)))) for v in values])
    sign = np.array([_signed(g, s) if np.isfinite(g) else -1 for g, s in zip(growth, scale)])
    out = []
    for i in range(len(values) - 1):
        if sign[i] * sign[i + 1] >= 0 or not (np.isfinite(growth[i]) and np.isfinite(growth[i + 1])):
            continue  # no sign change, or a pair turning real (not a Hopf crossing)
        lo, hi = float(values[i]), float(values[i + 1])
        try:
            x = brentq(lambda v: growth_rate(make(v)), lo, hi, xtol=1e-12 * max(abs(lo), abs(hi), 1e-300), rtol=1e-12)
        except ValueError:
            continue
        pc = make(x)
        lam, _ = _critical_pair(pc)
        if abs(lam.real) > 1e-6 * abs(lam):  # a jump of the max (modes exchanging), not a crossing
            continue
        mds = modes(pc)
        mode = min((m for m in mds if m.oscillatory), key=lambda m: abs(m.growth_rate)).name
        static = any(not m.oscillatory and m.growth_rate > 0 for m in mds)
        h = 1e-6 * max(abs(x), 1e-9)
        speed = (growth_rate(make(x + h)) - growth_rate(make(x - h))) / (2 * h)
        out.append(Crossing(parameter, x, lam.imag / (2 * math.pi), mode, "above" if sign[i + 1] > 0 else "below",
                            static, float(speed)))
    return out


# --- first Lyapunov coefficient ----------------------------------------------------------------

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

    ``f`` must be smooth (C^3); ``a`` is its Jacobian at x0 (finite differences if None).
    ``nonsmooth(x)`` is an extra non-smooth term, averaged over the cycle (see module doc).
    ``scale`` (one per component) is the size over which f is nonlinear (for the engine: a
    fraction of the magnet gap); the differences step ``step * scale`` along q. ``q_index`` are
    the components among which the largest is normalised to 1 (all if None).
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


def _gap_deviation(z0: float, x: float, t: float) -> float:
    """shape(z0 + x) - shape(z0) of eq. 4.38, written without cancellation."""
    out = 0.0
    for z, s in ((z0, 1.0), (z0 + 2 * t, 1.0), (z0 + t, -2.0)):
        out -= s * x * (2 * z + x) / (z * z * (z + x) ** 2)
    return out


def smooth_deviation_rhs(p: EngineParams) -> Callable[[np.ndarray], np.ndarray]:
    """The smooth part of the engine equations, in deviations from rest without large constants.

    ``engine.make_fast_rhs`` without head loss and with only the laminar part of the cooler
    loss, but each force written as its change from rest (magnet forces minus the weight they
    carry, P - P_m, P_s - P_m), so that the third differences the Lyapunov coefficient needs do
    not drown in the rounding of ~1 N forces that cancel at rest.
    """
    a, b = p.schmidt_ab()
    r = schmidt.laminar_resistance(p.rho, p.viscosity, p.d_h, p.length, p.friction_model)
    z_d0, z_p0 = p.z_d0, p.z_p0
    c_rod = p.a_r / p.v_sm if p.a_r else 0.0

    def f(y):
        x_d, v_d, x_p, v_p = (float(v) for v in y)
        ell = -a * x_p + b * x_d
        d_press = -p.p_m * ell / (1.0 + ell)  # P - P_m
        u = (p.a_p * v_p - 2.0 * p.a_d * v_d) / p.a_k
        f_d = p.a_d * r * u + p.c_mag_d * _gap_deviation(z_d0, x_d, p.t_mag_d) - p.c_d * v_d
        if p.a_r:
            f_d -= p.a_r * (d_press - p.p_m * math.expm1(-p.gamma * math.log1p(c_rod * x_d)))
        f_p = (-p.phi * p.a_p * d_press - (p.f_l + p.f_c * x_p * x_p) * v_p
               + p.c_mag_p * _gap_deviation(z_p0, x_p, p.t_mag_p) - p.k_x * x_p)
        return np.array([v_d, f_d / p.m_d, v_p, f_p / p.m_p])

    return f


def engine_lyapunov(p: EngineParams, step: float = 1e-3) -> Lyapunov:
    """``first_lyapunov`` of the engine at rest; the head loss (and any turbulent friction) averaged.

    The smooth part is :func:`smooth_deviation_rhs`; the rest of the cooler loss,
    A_d (dP - R u) / m_d on the displacer, is the non-smooth term.
    """
    mu = p.viscosity
    r = schmidt.laminar_resistance(p.rho, mu, p.d_h, p.length, p.friction_model)

    def nonsmooth(x):
        u = (p.a_p * x[3] - 2.0 * p.a_d * x[1]) / p.a_k
        dp = schmidt.pressure_drop(float(u), p.rho, mu, p.d_h, p.length, p.k_h, p.cf, p.n, p.friction_model) - r * u
        return np.array([0.0, p.a_d * dp / p.m_d, 0.0, 0.0])

    has_nonsmooth = p.k_h > 0 or p.friction_model == "turbulent"
    lam, _ = _critical_pair(p)
    ell = length_scale(p)
    scale = np.array([ell, ell * abs(lam), ell, ell * abs(lam)])
    return first_lyapunov(smooth_deviation_rhs(p), np.zeros(4), jacobian(p), nonsmooth if has_nonsmooth else None,
                          scale, q_index=(0, 2), step=step)


# --- setups, parameters and sweeps -------------------------------------------------------------

@dataclass(frozen=True)
class Sweep:
    text: str
    parameter: str  # as given
    path: tuple[str, ...]  # setup key path under engine ("" for derived)
    values: np.ndarray


def _resolve(name: str, text: str | None = None) -> tuple[str, ...]:
    if name in PARAMETERS:
        return PARAMETERS[name]
    if name in DERIVED:
        return ()
    parts = tuple(name.split("."))
    if parts and parts[0] == "engine":
        parts = parts[1:]
    from ..setupfile import Engine
    model = Engine
    for i, key in enumerate(parts):
        fields = getattr(model, "model_fields", None)
        if fields is None or key not in fields:
            break
        ann = fields[key].annotation
        if i == len(parts) - 1:
            if ann in (float, int) or "float" in str(ann):
                return parts
            break
        model = ann
    # A bare setup key (e.g. linear_damping_n_s_per_m) anywhere under engine.
    hits = [path for path in _all_paths() if path[-1] == name]
    if len(hits) == 1:
        return hits[0]
    known = ", ".join(sorted([*PARAMETERS, *DERIVED]))
    raise UserError(f"--sweep {text or name!r}: unknown parameter {name!r} (one of {known}, or a setup key such as "
                    f"engine.load.linear_damping_n_s_per_m)")


def _all_paths():
    from ..setupfile import Engine

    def walk(model, prefix):
        for key, fld in model.model_fields.items():
            ann = fld.annotation
            if hasattr(ann, "model_fields"):
                yield from walk(ann, prefix + (key,))
            elif ann is float or "float" in str(ann):
                yield prefix + (key,)

    return list(walk(Engine, ()))


def parse_sweep(text: str) -> Sweep:
    """``PARAM=LO:HI:N`` (optionally ``:log``) -> ``Sweep``; a bad text is a ``UserError`` naming it."""
    if not isinstance(text, str) or text.count("=") != 1:
        raise UserError(f"--sweep {text!r}: expected PARAM=LO:HI:N, e.g. hot_temperature_k=300:900:61")
    name, spec = (s.strip() for s in text.split("="))
    fields = spec.split(":")
    log = len(fields) == 4 and fields[3].strip().lower() == "log"
    if len(fields) not in (3, 4) or (len(fields) == 4 and not log):
        raise UserError(f"--sweep {text!r}: expected PARAM=LO:HI:N (or PARAM=LO:HI:N:log)")
    try:
        lo, hi = float(fields[0]), float(fields[1])
    except ValueError:
        raise UserError(f"--sweep {text!r}: LO and HI must be numbers") from None
    try:
        n = int(fields[2])
    except ValueError:
        raise UserError(f"--sweep {text!r}: N must be a whole number, got {fields[2]!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        raise UserError(f"--sweep {text!r}: LO and HI must be finite and different")
    if not 2 <= n <= 10000:
        raise UserError(f"--sweep {text!r}: N must be between 2 and 10000, got {n}")
    if log and (lo <= 0 or hi <= 0):
        raise UserError(f"--sweep {text!r}: a log sweep needs LO and HI > 0")
    if not name:
        raise UserError(f"--sweep {text!r}: no parameter name")
    path = _resolve(name, text)
    values = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
    return Sweep(text, name, path, values)


class SetupModel:
    """EngineParams of a setup with one engine key changed (validated like the setup file)."""

    def __init__(self, setup):
        self.setup = setup
        self.base = setup.engine.model_dump()

    def params(self, parameter: str | None = None, value: float | None = None, path: tuple[str, ...] | None = None,
               text: str | None = None) -> EngineParams:
        from pydantic import ValidationError

        from ..setupfile import Engine
        if parameter is None:
            return engine.engine_params(self.setup.engine)
        path = _resolve(parameter) if path is None else path
        data = _deep_copy(self.base)
        if parameter == "temperature_difference_k":
            data["hot_temperature_k"] = data["cold_temperature_k"] + float(value)
        else:
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = float(value)
        try:
            cfg = Engine.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err["loc"])
            raise UserError(f"--sweep {text or parameter!r}: engine.{where} = {float(value)!r}: {err['msg']}") from None
        return engine.engine_params(cfg)


def _deep_copy(d):
    return {k: _deep_copy(v) if isinstance(v, dict) else (list(v) if isinstance(v, list) else v) for k, v in d.items()}


# --- the report ----------------------------------------------------------------------------------

def _c(z: complex) -> dict:
    return {"re": float(z.real), "im": float(z.imag)}


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _mode_dict(m: Mode) -> dict:
    return {
        "name": m.name,
        "oscillatory": m.oscillatory,
        "eigenvalue": _c(m.eigenvalue),
        "natural_frequency_hz": m.natural_frequency_hz,
        "damped_frequency_hz": m.damped_frequency_hz,
        "damping_ratio": m.damping_ratio,
        "growth_rate_per_s": m.growth_rate,
        "displacer_share": m.displacer_share,
        "growth_budget_per_s": m.budget,
    }


def _equilibrium(p: EngineParams) -> dict:
    k = engine.linear_stiffness(p)
    a, b = p.schmidt_ab()
    k_mag_d = magnetic.pair_stiffness(p.z_d0, p.c_mag_d, p.t_mag_d)
    k_mag_p = magnetic.pair_stiffness(p.z_p0, p.c_mag_p, p.t_mag_p)
    c = linear_damping(p)
    residual = float(np.max(np.abs(engine.make_rhs(p)(0.0, np.zeros(4)))))
    return {
        "displacer_gap_m": p.z_d0,
        "piston_gap_m": p.z_p0,
        "pressure_pa": p.p_m,
        "schmidt_a_per_m": a,
        "schmidt_b_per_m": b,
        "residual_m_s2": residual,
        "stiffness_n_per_m": {
            "displacer_magnet": k_mag_d,
            "displacer_total": float(k[0, 0]),
            "piston_magnet": k_mag_p,
            "piston_gas": p.phi * p.a_p * p.p_m * a,
            "piston_extra": p.k_x,
            "piston_total": float(k[1, 1]),
        },
        "coupling": {
            "displacer_to_piston_n_per_m": float(-k[1, 0]),  # force on the piston per m of displacer
            "piston_to_displacer_n_per_m": float(-k[0, 1]),  # rod: force on the displacer per m of piston
            "piston_to_displacer_n_s_per_m": float(-c[0, 1]),  # laminar loss: per m/s of piston
        },
        "damping_n_s_per_m": {"displacer": float(c[0, 0]), "piston": float(c[1, 1])},
    }


def _hot_scan(model: SetupModel, p: EngineParams, n: int = 240) -> tuple[np.ndarray, Callable[[float], EngineParams]]:
    dts = np.geomspace(0.1, DT_MAX_K, n)

    def make(t_h):
        return p.with_hot_temperature(float(t_h))

    return p.t_k + dts, make


def _damping_scan(p: EngineParams, n: int = 200):
    top = max(10.0 * p.f_l, 10.0)
    values = np.concatenate(([0.0], np.geomspace(1e-7 * top, top, n)))

    def make(f_l):
        return replace(p, f_l=float(f_l))

    return values, make


def _rod_scan(p: EngineParams, n: int = 200):
    values = np.concatenate(([0.0], np.geomspace(1e-5, ROD_MAX_M, n)))
    d0 = math.sqrt(4 * p.a_r / math.pi)

    def make(d):
        return replace(p, a_r=math.pi * float(d) ** 2 / 4.0)

    return values, make, d0


def _cycles(sigma: float, k: float, expo: float, wl1: float) -> list[tuple[float, bool]]:
    """Positive roots rho of sigma + k rho^(expo-1) + wl1 rho^2 = 0 (the normal form's cycles),
    each with True if the cycle is stable."""
    def g(r):
        return sigma + (k * r ** (expo - 1) if k else 0.0) + wl1 * r * r

    grid = np.geomspace(1e-10, 10.0, 600)
    vals = np.array([g(r) for r in grid])
    out = []
    for i in np.where(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        r = brentq(g, grid[i], grid[i + 1], xtol=1e-16, rtol=1e-12)
        out.append((float(r), bool(vals[i] > 0)))  # g falls through zero: growth below, decay above
    return out


def _lyapunov_dict(p: EngineParams, slope: float | None = None, value: float | None = None) -> dict:
    """l1, the non-smooth term and what they predict for the cycle near the Hopf point.

    The cycle amplitudes are evaluated 1 % of the parameter (``value``, whose growth rate
    changes at ``slope`` per unit) past and before the Hopf point.
    """
    try:
        ly = engine_lyapunov(p)
    except (ValueError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
        return {"error": str(exc)}
    big = "displacer" if abs(ly.q[0]) >= abs(ly.q[2]) else "piston"
    w, k, e, l1 = ly.omega, ly.nonsmooth, ly.nonsmooth_exponent or 2.0, ly.l1
    if slope and value:
        sigma = abs(slope * 0.01 * value)  # growth rate 1 % of the parameter past the onset
    else:
        sigma = 1e-3 * w  # a damping ratio of -0.001
    valid = 0.1 * length_scale(p)  # amplitudes beyond this are outside the local analysis
    past = [(2 * r, st) for r, st in _cycles(sigma, k, e, w * l1)]
    before = [(2 * r, st) for r, st in _cycles(-sigma, k, e, w * l1)]
    stable_past = next((a for a, st in past if st), None)
    threshold = next((a for a, st in before if not st), None)
    out = {
        "l1": l1,
        "l1_units": f"1/m^2, eigenvector normalised so that 2 rho is the {big}'s amplitude in m",
        "omega_rad_s": w,
        "nonsmooth_coefficient": k,
        "nonsmooth_exponent": ly.nonsmooth_exponent,
        "normal_form": "d rho/dt = sigma rho + K rho^e + w l1 rho^3, 2 rho = amplitude of the " + big,
        "onset": ly.onset,
        "amplitude_ratio_piston_to_displacer": float(abs(ly.q[2]) / abs(ly.q[0])) if abs(ly.q[0]) else None,
        "reference_growth_rate_per_s": sigma,
        "reference_parameter_distance": sigma / abs(slope) if slope else None,
        "cycle_amplitude_past_onset_m": stable_past,
        "threshold_amplitude_before_onset_m": threshold,
        "local_validity_m": valid,
    }
    where = f" 1 % past it (sigma = {sigma:.2g} 1/s)" if slope and value else f" at sigma = {sigma:.2g} 1/s past it"
    lead = (f"K = {k:.3g} (head loss, order rho^{e:.2g})" if k else "no non-smooth term") + f", l1 = {l1:.3g}"
    if ly.onset == "supercritical":
        txt = f"{lead}: a small stable cycle"
        if stable_past is not None:
            txt += f" of {stable_past:.2g} m{where}"
        if k < 0 and l1 > 0:
            rf = -k / (2 * w * l1)
            txt += (f"; it folds at {2 * rf:.2g} m ({k * k / (4 * w * l1):.2g} 1/s past the onset), "
                    f"beyond which the engine jumps to a large oscillation")
    elif ly.onset == "subcritical":
        txt = f"{lead}: no small stable cycle, the rest state loses stability to a jump"
        if threshold is not None:
            txt += f"; a pluck larger than {threshold:.2g} m already grows{where.replace('past', 'before')}"
        if k > 0 and l1 < 0:
            txt += f"; it jumps to a cycle of about {2 * k / (w * -l1):.2g} m (the cubic term saturates it)"
    else:
        txt = f"{lead}: degenerate (higher-order terms decide)"
    if (stable_past or 0) > valid or (threshold or 0) > valid:
        txt += f" (amplitudes above {valid:.2g} m are beyond this local analysis: the forces are no longer weakly nonlinear)"
    out["explanation"] = txt
    return out


def _crossing_dict(c: Crossing, p_at: EngineParams, tec_max_k: float | None, kind: str) -> dict:
    out = {
        "found": True,
        "parameter": c.parameter,
        "value": c.value,
        "frequency_hz": c.frequency_hz,
        "mode": c.mode,
        "unstable": c.onset,
        "growth_rate_slope": c.speed_per_s,
        "static_instability_there": c.static_unstable,
    }
    if kind == "hot":
        out["temperature_difference_k"] = c.value - p_at.t_k
        if tec_max_k is not None:
            out["tec_max_k"] = tec_max_k
            out["within_tec_limit"] = bool(c.value <= tec_max_k)
    out["lyapunov"] = _lyapunov_dict(p_at, c.speed_per_s, c.value)
    return out


def _first_onset(crossings: list[Crossing], direction: str) -> Crossing | None:
    """The first crossing, going along the scan, at which the engine starts to self-oscillate."""
    for c in crossings:
        if c.onset == direction:
            return c
    return None


def _intervals(values: np.ndarray, crossings: list[Crossing], make) -> list[list[float | None]]:
    """[lo, hi] ranges of the scanned parameter in which an eigenvalue pair grows (None: open end)."""
    spans, lo = [], (float(values[0]) if growth_rate(make(values[0])) > 0 else None)
    for c in sorted(crossings, key=lambda c: c.value):
        if c.onset == "above":
            lo = c.value
        elif lo is not None or not spans:
            spans.append([lo, c.value])
            lo = None
    if lo is not None:
        spans.append([lo, None])
    return spans


def hopf_analysis(p: EngineParams, tec_max_k: float | None = None) -> dict:
    """Hopf points in hot-end temperature, load damping and rod diameter (see module doc)."""
    out: dict = {}
    if is_block_triangular(p):
        reason = ("the displacer is not coupled back: with turbulent friction (dP ~ u|u|^0.8, eq. 2.33-2.35, as "
                  "printed) the pressure loss has no linear part and the pressure acts on both faces of the "
                  "displacer equally (no rod), so the Jacobian is block-triangular; the displacer's pair is fixed "
                  "by its magnet alone at every T_h and load damping, and no Hopf point exists"
                  if p.friction_model == "turbulent" else
                  "nothing couples the piston back to the displacer (no laminar loss, no rod)")
        out["hot_temperature_k"] = {"found": False, "reason": reason}
        out["linear_damping"] = {"found": False, "reason": reason}
    else:
        values, make = _hot_scan(None, p)
        crossings = find_crossings(make, values, "hot_temperature_k")
        first = _first_onset(crossings, "above")
        if first is not None:
            out["hot_temperature_k"] = _crossing_dict(first, make(first.value), tec_max_k, "hot")
            out["hot_temperature_k"]["self_oscillating_intervals"] = _intervals(values, crossings, make)
        else:
            p_inf = make(values[-1])
            g_inf = growth_rate(p_inf)
            slow = max((m for m in modes(p_inf) if m.oscillatory), key=lambda m: m.growth_rate)
            out["hot_temperature_k"] = {
                "found": False,
                "reason": (f"no Hopf point for T_k < T_h <= T_k + {DT_MAX_K:.0f} K: the largest oscillatory growth "
                           f"rate stays {'negative' if g_inf < 0 else 'positive'} ({g_inf:.3g} 1/s at T_h = "
                           f"{values[-1]:.0f} K, where the {slow.name} mode's gas drive {slow.budget['gas_drive']:.3g} "
                           f"1/s is {abs(slow.budget['gas_drive'] / slow.budget['own_losses']):.2g} of its own losses)"
                           if slow.budget["own_losses"] else f"{values[-1]:.0f} K)"),
                "growth_rate_at_max_per_s": g_inf,
            }
        values, make = _damping_scan(p)
        crossings = find_crossings(make, values, "linear_damping")
        spans = _intervals(values, crossings, make)
        if crossings:
            # The boundary nearest to the setup's damping: how much less (or more) would have let it.
            c = min(crossings, key=lambda c: abs(math.log(max(c.value, 1e-300) / max(p.f_l, 1e-300))))
            out["linear_damping"] = _crossing_dict(c, make(c.value), None, "damping")
            out["linear_damping"]["setup_value"] = p.f_l
            out["linear_damping"]["self_oscillating_intervals"] = spans
        else:
            g0 = growth_rate(make(0.0))
            out["linear_damping"] = {
                "found": False,
                "reason": (f"no Hopf point for load damping >= 0: even without load the largest oscillatory growth "
                           f"rate is {g0:.3g} 1/s" if g0 < 0 else
                           f"self-oscillates at every load damping up to {values[-1]:.3g} N s/m"),
                "growth_rate_without_load_per_s": g0,
                "self_oscillating_intervals": spans,
            }
    values, make, d0 = _rod_scan(p)
    all_rod = find_crossings(make, values, "rod_diameter")
    crossings = [c for c in all_rod if c.onset == "above"]
    if crossings:
        c = crossings[0]
        out["rod_diameter"] = _crossing_dict(c, make(c.value), None, "rod")
        out["rod_diameter"]["setup_value"] = d0
        out["rod_diameter"]["self_oscillating_intervals"] = _intervals(values, all_rod, make)
        out["rod_diameter"]["note"] = "beyond the printed model: a displacer rod (eq. 2.25-2.30) at the setup's T_h"
    else:
        out["rod_diameter"] = {"found": False, "reason": f"no Hopf point for rod diameters up to {ROD_MAX_M * 1e3:.0f} mm"}
    return out


def _static_threshold(p: EngineParams) -> dict | None:
    """Hot-end temperatures at which a real eigenvalue is positive (the piston has no restoring force)."""
    dts = np.geomspace(0.1, DT_MAX_K, 240)
    unstable = []
    for dt in dts:
        w = np.linalg.eigvals(jacobian(p.with_hot_temperature(p.t_k + dt)))
        real = w[np.abs(w.imag) <= NEUTRAL * np.abs(w)]
        unstable.append(bool(real.size and real.max() > 0))
    if not any(unstable):
        return None

    def g(t_h):
        return -float(np.linalg.det(engine.linear_stiffness(p.with_hot_temperature(t_h))))

    edges = []
    for i in range(len(dts) - 1):
        if unstable[i] != unstable[i + 1]:
            try:
                edges.append(brentq(g, p.t_k + dts[i], p.t_k + dts[i + 1]))
            except ValueError:
                edges.append(p.t_k + 0.5 * (dts[i] + dts[i + 1]))
    return {"unstable_at_lowest": unstable[0], "unstable_at_highest": unstable[-1], "edges_k": edges}


def _reasons(p: EngineParams, mds: list[Mode], hopf: dict, tec_max_k: float | None) -> list[str]:
    out = []
    osc = [m for m in mds if m.oscillatory]
    if is_block_triangular(p):
        out.append(hopf["hot_temperature_k"]["reason"] + ".")
    for m in osc:
        b = m.budget
        drive, losses = b["gas_drive"], b["own_losses"]
        parts = [f"{label} {b[key]:+.3g}" for key, label in (("load_damping", "load"), ("cooler_loss", "cooler loss"),
                                                           ("displacer_friction", "friction")) if b[key]]
        budget = (f"growth rate {m.growth_rate:+.3g} 1/s = own losses {losses:+.3g} ({', '.join(parts) or 'none'}) "
                  f"+ gas drive {drive:+.3g}")
        if m.growth_rate < -NEUTRAL * abs(m.eigenvalue):
            if drive > 0 and losses < 0:
                why = f"the losses exceed the gas drive {-losses / drive:.3g} times"
            elif drive <= 0:
                why = "the gas coupling damps this mode instead of driving it"
            else:
                why = "damped"
        elif m.growth_rate > NEUTRAL * abs(m.eigenvalue):
            why = "the gas drive exceeds the losses: it self-oscillates"
        else:
            why = "undamped: on the imaginary axis"
        out.append(f"{m.name} mode ({m.natural_frequency_hz:.3g} Hz): {budget}: {why}")
    hot = hopf["hot_temperature_k"]
    if hot.get("found"):
        txt = (f"it would self-oscillate above T_h = {hot['value']:.0f} K (dT = {hot['temperature_difference_k']:.0f} K, "
               f"{hot['mode']} mode at {hot['frequency_hz']:.3g} Hz)")
        if tec_max_k is not None and not hot["within_tec_limit"]:
            txt += f", beyond the TEC's limit max_c = {tec_max_k - CELSIUS:.0f} C (dT = {tec_max_k - p.t_k:.0f} K)"
        out.append(txt)
    elif not is_block_triangular(p):
        out.append(hot["reason"])
    lin = hopf["linear_damping"]
    if lin.get("found"):
        spans = ", ".join(f"{a if a is not None else 0:.3g} to {b:.3g}" if b is not None else f"above {a:.3g}"
                          for a, b in lin.get("self_oscillating_intervals", []))
        if lin["value"] < p.f_l:
            out.append(f"it would self-oscillate with load damping below {lin['value']:.3g} N s/m (the setup has "
                       f"{p.f_l:.3g}, {p.f_l / lin['value']:.3g} times more; self-oscillating for {spans} N s/m)")
        else:
            out.append(f"it would self-oscillate with load damping of {spans} N s/m (the setup has {p.f_l:.3g})")
    elif not is_block_triangular(p):
        out.append(lin["reason"])
    rod = hopf.get("rod_diameter", {})
    if rod.get("found") and rod.get("setup_value", 0) < rod["value"]:
        txt = (f"a displacer rod of {rod['value'] * 1e3:.3g} mm or more (eq. 2.30, beyond the printed model) "
               f"would let it self-oscillate at the setup's T_h")
        if p.c_d == 0:
            c = linear_damping(p)
            txt += (f" (the displacer's only damping here is the cooler's laminar loss, {c[0, 0]:.2g} N s/m: "
                    f"any rod friction raises that diameter)")
        out.append(txt)
    return out


def stability_report(setup, sweeps: Sequence[str] = (), plot=None) -> dict:
    """Everything ``fpse-lab stability`` prints, as a JSON-ready dict (see module doc)."""
    parsed = [parse_sweep(s) for s in sweeps]
    model = SetupModel(setup)
    p = model.params()
    tec_max_k = setup.tec.limits.max_c + CELSIUS if getattr(setup, "tec", None) is not None else None
    mds = modes(p)
    growth = max(m.growth_rate for m in mds)
    osc_growth = max((m.growth_rate for m in mds if m.oscillatory), default=-math.inf)
    lam_abs = max(abs(m.eigenvalue) for m in mds)
    static_unstable = any(not m.oscillatory and m.growth_rate > NEUTRAL * lam_abs for m in mds)
    self_osc = osc_growth > NEUTRAL * lam_abs
    neutral = not self_osc and osc_growth >= -NEUTRAL * lam_abs
    hopf = hopf_analysis(p, tec_max_k)
    if self_osc:
        verdict = "self-oscillates: an eigenvalue pair has a positive real part (the rest state is unstable)"
    elif static_unstable:
        verdict = "statically unstable: a real eigenvalue is positive (the piston has no restoring force)"
    elif neutral:
        verdict = ("marginal: an eigenvalue pair lies on the imaginary axis; the linearisation cannot decide, "
                   "the nonlinear loss damps free oscillations slowly")
    else:
        verdict = "stable: every free oscillation decays; it does not self-oscillate"
    report = {
        "setup": setup.name,
        "model": {
            "equations": "thesis eq. 4.2-4.3 with F = 1 - a x_p + b x_d of deviations from mid-stroke (eq. 2.24)",
            "friction_model": p.friction_model,
            "magnet_convention": setup.engine.piston.magnet.convention,
            "hot_temperature_k": p.t_h,
            "cold_temperature_k": p.t_k,
            "temperature_difference_k": p.t_h - p.t_k,
            "tec_max_k": tec_max_k,
            "block_triangular": is_block_triangular(p),
        },
        "equilibrium": _equilibrium(p),
        "jacobian": jacobian(p).tolist(),
        "eigenvalues": [_c(complex(z)) for z in np.linalg.eigvals(jacobian(p))],
        "modes": [_mode_dict(m) for m in mds],
        "max_growth_rate_per_s": growth,
        "stable": bool(growth < -NEUTRAL * lam_abs),
        "self_oscillates": bool(self_osc),
        "verdict": verdict,
        "hopf": hopf,
        "reasons": [],
        "sweeps": [],
        "plot": None,
    }
    static = _static_threshold(p)
    if static:
        report["static_instability"] = static
    report["reasons"] = _reasons(p, mds, hopf, tec_max_k)
    if static and static["edges_k"]:
        edges = static["edges_k"]
        if len(edges) == 1:
            side = "below" if static["unstable_at_lowest"] else "above"
            txt = f"{side} T_h = {edges[0]:.0f} K"
        else:
            txt = "between the hot-end temperatures " + ", ".join(f"{e:.0f} K" for e in edges)
        report["reasons"].append(f"a real eigenvalue is positive {txt}: the piston's total stiffness is negative "
                                 f"there (a static instability, not an oscillation)")
    for sw in parsed:
        report["sweeps"].append(sweep(model, sw))
    if plot is not None:
        from .stability_plots import plot_report
        plot_report(report, plot, p)
        report["plot"] = str(plot)
    return json_safe(report)


def sweep(model: SetupModel, sw: Sweep) -> dict:
    """Eigenvalues (root locus) and growth rate over one parameter; Hopf points between samples."""
    eig, growth, freqs, zetas = [], [], [], []
    for v in sw.values:
        p = model.params(sw.parameter, v, sw.path or None, sw.text)
        mds = modes(p)
        w = np.linalg.eigvals(jacobian(p))
        eig.append([_c(complex(z)) for z in sorted(w, key=lambda z: (-z.imag, z.real))])
        growth.append(max(m.growth_rate for m in mds))
        freqs.append([{"mode": m.name, "oscillatory": m.oscillatory, "hz": m.natural_frequency_hz} for m in mds])
        zetas.append([{"mode": m.name, "oscillatory": m.oscillatory, "zeta": m.damping_ratio} for m in mds])

    def make(v):
        return model.params(sw.parameter, v, sw.path or None, sw.text)

    crossings = find_crossings(make, sw.values, sw.parameter)
    return {
        "text": sw.text,
        "parameter": sw.parameter,
        "key": "engine." + ".".join(sw.path) if sw.path else DERIVED.get(sw.parameter, sw.parameter),
        "values": sw.values.tolist(),
        "eigenvalues": eig,
        "max_growth_rate_per_s": growth,
        "natural_frequency_hz": freqs,
        "damping_ratio": zetas,
        "hopf_points": [{"value": c.value, "frequency_hz": c.frequency_hz, "mode": c.mode, "unstable": c.onset,
                         "lyapunov": _lyapunov_dict(make(c.value), c.speed_per_s, c.value)} for c in crossings],
    }


# --- text ------------------------------------------------------------------------------------

def format_text(report: dict) -> str:
    """The report as a short, readable text (``fpse-lab stability`` without --json)."""
    m = report["model"]
    eq = report["equilibrium"]
    k = eq["stiffness_n_per_m"]
    lines = [f"stability of {report['setup']}: T_h = {m['hot_temperature_k']:.1f} K, T_k = {m['cold_temperature_k']:.1f} K "
             f"(dT = {m['temperature_difference_k']:.1f} K), friction {m['friction_model']}",
             f"equilibrium: magnet gaps displacer {eq['displacer_gap_m'] * 1e3:.2f} mm, piston {eq['piston_gap_m'] * 1e3:.2f} mm "
             f"at P = P_m = {eq['pressure_pa']:.0f} Pa (residual {eq['residual_m_s2']:.1e} m/s^2)",
             f"stiffness (N/m): displacer {k['displacer_total']:.4g} (magnet {k['displacer_magnet']:.4g}); piston "
             f"{k['piston_total']:.4g} = magnet {k['piston_magnet']:.4g} + gas {k['piston_gas']:.4g} + extra {k['piston_extra']:.4g}",
             "modes:"]
    for md in report["modes"]:
        lam = md["eigenvalue"]
        lines.append(f"  {md['name']:9s} lambda = {lam['re']:+.4g} {lam['im']:+.4g}i 1/s   f_n = {md['natural_frequency_hz']:.4g} Hz  "
                     f"zeta = {md['damping_ratio']:.4g}")
    lines.append(f"verdict: {report['verdict']}")
    for r in report["reasons"]:
        lines.append(f"  - {r}")
    for key, label in (("hot_temperature_k", "hot-end temperature"), ("linear_damping", "load damping"),
                       ("rod_diameter", "rod diameter")):
        h = report["hopf"].get(key)
        if not h:
            continue
        if h.get("found"):
            ly = h["lyapunov"]
            unit = {"hot_temperature_k": "K", "linear_damping": "N s/m", "rod_diameter": "m"}[key]
            lines.append(f"Hopf point in {label}: {h['value']:.5g} {unit}, {h['frequency_hz']:.4g} Hz ({h['mode']} mode); "
                         f"onset {ly.get('onset')}: {ly.get('explanation')}")
        else:
            lines.append(f"Hopf point in {label}: none ({h['reason']})")
    for sw in report["sweeps"]:
        g = sw["max_growth_rate_per_s"]
        lines.append(f"sweep {sw['text']}: max growth rate {min(g):.4g} ... {max(g):.4g} 1/s; "
                     + (", ".join(f"Hopf at {h['value']:.5g} ({h['unstable']})" for h in sw["hopf_points"]) or "no Hopf point"))
    if report.get("plot"):
        lines.append(f"plot: {report['plot']}")
    return "\n".join(lines)
