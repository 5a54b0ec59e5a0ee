"""The two-degree-of-freedom magnetic-spring engine (thesis eq. 4.2-4.3), in SI units.

State y = (x_d, xdot_d, x_p, xdot_p): displacer and power-piston displacements from their
equilibrium (mid-stroke) positions, in m and m/s. The magnet gaps are z = z0 + x, where the
equilibrium gaps z0 carry each piston's weight (eq. 4.4; eq. 4.5 with F = 1 at mid-stroke).

    m_d xddot_d = A_d dP(u) - A_r (P - P_s) + F_mag,d(z_d) - m_d g - c_d xdot_d        (4.2, 2.30)
    m_p xddot_p = phi A_p (P_m - P) - (f_l + f_c x_p^2) xdot_p + F_mag,p(z_p) - m_p g
                  - k_x x_p + F_ext(t)                                                   (4.3)

with P = P_m / F, F = 1 - a x_p + b x_d (eq. 2.18, 2.24), the flow loss dP of eq. 2.43 (see
``schmidt``), the gas-spring rod P_s = P_m (1 + c x_d)^-gamma, c = A_r / V_sm (eq. 2.25-2.28),
and these choices where the thesis contradicts itself (NOTES.md):

- the cubic load acts on the deviation x_p, as Ulusoy's (A.6), not on the absolute gap;
- F uses deviations from mid-stroke (eq. 2.24), not absolute gaps (Exp1);
- dP has eq. 2.43's sign; viscosity is Martini's correlation in micropoise.

Effective parameters beyond the printed model, each 1 or 0 by default: ``phi``
(gas_stiffness_factor) scales the Schmidt pressure force on the piston, ``k_x``
(extra_stiffness) is a linear spring on the piston about equilibrium, each magnet's
``strength_factor`` scales M^2 R^4, ``c_d`` is displacer rod friction, and ``F_ext(t, y)`` is an
external force (the finger that plucks the piston in the simulated rig). ``phi`` and ``k_x`` are
knobs a fit can turn, not mechanisms: docs/engine-model.md compares them with the physical
candidates (a leak, dead volume, eddy currents, a spring between the two magnets).

One source, several forms. ``_rhs_source`` writes the equations once, as float statements;
``make_fast_rhs`` compiles that text into a function and ``make_inline_rhs`` inlines it into the
generated DOP853 step loop (``integrate.dop853``). Three forms exist for speed or accuracy and are
checked against that source term by term in tests/model/test_engine.py: ``make_vector_rhs``
(numpy, states of shape (4, m), or (4, N, m) for N engines), ``smooth_deviation_rhs`` (the smooth
part written as deviations from rest, for the Lyapunov coefficient) and ``linear_stiffness`` (the
restoring forces' derivative at rest). ``make_rhs`` wraps the fast form for arrays.

Integration: DOP853 (8th-order Dormand-Prince) with rtol = 1e-10 and absolute tolerances
1e-12 m and 1e-10 m/s, dense output at the requested times, in ``integrate.dop853``: the same
method, error norm and step control as scipy's ``solve_ivp`` (``method="scipy"``), so the same
steps and accuracy, about six times faster (benchmarks/engine_speed.py). Every integration is
bounded by a step budget and raises ``integrate.IntegrationError`` (with the time reached) when
it cannot go on. ``simulate_batch`` integrates many parameter sets as one numpy system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from . import integrate, magnetic, schmidt

RTOL = 1e-10
ATOL = np.array([1e-12, 1e-10, 1e-12, 1e-10])


@dataclass(frozen=True)
class EngineParams:
    """Every physical parameter of the engine, SI units (see the setup schema for meanings)."""

    m_d: float
    m_p: float
    a_d: float
    a_p: float
    a_r: float
    v_sm: float
    gamma: float
    a_k: float
    d_h: float
    length: float
    v_em: float
    v_cm: float
    v_h: float
    v_r: float
    v_k: float
    p_m: float
    t_k: float
    t_h: float
    rho: float
    k_h: float
    cf: float
    n: float
    friction_model: str
    c_mag_d: float  # pi mu0 M^2 R^4 / 4 of the displacer's magnet pair (N m^2), strength factor included
    t_mag_d: float
    c_mag_p: float
    t_mag_p: float
    f_l: float
    f_c: float
    c_d: float
    phi: float
    k_x: float
    g: float = magnetic.G

    @cached_property  # computed once per instance (a root solve); replace() gives a fresh instance
    def z_d0(self) -> float:
        """Displacer magnet gap at equilibrium (eq. 4.4), m."""
        return magnetic.pair_equilibrium_gap(self.m_d, self.c_mag_d, self.t_mag_d, self.g)

    @cached_property
    def z_p0(self) -> float:
        """Power-piston magnet gap at equilibrium (eq. 4.5 with F = 1 at mid-stroke), m."""
        return magnetic.pair_equilibrium_gap(self.m_p, self.c_mag_p, self.t_mag_p, self.g)

    def with_hot_temperature(self, t_h: float) -> "EngineParams":
        """The same engine with the hot end at ``t_h`` (K)."""
        return replace(self, t_h=t_h)

    def schmidt_ab(self, t_h: float | None = None) -> tuple[float, float]:
        """a, b (1/m) of F = 1 - a x_p + b x_d at ``t_h`` (default: this engine's T_h), eq. 2.14-2.15."""
        t_h = self.t_h if t_h is None else t_h
        s = schmidt.schmidt_s(self.v_em, self.v_cm, t_h, self.t_k, self.v_h, self.v_r, self.v_k)
        return schmidt.schmidt_ab(self.a_p, self.a_d, s, t_h, self.t_k, self.a_r)

    @property
    def viscosity(self) -> float:
        """Gas viscosity in the cooler (Pa s): Martini's correlation at T_k, P_m."""
        return schmidt.martini_viscosity(self.t_k, self.p_m)


def _shape(z: float, t: float) -> float:
    """The bracket of eq. 4.38 (floats or arrays)."""
    return 1.0 / z**2 + 1.0 / (z + 2 * t) ** 2 - 2.0 / (z + t) ** 2


def _pressure_drop_coefficients(p: EngineParams) -> tuple[float, float, float, float, float]:
    """Constants of dP(u) (eq. 2.33-2.36) for the float right-hand side.

    Returns (r_lam, q_head, c_turb, u_cross, expo): dP = r_lam u + q_head u|u| for |u| <= u_cross
    (laminar 16/Re, ``reynolds`` only) and dP = (c_turb |u|^expo + q_head) u|u| above, where
    c_turb |u|^expo = 1/2 rho 4 C_f Re^n L / d_h. ``turbulent`` has u_cross = 0 (no laminar part).
    """
    mu = p.viscosity
    q_head = 0.5 * p.rho * p.k_h
    c_turb = 0.5 * p.rho * 4.0 * p.cf * (p.rho * p.d_h / mu) ** p.n * p.length / p.d_h
    if p.friction_model == "reynolds":
        r_lam = schmidt.laminar_resistance(p.rho, mu, p.d_h, p.length, "reynolds")
        if 1.0 + p.n > 0:  # 16/Re = C_f Re^n at Re_x: laminar below it, turbulent above
            re_x = (16.0 / p.cf) ** (1.0 / (1.0 + p.n))
            u_cross = re_x * mu / (p.rho * p.d_h)
        else:  # the turbulent correlation never falls below 16/Re: always laminar
            u_cross = math.inf
    else:
        r_lam, u_cross = 0.0, 0.0
    return r_lam, q_head, c_turb, u_cross, p.n


def _rhs_source(p: EngineParams, hot: bool, force: bool) -> tuple[str, dict]:
    """The engine equations as statements for ``integrate.InlineRHS`` (state X0..X3, time T).

    The one place the equations are written out in floats; ``make_fast_rhs`` compiles the same
    text into a function. Outputs D1, D3 (accelerations); D0 = X1 and D2 = X3 are aliases.
    """
    r_lam, q_head, c_turb, u_cross, expo = _pressure_drop_coefficients(p)
    a_const, b_const = p.schmidt_ab()
    k = {
        "p_m": p.p_m, "a": a_const, "b": b_const, "cu_p": p.a_p / p.a_k, "cu_d": 2.0 * p.a_d / p.a_k,
        "r_lam": r_lam, "q_head": q_head, "c_turb": c_turb, "u_cross": u_cross, "expo": expo,
        "z_d0": p.z_d0, "t_d": p.t_mag_d, "t_d2": 2.0 * p.t_mag_d, "a_d": p.a_d, "c_mag_d": p.c_mag_d,
        "w_d": p.m_d * p.g, "c_d": p.c_d, "a_r": p.a_r, "c_rod": p.a_r / p.v_sm if p.a_r else 0.0, "mgamma": -p.gamma,
        "z_p0": p.z_p0, "t_p": p.t_mag_p, "t_p2": 2.0 * p.t_mag_p, "phi_ap": p.phi * p.a_p, "c_mag_p": p.c_mag_p,
        "w_p": p.m_p * p.g, "f_l": p.f_l, "f_c": p.f_c, "k_x": p.k_x, "inv_md": 1.0 / p.m_d, "inv_mp": 1.0 / p.m_p,
    }
    lines = []
    if hot:
        lines.append("a, b = AB(T)")
    lines += [
        "pr = p_m / (1.0 - a * X2 + b * X0)",  # Schmidt pressure, eq. 2.18 / 2.24
        "u = cu_p * X3 - cu_d * X1",  # cooler flow speed, eq. 2.43's sign
        "au = u if u >= 0.0 else -u",
        "if au <= u_cross:",  # laminar 16/Re (reynolds), eq. 2.35 below the crossover
        "    dp = (r_lam + q_head * au) * u",
        "else:",
        "    dp = (c_turb * au ** expo + q_head) * u * au",
        "z = z_d0 + X0",
        "z1 = z + t_d",
        "z2 = z + t_d2",
        "fd = a_d * dp + c_mag_d * (1.0 / (z * z) + 1.0 / (z2 * z2) - 2.0 / (z1 * z1)) - w_d - c_d * X1",
    ]
    if p.a_r:
        lines.append("fd -= a_r * (pr - p_m * (1.0 + c_rod * X0) ** mgamma)")  # rod, eq. 2.28, 2.30
    lines += [
        "z = z_p0 + X2",
        "z1 = z + t_p",
        "z2 = z + t_p2",
        "fp = (phi_ap * (p_m - pr) - (f_l + f_c * X2 * X2) * X3"
        " + c_mag_p * (1.0 / (z * z) + 1.0 / (z2 * z2) - 2.0 / (z1 * z1)) - w_p - k_x * X2)",
    ]
    if force:
        lines.append("fp += FORCE(T, (X0, X1, X2, X3))")
    lines += ["D1 = fd * inv_md", "D3 = fp * inv_mp"]
    return "\n".join(lines) + "\n", k


def _hot_ab(p: EngineParams, hot_temperature: Callable[[float], float]):
    cache = {"t_h": p.t_h, "ab": p.schmidt_ab()}

    def ab(t: float) -> tuple[float, float]:
        t_h = hot_temperature(t)
        if t_h != cache["t_h"]:
            cache["t_h"], cache["ab"] = t_h, p.schmidt_ab(t_h)
        return cache["ab"]

    return ab


def make_inline_rhs(p: EngineParams, hot_temperature: Callable[[float], float] | None = None,
                    force: Callable[[float, tuple], float] | None = None) -> integrate.InlineRHS:
    """The engine equations as an ``integrate.InlineRHS`` (see ``make_fast_rhs``)."""
    source, k = _rhs_source(p, hot_temperature is not None, force is not None)
    if hot_temperature is not None:
        k["AB"] = _hot_ab(p, hot_temperature)
    if force is not None:
        k["FORCE"] = force
    names = tuple(sorted(k))
    k = {n: float(v) if isinstance(v, (int, float)) else v for n, v in k.items()}  # no numpy scalars: slow
    fun = _compile(source, names, tuple(k[n] for n in names))
    vfun = make_vector_rhs(p) if hot_temperature is None and force is None else None
    return integrate.InlineRHS(source, 4, names, tuple(k[n] for n in names), fun, vfun, ((0, 1), (2, 3)))


_COMPILED: dict[tuple, Callable] = {}


def _compile(source: str, names: tuple[str, ...], values: tuple) -> Callable[..., tuple]:
    key = (source, names)
    if key not in _COMPILED:
        body = "".join("    " + line + "\n" for line in source.splitlines())
        text = (f"def make({', '.join(names)}):\n    def rhs(T, X0, X1, X2, X3):\n"
                + "".join("    " + line + "\n" for line in body.splitlines())
                + "        return X1, D1, X3, D3\n    return rhs\n")
        ns: dict = {}
        exec(compile(text, "<engine rhs>", "exec"), ns)
        _COMPILED[key] = ns["make"]
    return _COMPILED[key](*values)


def make_fast_rhs(p: EngineParams, hot_temperature: Callable[[float], float] | None = None,
                  force: Callable[[float, tuple], float] | None = None) -> Callable[..., tuple]:
    """The engine equations as ``f(t, x_d, v_d, x_p, v_p) -> (4 floats)``, for ``integrate.dop853``.

    The flow loss of eq. 2.33-2.36 is written out: below the laminar-turbulent crossover
    (``reynolds``) dP = 32 mu L u / d_h^2 + 1/2 rho k_h u|u|, above it 1/2 rho (4 C_f Re^n L/d_h
    + k_h) u|u|. ``hot_temperature(t)`` (K) overrides ``p.t_h``; ``force(t, y)`` (N, y a tuple)
    is an external force on the power piston.
    """
    return make_inline_rhs(p, hot_temperature, force).fun


def make_vector_rhs(p: EngineParams | Sequence[EngineParams]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``f(t, Y)`` for states ``Y`` of shape (4, m): the equations of ``_rhs_source`` in numpy.

    With one EngineParams every column is the same engine; with a sequence of N, ``Y`` is
    (4, N, m) and row i of each state is engine i (``simulate_batch``). No callbacks.
    """
    many = not isinstance(p, EngineParams)
    ks = [_rhs_source(q, False, False)[1] for q in (p if many else [p])]
    # One engine per column: constants of shape (N, 1) broadcast against states (N, m).
    k = {n: np.array([float(c[n]) for c in ks])[:, None] if many else float(ks[0][n]) for n in ks[0]}
    rod = any(c["a_r"] for c in ks)

    def rhs(t, y):
        x_d, v_d, x_p, v_p = y
        pr = k["p_m"] / (1.0 - k["a"] * x_p + k["b"] * x_d)
        u = k["cu_p"] * v_p - k["cu_d"] * v_d
        au = np.abs(u)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            turbulent = (k["c_turb"] * au ** k["expo"] + k["q_head"]) * u * au
        dp = np.where(au <= k["u_cross"], (k["r_lam"] + k["q_head"] * au) * u, turbulent)
        fd = (k["a_d"] * dp + k["c_mag_d"] * _shape(k["z_d0"] + x_d, k["t_d"]) - k["w_d"] - k["c_d"] * v_d)
        if rod:
            fd = fd - k["a_r"] * (pr - k["p_m"] * (1.0 + k["c_rod"] * x_d) ** k["mgamma"])
        fp = (k["phi_ap"] * (k["p_m"] - pr) - (k["f_l"] + k["f_c"] * x_p * x_p) * v_p
              + k["c_mag_p"] * _shape(k["z_p0"] + x_p, k["t_p"]) - k["w_p"] - k["k_x"] * x_p)
        return np.array([v_d, fd * k["inv_md"], v_p, fp * k["inv_mp"]])

    return rhs


def simulate_batch(params: Sequence[EngineParams], t_eval: np.ndarray, y0, rtol: float = RTOL, atol=ATOL) -> np.ndarray:
    """Integrate N engines at once (one numpy system of shape (4, N), shared steps).

    ``y0`` is (4,) or (4, N); returns the states at ``t_eval``, shape (4, N, len(t_eval)).
    Each engine is integrated to at least the accuracy it would get alone: the step is the
    smallest any of them needs. Use it for parameter studies (amplitude maps, sweeps).
    """
    params = list(params)
    y0 = np.broadcast_to(np.asarray(y0, dtype=float).reshape(4, -1), (4, len(params)))
    return integrate.dop853_batch(make_vector_rhs(params), t_eval, y0, rtol, atol).y


def make_rhs(p: EngineParams, hot_temperature: Callable[[float], float] | None = None,
             force: Callable[[float], float] | None = None) -> Callable[[float, np.ndarray], np.ndarray]:
    """The right-hand side f(t, y) of the engine equations, y and f arrays of 4.

    ``hot_temperature(t)`` (K) overrides ``p.t_h``; ``force(t, y)`` (N) is an external force on
    the power piston (it may depend on the state, like a finger holding it). Both default to none.
    """
    fast = make_fast_rhs(p, hot_temperature, force)

    def rhs(t: float, y) -> np.ndarray:
        return np.array(fast(t, float(y[0]), float(y[1]), float(y[2]), float(y[3])))

    return rhs


def simulate(p: EngineParams, t_eval: np.ndarray, y0=(0.0, 0.0, 0.0, 0.0), hot_temperature=None, force=None,
             rtol: float = RTOL, atol=ATOL, method: str = "fast", max_steps: int = integrate.MAX_STEPS) -> np.ndarray:
    """Integrate the engine from ``t_eval[0]`` with state ``y0``; the states at ``t_eval``.

    Parameters
    ----------
    p : EngineParams
        The engine.
    t_eval : array_like
        Increasing output times, s.
    y0 : sequence of 4 floats
        (x_d, xdot_d, x_p, xdot_p) at ``t_eval[0]``, m and m/s from equilibrium.
    hot_temperature : callable, optional
        ``hot_temperature(t)`` in K, overriding ``p.t_h``.
    force : callable, optional
        ``force(t, y)`` in N on the power piston (``y`` a tuple of 4 floats).
    rtol, atol : float, float or sequence of 4
        Integration tolerances.
    method : {"fast", "scipy"}
        "fast" runs ``integrate.dop853`` on the inlined float equations: the same method,
        tolerances and steps as "scipy" (``solve_ivp(method="DOP853")``), about six times faster.
    max_steps : int
        Step budget of the "fast" method (``integrate.MAX_STEPS``).

    Returns
    -------
    ndarray
        States, shape (4, len(t_eval)).

    Raises
    ------
    integrate.IntegrationError
        The integration could not reach ``t_eval[-1]`` (its ``.t`` is the time reached, s).
    """
    t_eval = np.asarray(t_eval, dtype=float)
    if t_eval.size == 1:
        return np.asarray(y0, dtype=float).reshape(4, 1)
    if method == "fast":
        return integrate.dop853(make_inline_rhs(p, hot_temperature, force), t_eval, y0, rtol, atol,
                                max_steps=max_steps).y
    if method != "scipy":
        raise ValueError(f"method must be 'fast' or 'scipy', got {method!r}")
    sol = solve_ivp(make_rhs(p, hot_temperature, force), (t_eval[0], t_eval[-1]), np.asarray(y0, dtype=float),
                    method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise integrate.IntegrationError(sol.t[-1] if sol.t.size else t_eval[0], t_eval[-1], sol.message)
    return sol.y


def linear_stiffness(p: EngineParams, t_h: float | None = None) -> np.ndarray:
    """2x2 stiffness matrix K (N/m) of the linearised restoring forces about equilibrium, coords (x_d, x_p)."""
    a, b = p.schmidt_ab(t_h)
    k_mag_d = magnetic.pair_stiffness(p.z_d0, p.c_mag_d, p.t_mag_d)
    k_mag_p = magnetic.pair_stiffness(p.z_p0, p.c_mag_p, p.t_mag_p)
    # Rod: -A_r (P - P_s) ~ -A_r P_m ((gamma c - b) x_d + a x_p); piston: phi A_p (P_m - P) ~ -phi A_p P_m (a x_p - b x_d).
    c_rod = p.a_r / p.v_sm if p.a_r else 0.0
    k_dd = k_mag_d + p.a_r * p.p_m * (p.gamma * c_rod - b)
    k_dp = p.a_r * p.p_m * a
    k_pd = -p.phi * p.a_p * p.p_m * b
    k_pp = k_mag_p + p.phi * p.a_p * p.p_m * a + p.k_x
    return np.array([[k_dd, k_dp], [k_pd, k_pp]])


def _gap_deviation(z0: float, x: float, t: float) -> float:
    """shape(z0 + x) - shape(z0) of eq. 4.38, written without cancellation."""
    out = 0.0
    for z, s in ((z0, 1.0), (z0 + 2 * t, 1.0), (z0 + t, -2.0)):
        out -= s * x * (2 * z + x) / (z * z * (z + x) ** 2)
    return out


def smooth_deviation_rhs(p: EngineParams) -> Callable[[np.ndarray], np.ndarray]:
    """The smooth part of the engine equations, ``f(y) -> array of 4``, in deviations from rest.

    ``make_fast_rhs`` without the head loss and with only the laminar part of the cooler loss,
    each force written as its change from rest (magnet forces minus the weight they carry,
    P - P_m, P_s - P_m), so that the third differences the Lyapunov coefficient takes do not
    drown in the rounding of ~1 N forces that cancel at rest.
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


def engine_params(cfg, hot_temperature_k: float | None = None) -> EngineParams:
    """EngineParams from a setup's ``engine`` section (``fpse_lab.setupfile.Engine``, read by attribute).

    ``hot_temperature_k`` overrides the section's T_h.
    """
    d, pp = cfg.displacer, cfg.piston

    def constant(moving) -> float:
        mag = moving.magnet
        m = magnetic.magnetization(mag.flux_density_t, mag.convention)
        return mag.strength_factor * magnetic.force_constant(m, mag.radius_m)

    return EngineParams(
        m_d=d.total_mass_kg, m_p=pp.total_mass_kg, a_d=d.area_m2, a_p=pp.area_m2,
        a_r=np.pi * cfg.rod.diameter_m**2 / 4.0, v_sm=cfg.rod.spring_volume_m3, gamma=cfg.rod.gamma,
        a_k=cfg.cooler.flow_area_m2, d_h=cfg.cooler.hydraulic_diameter_m, length=cfg.cooler.length_m,
        v_em=cfg.expansion_volume_m3, v_cm=cfg.compression_volume_m3, v_h=cfg.heater_volume_m3,
        v_r=cfg.regenerator_volume_m3, v_k=cfg.cooler_volume_m3, p_m=cfg.mean_pressure_pa,
        t_k=cfg.cold_temperature_k, t_h=cfg.hot_temperature_k if hot_temperature_k is None else hot_temperature_k,
        rho=cfg.gas_density_kg_m3, k_h=cfg.cooler.head_loss, cf=cfg.cooler.fanning_coefficient,
        n=cfg.cooler.fanning_exponent, friction_model=cfg.cooler.friction_model,
        c_mag_d=constant(d), t_mag_d=d.magnet.thickness_m, c_mag_p=constant(pp), t_mag_p=pp.magnet.thickness_m,
        f_l=cfg.load.linear_damping_n_s_per_m, f_c=cfg.load.cubic_damping_n_s_per_m3, c_d=cfg.displacer_friction_n_s_per_m,
        phi=cfg.effective.gas_stiffness_factor, k_x=cfg.effective.extra_stiffness_n_per_m, g=cfg.gravity_m_s2,
    )
