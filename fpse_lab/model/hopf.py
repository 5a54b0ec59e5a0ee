"""The one Hopf (crossing) finder: where an eigenvalue pair of a one-parameter family of
Jacobians crosses the imaginary axis.

Used by both models: the chapter-3 gas-spring model (``gas_spring.hopf_point``, whose Jacobian
is eq. 3.9) and the magnetic-spring engine (``scans``, whose Jacobian is ``linear.jacobian``).

``find_crossings(jacobian_at, values)`` evaluates the largest real part of the oscillatory
eigenvalues (|Im| > NEUTRAL |lambda|) at each value, and where it changes sign between two
consecutive values (a value on the axis itself is skipped over) refines the crossing with
Brent's method. A change of sign that is a jump
of the maximum (two modes exchanging the lead, or a pair turning real) is not a crossing and is
dropped. The crossing speed d Re(lambda)/d value is the eigenvalue derivative
Re(w^H J' v / w^H v) with the left and right eigenvectors w, v and J' by central differences
of ``jacobian_at`` (exact for a Jacobian linear in the parameter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

NEUTRAL = 1e-9  # |Re lambda| <= NEUTRAL |lambda| counts as on the imaginary axis
ON_AXIS = 1e-6  # a refined crossing must have |Re lambda| <= ON_AXIS |lambda|


@dataclass(frozen=True)
class Crossing:
    """A pair of eigenvalues crossing the imaginary axis as the parameter passes ``value``."""

    value: float
    eigenvalue: complex  # the critical eigenvalue there, Im > 0
    onset: str  # "above": unstable for larger values; "below": for smaller ones
    speed: float  # d Re(lambda) / d value at the crossing
    others: tuple[complex, ...]  # the other eigenvalues there, sorted

    @property
    def omega(self) -> float:
        """Angular frequency of the crossing pair (rad per unit time of the Jacobian)."""
        return float(self.eigenvalue.imag)


def oscillatory_growth(j: np.ndarray) -> float:
    """Largest real part among the oscillatory eigenvalues of ``j``; -inf if none."""
    w = np.linalg.eigvals(j)
    w = w[np.abs(w.imag) > NEUTRAL * np.abs(w)]
    return float(np.max(w.real)) if w.size else -math.inf


def critical_pair(j: np.ndarray) -> tuple[complex, np.ndarray, np.ndarray]:
    """The oscillatory eigenvalue (Im > 0) with the largest real part, its right and left eigenvectors."""
    w, vl, vr = scipy.linalg.eig(j, left=True, right=True)
    osc = np.where(w.imag > NEUTRAL * np.abs(w))[0]
    if osc.size == 0:
        raise ValueError("no oscillatory eigenvalue pair")
    i = osc[np.argmax(w[osc].real)]
    return complex(w[i]), vr[:, i], vl[:, i]


def eigenvalue_speed(jacobian_at: Callable[[float], np.ndarray], value: float) -> float:
    """d Re(lambda) / d value of the critical pair at ``value`` (eigenvalue derivative)."""
    lam, v, w = critical_pair(jacobian_at(value))
    h = 1e-6 * max(abs(value), 1e-9)
    dj = (jacobian_at(value + h) - jacobian_at(value - h)) / (2 * h)
    return float((np.conj(w) @ dj @ v / (np.conj(w) @ v)).real)


def _sign(g: float, scale: float) -> int:
    if not math.isfinite(g):
        return -1
    return 0 if abs(g) <= NEUTRAL * scale else (1 if g > 0 else -1)


def find_crossings(jacobian_at: Callable[[float], np.ndarray], values: Sequence[float],
                   xtol: float | None = None) -> list[Crossing]:
    """Hopf crossings of the family ``jacobian_at(value)`` between consecutive ``values``.

    Parameters
    ----------
    jacobian_at : callable
        ``jacobian_at(value) -> ndarray (n, n)``: the Jacobian at rest for one parameter value.
    values : sequence of float
        Increasing parameter values to scan; a crossing is found between two of them.
    xtol : float, optional
        Absolute tolerance of the refined value (default 1e-12 of the larger end of its bracket).

    Returns
    -------
    list of Crossing
        In the order of ``values``.

    Examples
    --------
    >>> import numpy as np
    >>> def j(mu):  # x'' - mu x' + x = 0: unstable for mu > 0
    ...     return np.array([[0.0, 1.0], [-1.0, mu]])
    >>> c = find_crossings(j, [-1.0, 0.5])[0]
    >>> round(c.value, 9), c.onset, round(c.omega, 9), round(c.speed, 6)
    (0.0, 'above', 1.0, 0.5)
    """
    values = [float(v) for v in values]
    mats = [jacobian_at(v) for v in values]
    growth = [oscillatory_growth(m) for m in mats]
    scale = [float(np.max(np.abs(np.linalg.eigvals(m)))) for m in mats]
    sign = [_sign(g, s) for g, s in zip(growth, scale)]
    out = []
    signed = [i for i, s in enumerate(sign) if s != 0]  # a value exactly on the axis sits inside a bracket
    for i, k in zip(signed, signed[1:]):
        if sign[i] * sign[k] >= 0 or not (math.isfinite(growth[i]) and math.isfinite(growth[k])):
            continue  # no sign change, or a pair turning real (not a Hopf crossing)
        lo, hi = values[i], values[k]
        tol = xtol if xtol is not None else 1e-12 * max(abs(lo), abs(hi), 1e-300)
        try:
            x = brentq(lambda v: oscillatory_growth(jacobian_at(v)), lo, hi, xtol=tol, rtol=1e-12)
        except ValueError:
            continue
        j = jacobian_at(x)
        lam, _, _ = critical_pair(j)
        if abs(lam.real) > ON_AXIS * abs(lam):  # a jump of the maximum (modes exchanging), not a crossing
            continue
        w = np.linalg.eigvals(j)
        a = int(np.argmin(np.abs(w - lam)))
        b = int(np.argmin(np.where(np.arange(w.size) == a, np.inf, np.abs(w - np.conj(lam)))))
        others = tuple(complex(z) for z in np.sort_complex(np.delete(w, [a, b])))
        out.append(Crossing(float(x), lam, "above" if sign[k] > 0 else "below",
                            eigenvalue_speed(jacobian_at, x), others))
    return out
