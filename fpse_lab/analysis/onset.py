"""The measured onset of self-oscillation: where the trend of zeta(T) reaches zero.

A free-piston engine's damping ratio falls as the hot end gets hotter (the gas drive grows with
the temperature ratio); at the onset it reaches zero and the engine sustains its own
oscillation. Near a Hopf point the growth rate -zeta w_n is linear in the parameter, so the
trend is a straight line zeta(T) = a + b T, fitted by weighted least squares to the measured
steps (weights 1/se^2; when the scatter exceeds the errors, chi2/dof > 1, the covariance is
scaled by it and the interval uses Student's t with n - 2 degrees of freedom).

The onset T0 = -a/b is a ratio of two estimates, so its confidence interval comes from
Fieller's theorem (Fieller, J. R. Stat. Soc. B 16, 175, 1954): the temperatures T at which the
hypothesis a + b T = 0 is not rejected,

    (a + b T)^2 <= q^2 (V_aa + 2 T V_ab + T^2 V_bb),

a bounded interval exactly when the slope is significantly non-zero (b^2 > q^2 V_bb).
Otherwise the data fix no crossing, and what they give is a bound: the onset is above the
hottest step at which the engine still decays (and below the coolest at which it was seen to
self-oscillate, if any).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

LEVEL = 0.95


@dataclass(frozen=True)
class Trend:
    """zeta = intercept + slope * T (T in °C), with the covariance of (intercept, slope)."""

    intercept: float
    slope: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    chi2_dof: float | None  # None with two points (no degree of freedom)
    n_points: int
    scaled: bool  # the covariance was scaled by chi2/dof


@dataclass(frozen=True)
class Onset:
    """The measured onset: ``hot_end_c`` (None when the data fix none), its ``ci_c`` (a bound is
    an interval with a None end), whether the data ``reached`` it, how (``method``) and in words."""

    hot_end_c: float | None
    ci_c: tuple[float | None, float | None]
    reached: bool
    method: str
    statement: str
    trend: Trend | None


def linear_trend(t, y, se) -> Trend:
    """Weighted least-squares line through (t, y) with standard errors ``se``."""
    t, y, se = (np.asarray(v, dtype=float) for v in (t, y, se))
    w = 1.0 / se**2
    X = np.column_stack([np.ones_like(t), t])
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    a, b = cov @ (X.T @ (w * y))
    dof = t.size - 2
    chi2 = float(np.sum(w * (y - a - b * t) ** 2))
    chi2_dof = chi2 / dof if dof > 0 else None
    scaled = chi2_dof is not None and chi2_dof > 1.0
    if scaled:
        cov = cov * chi2_dof
    return Trend(float(a), float(b), ((cov[0, 0], cov[0, 1]), (cov[1, 0], cov[1, 1])), chi2_dof, int(t.size), scaled)


def fieller_interval(trend: Trend, level: float = LEVEL) -> tuple[float | None, float | None, bool]:
    """(low, high, bounded) of the temperatures where the trend is compatible with zero."""
    (vaa, vab), (_, vbb) = trend.cov
    a, b = trend.intercept, trend.slope
    q = stats.t.ppf(0.5 + level / 2, trend.n_points - 2) if trend.scaled else stats.norm.ppf(0.5 + level / 2)
    A = b * b - q * q * vbb
    B = 2 * (a * b - q * q * vab)
    C = a * a - q * q * vaa
    if A <= 0:
        return None, None, False
    disc = max(B * B - 4 * A * C, 0.0)
    r = math.sqrt(disc)
    return float((-B - r) / (2 * A)), float((-B + r) / (2 * A)), True


def measured_onset(t, zeta, se, self_oscillating_c=(), level: float = LEVEL) -> Onset:
    """The onset from steps at hot-end temperatures ``t`` (°C) with damping ratios ``zeta`` ± ``se``
    (negative for a growing oscillation), and the temperatures at which the engine was seen to
    sustain a limit cycle (``self_oscillating_c``: evidence that the onset is below them)."""
    t, zeta, se = (np.asarray(v, dtype=float) for v in (t, zeta, se))
    ok = np.isfinite(t) & np.isfinite(zeta) & np.isfinite(se) & (se > 0)
    t, zeta, se = t[ok], zeta[ok], se[ok]
    lc = sorted(float(v) for v in self_oscillating_c if v is not None and math.isfinite(v))
    pct = f"{level * 100:.0f} %"
    trend = linear_trend(t, zeta, se) if np.unique(t).size >= 2 else None
    method = "weighted linear trend of zeta(T)"
    if trend is not None:
        method += (f" over {trend.n_points} steps"
                   + (f" (chi2/dof {trend.chi2_dof:.2f}{', errors scaled by it' if trend.scaled else ''})"
                      if trend.chi2_dof is not None else "")
                   + f", {pct} Fieller interval")
        low, high, bounded = fieller_interval(trend, level)
        if bounded and trend.slope < 0:
            t0 = float(-trend.intercept / trend.slope)
            top = max(float(t.max()), lc[0] if lc else -math.inf)
            reached = bool(t0 <= top)  # within the temperatures measured (or where a limit cycle was seen)
            if reached:
                text = f"zeta(T) reaches zero at {t0:.1f} °C ({pct} interval {low:.1f} to {high:.1f} °C)"
            else:
                text = (f"the data do not reach the onset: zeta > 0 up to {t.max():.1f} °C; their trend reaches "
                        f"zero at {t0:.1f} °C ({pct} interval {low:.1f} to {high:.1f} °C), an extrapolation")
            return Onset(t0, (low, high), reached, method, text, trend)
        if trend.slope > 0 and bounded:
            why = "zeta rises with the hot-end temperature"
        else:
            why = "the slope of zeta(T) is not distinguishable from zero"
    else:
        why = "fewer than two temperatures"
    if t.size == 0 and not lc:
        return Onset(None, (None, None), False, method, "no damping ratio with a hot-end temperature to trend", trend)
    decaying = t[zeta > 0]
    below = float(decaying.max()) if decaying.size else None
    if lc:
        upper = lc[0]
        lower = max((v for v in decaying if v < upper), default=None)
        lower = float(lower) if lower is not None else None
        text = (f"{why}; the engine decays up to {lower:.1f} °C and self-oscillates from {upper:.1f} °C, so the onset "
                f"lies between" if lower is not None else f"{why}; the engine self-oscillates from {upper:.1f} °C, "
                f"so the onset is below it")
        return Onset(None, (lower, upper), True, method, text, trend)
    text = (f"the data do not reach the onset ({why}): the engine still decays at {below:.1f} °C, so the onset, "
            f"if there is one, is above {below:.1f} °C" if below is not None
            else f"the data do not reach the onset ({why})")
    return Onset(None, (below, None), False, method, text, trend)
