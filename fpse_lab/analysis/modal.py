"""One identified mode: damping ratio, natural and damped frequency, each with its standard error.

Every estimator in this package ends in the same place: a decay rate ``sigma`` (1/s) and a
damped angular frequency ``omega_d`` (rad/s) with their 2x2 covariance. The mode of a linear
oscillator ``x'' + 2 zeta omega_n x' + omega_n^2 x = 0`` then has

    omega_n = sqrt(sigma^2 + omega_d^2),   zeta = sigma / omega_n,   f_d = omega_d / (2 pi),

and the standard errors follow by first-order propagation (the delta method). A negative
``zeta`` is a growing oscillation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fpse_lab.jsonio import finite_or_none  # noqa: F401  (re-exported for analysis modules)


class NotIdentifiable(ValueError):
    """An estimator cannot work on this record (too few peaks, no convergence, ...).

    Not a user error by itself: the other methods may still work. The message says why."""


@dataclass(frozen=True)
class ModeEstimate:
    zeta: float
    zeta_stderr: float
    fn_hz: float
    fn_stderr_hz: float
    fd_hz: float
    fd_stderr_hz: float

    @classmethod
    def from_sigma_omega(cls, sigma: float, omega_d: float, cov) -> "ModeEstimate":
        """Mode from decay rate ``sigma`` [1/s], damped frequency ``omega_d`` [rad/s] and their
        2x2 covariance ``cov`` (order sigma, omega_d)."""
        cov = np.asarray(cov, dtype=float).reshape(2, 2)
        wn = math.hypot(sigma, omega_d)
        g_zeta = np.array([omega_d**2, -sigma * omega_d]) / wn**3
        g_wn = np.array([sigma, omega_d]) / wn
        return cls(
            zeta=sigma / wn,
            zeta_stderr=_stderr(g_zeta, cov),
            fn_hz=wn / (2 * math.pi),
            fn_stderr_hz=_stderr(g_wn, cov) / (2 * math.pi),
            fd_hz=omega_d / (2 * math.pi),
            fd_stderr_hz=math.sqrt(max(cov[1, 1], 0.0)) / (2 * math.pi),
        )

    @property
    def sigma_per_s(self) -> float:
        return self.zeta * 2 * math.pi * self.fn_hz

    def as_dict(self) -> dict:
        """Plain JSON types; ``None`` where a value is undefined (never NaN)."""
        return {
            "zeta": finite_or_none(self.zeta),
            "zeta_stderr": finite_or_none(self.zeta_stderr),
            "fn_hz": finite_or_none(self.fn_hz),
            "fn_stderr_hz": finite_or_none(self.fn_stderr_hz),
            "fd_hz": finite_or_none(self.fd_hz),
            "fd_stderr_hz": finite_or_none(self.fd_stderr_hz),
        }


def _stderr(gradient: np.ndarray, cov: np.ndarray) -> float:
    var = float(gradient @ cov @ gradient)
    return math.sqrt(var) if var >= 0 else math.nan
