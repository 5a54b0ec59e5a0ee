"""The engine linearised about its rest state: Jacobian, modes and their growth-rate budgets.

Displacements are measured from mid-stroke (eq. 2.24), so F = 1 and P = P_m at rest and eq. 4.5
reduces to eq. 4.4: each magnet gap carries its piston's weight. About that rest state the
engine of ``engine`` (eq. 4.2-4.3) is M xddot + C xdot + K x = 0 in (x_d, x_p), with

- K the stiffness of ``engine.linear_stiffness`` (magnets, Schmidt pressure, rod, k_x);
- C the damping of :func:`linear_damping`: the load f_l, the displacer friction and the laminar
  part R = 32 mu L / d_h^2 of the cooler loss, the only velocity coupling from the piston back to
  the displacer. The head loss 1/2 rho k_h u|u| and a turbulent friction have no linear part.

:func:`modes` gives each eigenvalue pair's natural frequency |lambda|/2pi, damping ratio
-Re(lambda)/|lambda| and how much each piston moves in it, and names it after the uncoupled
oscillator (coupling entries of the Jacobian zeroed) it continues from; its growth rate is split
into that oscillator's own losses and the gas drive, everything the coupling adds.

Without a laminar loss (``friction_model: turbulent``) and without a rod the Jacobian is
block-triangular (NOTES.md, "The chapter-4 model cannot start itself"): the displacer's pair is
fixed by its own magnet and undamped at every T_h (:func:`is_block_triangular`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import permutations

import numpy as np

from . import engine, schmidt
from .engine import EngineParams
from .hopf import NEUTRAL, oscillatory_growth

COUPLING = ((1, 2), (1, 3), (3, 0), (3, 1))  # Jacobian entries that couple the two pistons


def cooler_resistance(p: EngineParams) -> float:
    """d(dP)/du at u = 0 (Pa s/m): the laminar part of the cooler loss (0 for turbulent friction)."""
    return schmidt.laminar_resistance(p.rho, p.viscosity, p.d_h, p.length, p.friction_model)


def linear_damping(p: EngineParams) -> np.ndarray:
    """2x2 damping matrix C (N s/m) of the linearised velocity forces, coords (x_d, x_p): f = -C v.

    The cooler loss dP = R u + O(u^2) with u = (A_p v_p - 2 A_d v_d)/A_k acts on the displacer as
    A_d dP (eq. 2.43); R is :func:`cooler_resistance`.
    """
    r = cooler_resistance(p)
    c_dd = p.a_d * r * 2.0 * p.a_d / p.a_k + p.c_d
    c_dp = -p.a_d * r * p.a_p / p.a_k
    return np.array([[c_dd, c_dp], [0.0, p.f_l]])


def jacobian(p: EngineParams) -> np.ndarray:
    """Analytic 4x4 Jacobian of the engine equations at rest, state (x_d, v_d, x_p, v_p)."""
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
        """Re(lambda), 1/s: negative decays, positive grows."""
        return self.eigenvalue.real


def uncoupled(j: np.ndarray) -> np.ndarray:
    """The Jacobian with the coupling entries zeroed: two independent oscillators."""
    j0 = j.copy()
    for i, k in COUPLING:
        j0[i, k] = 0.0
    return j0


def _match(j: np.ndarray, w: np.ndarray) -> list[tuple[str, complex]]:
    """Each eigenvalue's uncoupled oscillator (name, eigenvalue), by the nearest assignment."""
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
    cooler = p.a_d * cooler_resistance(p) * 2.0 * p.a_d / p.a_k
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


def growth_rate(p: EngineParams) -> float:
    """Largest real part (1/s) among the oscillatory eigenvalues; -inf if none."""
    return oscillatory_growth(jacobian(p))
