"""What could make the rig ring at the measured 1.59 Hz / 0.31 and 5.60 Hz / 0.21? The configs'
effective parameters against physically motivated mechanisms, on the linearised engine.

Appendix B's engine (sealed isothermal gas spring, the thesis's magnets, Exp1's load 0.05 N s/m)
rings at 9.0 Hz with zeta 0.004. The configs reach the measured pairs with effective parameters
(config2: gas_stiffness_factor phi and the load f_l; config1: phi, an extra stiffness k_x and f_l):
two or three numbers fitted to two, a fit with no degrees of freedom left, not an explanation.
This module asks, for each candidate mechanism with its own physical parameters, whether it can
produce a measured pair at all (``compare``):

- ``leak``: the gas leaks past the piston with time constant tau, so the gas force is the complex
  stiffness k_s i w tau / (1 + i w tau) (a first-order relaxation of the pressure to P_m): it
  softens and dissipates at once; the load f_l >= 0 adds damping;
- ``dead volume``: a volume V_0 at the cold-end temperature added to the Schmidt volume (eq.
  2.13): a softer sealed gas spring with no loss; f_l carries the damping;
- ``eddy currents``: a conducting body (a neighbouring NdFeB magnet) near the piston's moving
  magnet: a damping force c_e v (``eddy_current_damping`` gives c_e for a coaxial disk), no
  stiffness;
- ``interaction spring``: the "magnetic interference" as a spring k_i between the displacer's and
  the piston's magnets, acting on both (eq. 4.1), as config1's softening would have to;
- ``configs' fit``: phi, k_x, f_l as the setups have them.

Any gas stiffness, sealed or leaking, only adds to the magnet's: the piston's frequency cannot
fall below the magnet alone, sqrt(g/z)/pi = 3.11 Hz at the thesis's gap, so 1.59 Hz needs a
softening force, and the only one on offer (the interaction spring) destabilises the displacer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq, least_squares

from . import engine, linear, magnetic
from .engine import EngineParams

NDFEB_CONDUCTIVITY = 1.0 / 1.5e-6  # S/m: sintered NdFeB, resistivity about 1.4-1.6 uOhm m (datasheets)
EXP1_LOAD = 0.05  # N s/m, Exp1's fl


@dataclass(frozen=True)
class Candidate:
    """One mechanism tried against one measured pair."""

    mechanism: str
    parameters: dict[str, float]  # the mechanism's own parameters at its best match (SI units)
    fn_hz: float  # the piston mode it gives there
    zeta: float
    reproduces: bool  # fn and zeta within 0.5 % and 1 % of the measured pair, with a stable engine
    stable_engine: bool  # no eigenvalue grows (the measured rig decayed)
    why: str


def nominal(p: EngineParams) -> EngineParams:
    """Appendix B's engine of a setup: sealed gas spring (phi = 1), no extra stiffness, Exp1's load."""
    return replace(p, phi=1.0, k_x=0.0, f_l=EXP1_LOAD)


def _pair(j: np.ndarray) -> tuple[float, float, bool]:
    """(fn_hz, zeta) of the oscillatory pair most like the piston (the most damped), and stability."""
    w = np.linalg.eigvals(j)
    osc = w[w.imag > 1e-9 * np.abs(w)]
    stable = bool(np.all(w.real < 0))
    if osc.size == 0:
        return math.nan, math.nan, stable
    lam = osc[np.argmin(osc.real)]
    return abs(lam) / (2 * math.pi), -lam.real / abs(lam), stable


def _piston(p: EngineParams) -> tuple[float, float, bool]:
    """The full linearised engine's piston mode and whether the engine is stable."""
    m = next(m for m in linear.modes(p) if m.name == "piston")
    return m.natural_frequency_hz, m.damping_ratio, bool(max(x.growth_rate for x in linear.modes(p)) < 0)


def sealed_gas_stiffness(p: EngineParams) -> float:
    """A_p P_m a (N/m): the sealed isothermal gas spring on the piston (eq. 2.14, 2.18)."""
    return p.a_p * p.p_m * p.schmidt_ab()[0]


def magnet_stiffness(p: EngineParams) -> float:
    """The piston's magnet spring at its equilibrium gap (N/m)."""
    return magnetic.pair_stiffness(p.z_p0, p.c_mag_p, p.t_mag_p)


def leak_jacobian(p: EngineParams, tau_s: float, f_l: float) -> np.ndarray:
    """The piston with a leaking gas spring: states (x, v, g), g the gas force,
    m v' = -k_mag x - f_l v - g, g' = k_s v - g / tau (g = k_s x i w tau / (1 + i w tau))."""
    k_m, k_s, m = magnet_stiffness(p), sealed_gas_stiffness(p), p.m_p
    return np.array([[0.0, 1.0, 0.0], [-k_m / m, -f_l / m, -1.0 / m], [0.0, k_s, -1.0 / tau_s]])


def piston_dipole(p: EngineParams) -> float:
    """mu0 m (T m^3) of the piston's magnet: mu0 M pi R^2 t, with M R^2 from c = pi mu0 M^2 R^4 / 4."""
    return magnetic.MU0 * math.sqrt(4.0 * p.c_mag_p / (math.pi * magnetic.MU0)) * math.pi * p.t_mag_p


def eddy_current_damping(distance_m: float, mu0_m: float, conductivity: float = NDFEB_CONDUCTIVITY,
                         radius_m: float = 0.0254, thickness_m: float = 0.003175) -> float:
    """Damping c_e (N s/m) of the eddy currents a magnet moving along its axis drives in a coaxial disk.

    The magnet is a point dipole ``mu0_m`` (T m^3); the conducting disk (default: a magnet of
    Appendix B, NdFeB) has its near face ``distance_m`` from it. Quasi-static (the skin depth at
    5 Hz in NdFeB is about 0.3 m, far more than the disk): E_phi = v dA_phi/dz with
    A_phi = mu0 m rho / (4 pi (rho^2 + z^2)^(3/2)), and c_e = sigma * integral of (dA_phi/dz)^2
    over the disk. The point dipole overstates the field closer than about a radius.
    """
    def ring(rho, z):
        return (3.0 * mu0_m * rho * z / (4.0 * math.pi * (rho * rho + z * z) ** 2.5)) ** 2 * 2.0 * math.pi * rho

    return conductivity * quad(lambda z: quad(lambda rho: ring(rho, z), 0.0, radius_m)[0],
                               distance_m, distance_m + thickness_m)[0]


def _match(fn_hz: float, zeta: float, fn_t: float, zeta_t: float) -> bool:
    return bool(abs(fn_hz / fn_t - 1) < 0.005 and abs(zeta / zeta_t - 1) < 0.01)


def _damping_for(zeta_t: float, make: Callable[[float], tuple[float, float, bool]], f0: float) -> float:
    """The load f_l at which ``make(f_l)`` has damping ratio ``zeta_t`` (secant from f0, may be < 0)."""
    def g(f):
        return make(f)[1] - zeta_t
    try:
        return brentq(g, -f0 - 50.0, 50.0) if g(-f0 - 50.0) * g(50.0) < 0 else math.nan
    except ValueError:
        return math.nan


def try_leak(p: EngineParams, fn_t: float, zeta_t: float) -> Candidate:
    """A leak past the piston (complex gas stiffness) and a load f_l >= 0."""
    def at(tau, f_l):
        return _pair(leak_jacobian(p, tau, f_l))

    taus = np.geomspace(1e-5, 10.0, 400)
    fns = np.array([at(t, 0.0)[0] for t in taus])
    lowest = float(np.nanmin(fns))
    if fn_t < lowest:
        return Candidate("leak", {"tau_s": float(taus[np.nanargmin(fns)]), "f_l": 0.0}, lowest,
                         at(taus[np.nanargmin(fns)], 0.0)[1], False, True,
                         f"a leak only removes part of the gas stiffness: the lowest frequency it gives is "
                         f"{lowest:.2f} Hz (the magnet alone), above the measured {fn_t:.2f} Hz")
    # Solve fn and zeta for (log tau, f_l) from each tau where fn crosses the target (f_l = 0).
    best = None
    for i in np.flatnonzero(np.diff(np.sign(fns - fn_t)) != 0):
        sol = least_squares(lambda q: [at(math.exp(q[0]), q[1])[0] / fn_t - 1, at(math.exp(q[0]), q[1])[1] / zeta_t - 1],
                            [math.log(taus[i]), 0.0])
        tau, f_l = math.exp(sol.x[0]), float(sol.x[1])
        fn, z, stable = at(tau, f_l)
        cand = (abs(f_l) if f_l < 0 else 0.0, tau, f_l, fn, z, stable)
        best = cand if best is None or cand[0] < best[0] else best
    assert best is not None  # fns crosses fn_t: it starts below it and ends at the sealed engine's, above
    _, tau, f_l, fn, z, stable = best
    wt = 2 * math.pi * fn_t * tau
    k_s = sealed_gas_stiffness(p)
    c_leak = k_s * tau / (1 + wt * wt)
    zeta_leak = c_leak / (2 * p.m_p * 2 * math.pi * fn_t)
    if f_l < 0:
        return Candidate("leak", {"tau_s": tau, "f_l": f_l, "leak_damping_n_s_per_m": c_leak}, fn, z, False, stable,
                         f"the leak that leaves {wt * wt / (1 + wt * wt):.1%} of the gas stiffness (w tau = {wt:.2f}) "
                         f"dissipates c = {c_leak:.2f} N s/m on its own (zeta {zeta_leak:.2f}), more than the measured "
                         f"{zeta_t:.2f}: it would need a negative load f_l = {f_l:.2f} N s/m")
    return Candidate("leak", {"tau_s": tau, "f_l": f_l, "leak_damping_n_s_per_m": c_leak}, fn, z,
                     _match(fn, z, fn_t, zeta_t) and stable, stable,
                     f"w tau = {wt:.2f} leaves {wt * wt / (1 + wt * wt):.1%} of the gas stiffness; the leak dissipates "
                     f"{c_leak:.2f} N s/m and the load adds {f_l:.2f} N s/m")


def try_dead_volume(p: EngineParams, fn_t: float, zeta_t: float) -> Candidate:
    """A dead volume at the cold end (a softer sealed gas spring, no loss) and a load f_l."""
    def at(v0, f_l):
        return _piston(replace(p, v_k=p.v_k + v0, f_l=f_l))

    far = at(1.0, p.f_l)[0]  # 1 m^3: no gas spring left
    if fn_t <= far:
        return Candidate("dead volume", {"dead_volume_m3": math.inf, "f_l": p.f_l}, far, at(1.0, p.f_l)[1], False, True,
                         f"a dead volume only softens the gas spring: with none left the piston rings at {far:.2f} Hz "
                         f"(the magnet alone), above the measured {fn_t:.2f} Hz")
    v0 = brentq(lambda v: at(v, p.f_l)[0] - fn_t, 0.0, 1.0, xtol=1e-12)
    f_l = _damping_for(zeta_t, lambda f: at(v0, f), p.f_l)
    v0 = brentq(lambda v: at(v, f_l)[0] - fn_t, 0.0, 1.0, xtol=1e-12)
    fn, z, stable = at(v0, f_l)
    working = p.v_em + p.v_cm
    return Candidate("dead volume", {"dead_volume_m3": v0, "f_l": f_l}, fn, z, _match(fn, z, fn_t, zeta_t) and stable,
                     stable, f"{v0 * 1e3:.2f} L of dead volume at the cold end ({v0 / working:.1f} times the working "
                     f"volume V_em + V_cm = {working * 1e3:.3f} L) gives {fn_t:.2f} Hz; the damping {f_l:.2f} N s/m "
                     f"must come from elsewhere (a dead volume dissipates nothing)")


def try_eddy(p: EngineParams, fn_t: float, zeta_t: float) -> Candidate:
    """Eddy-current damping c_e on the piston of the sealed engine: a velocity force, no stiffness.

    c_e is what the measured pair needs beyond Exp1's load at the measured frequency
    (2 zeta m_p w_n - f_l); the conductor distance is where ``eddy_current_damping`` gives it.
    """
    c_e = 2 * zeta_t * p.m_p * 2 * math.pi * fn_t - p.f_l
    fn, z, stable = _piston(replace(p, f_l=p.f_l + c_e))
    mu0_m = piston_dipole(p)
    d = brentq(lambda x: eddy_current_damping(x, mu0_m) - c_e, 1e-4, 0.5) if c_e > 0 else math.nan
    return Candidate("eddy currents", {"c_e_n_s_per_m": c_e, "conductor_distance_m": d}, fn, z,
                     _match(fn, z, fn_t, zeta_t) and stable, stable,
                     f"a velocity force damps but does not soften: the piston stays at {fn:.2f} Hz against the "
                     f"measured {fn_t:.2f} Hz; the measured damping needs c_e = {c_e:.2f} N s/m, which a conducting "
                     f"magnet gives within {d * 1e3:.0f} mm of the piston's magnet (at the pair's own gap, "
                     f"{p.z_p0 * 1e3:.0f} mm, it gives {eddy_current_damping(p.z_p0, mu0_m):.1e} N s/m)")


def _piston_like(j: np.ndarray) -> tuple[complex, bool]:
    """The oscillatory eigenvalue (Im > 0) whose eigenvector moves the piston most, and stability."""
    w, v = np.linalg.eig(j)
    share = np.abs(v[2]) ** 2 / (np.abs(v[0]) ** 2 + np.abs(v[2]) ** 2)
    osc = np.flatnonzero(w.imag > 1e-9 * np.abs(w))
    return complex(w[osc[np.argmax(share[osc])]]), bool(np.all(w.real < 0))


def try_interaction_spring(p: EngineParams, fn_t: float, zeta_t: float) -> Candidate:
    """The softening as a spring k_i between the displacer's and the piston's magnets, acting on both.

    ``p`` is the engine whose softening is in question (config1 with its k_x): k_x is replaced
    by k_i of the same size between the two magnets (K += k_i [[1, -1], [-1, 1]], eq. 4.1); with
    no k_x, k_i is chosen to put the piston alone at ``fn_t``.
    """
    k_i = p.k_x if p.k_x else p.m_p * (2 * math.pi * fn_t) ** 2 - engine.linear_stiffness(p)[1, 1]
    q = replace(p, k_x=0.0)
    j = linear.jacobian(q)
    j[1, 0] -= k_i / q.m_d
    j[1, 2] += k_i / q.m_d
    j[3, 2] -= k_i / q.m_p
    j[3, 0] += k_i / q.m_p
    lam, stable = _piston_like(j)
    w = np.linalg.eigvals(j)
    grow = w[np.argmax(w.real)]
    k_dd = engine.linear_stiffness(q)[0, 0] + k_i
    fn, z = abs(lam) / (2 * math.pi), -lam.real / abs(lam)
    return Candidate("interaction spring", {"k_i_n_per_m": float(k_i), "displacer_stiffness_n_per_m": float(k_dd)},
                     fn, z, _match(fn, z, fn_t, zeta_t) and stable, stable,
                     f"k_i = {k_i:.1f} N/m between the magnets softens the displacer as much as the piston: its "
                     f"stiffness becomes {k_dd:.1f} N/m and the engine "
                     + (f"is unstable (an eigenvalue {grow.real:+.3g} {grow.imag:+.3g}i 1/s grows: "
                        f"{abs(grow.imag) / (2 * math.pi):.2g} Hz), which the measured decay contradicts; a softening "
                        f"on the piston alone needs the displacer held still" if not stable else "stays stable"))


def try_configs_fit(p_config: EngineParams, fn_t: float, zeta_t: float) -> Candidate:
    """The setup's own effective parameters (phi, k_x, f_l): a fit to the pair."""
    fn, z, stable = _piston(p_config)
    n = 2 + (p_config.k_x != 0.0)
    return Candidate("configs' fit", {"gas_stiffness_factor": p_config.phi, "extra_stiffness_n_per_m": p_config.k_x,
                                      "f_l": p_config.f_l}, fn, z, _match(fn, z, fn_t, zeta_t) and stable, stable,
                     f"{n} effective parameters fitted to 2 numbers"
                     + (" (one left free: only phi k_s + k_x is fixed by the frequency)" if n == 3 else
                        ": no degree of freedom left") + "; it reproduces the pair by construction, it explains nothing")


def compare(p_config: EngineParams, fn_hz: float, zeta: float) -> list[Candidate]:
    """Every candidate mechanism against a measured pair (fn_hz, zeta) for a setup's engine.

    The mechanisms start from Appendix B's engine of the setup (``nominal``); the configs' fit is
    the setup itself.
    """
    p0 = nominal(p_config)
    return [try_configs_fit(p_config, fn_hz, zeta), try_leak(p0, fn_hz, zeta), try_dead_volume(p0, fn_hz, zeta),
            try_eddy(p0, fn_hz, zeta), try_interaction_spring(p_config if p_config.k_x else p0, fn_hz, zeta)]
