"""The measured onset: the zero crossing of zeta(T)'s linear trend and its Fieller interval,
checked against synthetic steps with a known crossing (coverage) and without one (a bound)."""

import numpy as np
import pytest

from fpse_lab.analysis.onset import fieller_interval, linear_trend, measured_onset

T = np.linspace(100.0, 300.0, 6)
SE = np.full(T.size, 0.004)


def _zeta(t0, slope=-6e-4):
    return slope * (T - t0)


def test_trend_is_the_weighted_least_squares_line():
    rng = np.random.default_rng(3)
    se = rng.uniform(0.002, 0.01, T.size)
    y = 0.2 - 5e-4 * T + se * rng.standard_normal(T.size)
    tr = linear_trend(T, y, se)
    w = np.diag(1 / se**2)
    X = np.column_stack([np.ones_like(T), T])
    expect = np.linalg.solve(X.T @ w @ X, X.T @ w @ y)
    assert (tr.intercept, tr.slope) == pytest.approx(tuple(expect), rel=1e-10)


@pytest.mark.parametrize("t0, reached", [(340.0, False), (250.0, True)])
def test_fieller_interval_covers_the_true_onset_at_its_nominal_rate(t0, reached):
    """400 trials: the 95 % interval must contain the true crossing in 92-98 % of them."""
    rng = np.random.default_rng(11)
    hits, n = 0, 400
    for _ in range(n):
        o = measured_onset(T, _zeta(t0) + SE * rng.standard_normal(T.size), SE)
        assert o.reached is reached
        lo, hi = o.ci_c
        hits += lo <= t0 <= hi
    assert 0.92 <= hits / n <= 0.98


def test_onset_estimate_and_statement():
    o = measured_onset(T, _zeta(340.0), SE)
    assert o.hot_end_c == pytest.approx(340.0, abs=1e-6) and not o.reached
    assert "do not reach the onset" in o.statement and "extrapolation" in o.statement
    assert o.ci_c[0] < 340.0 < o.ci_c[1]


def test_no_crossing_gives_the_bound_the_data_give():
    rng = np.random.default_rng(5)
    o = measured_onset(T, 0.1 + SE * rng.standard_normal(T.size), SE)
    assert o.hot_end_c is None and o.reached is False
    assert o.ci_c == (300.0, None) and "above 300.0 °C" in o.statement
    one = measured_onset([315.0], [0.21], [0.001])
    assert one.ci_c == (315.0, None) and one.trend is None


def test_a_limit_cycle_bounds_the_onset_from_above():
    flat = measured_onset(T[:4], np.full(4, 0.1), SE[:4], self_oscillating_c=[300.0])
    assert flat.reached and flat.hot_end_c is None and flat.ci_c == (T[3], 300.0)


def test_fieller_is_unbounded_without_a_significant_slope():
    tr = linear_trend(T, np.full(T.size, 0.1), np.full(T.size, 0.5))
    assert fieller_interval(tr) == (None, None, False)


def test_a_crossing_far_beyond_the_data_is_not_reached_whatever_else_was_seen():
    t = np.array([100.0, 150.0, 200.0, 250.0, 300.0])
    zeta = 0.224 - 6.4e-5 * t  # a shallow trend: zero near 3500 C, ten times the data's reach
    se = np.full(t.size, 2e-4)
    o = measured_onset(t, zeta, se, self_oscillating_c=[186.0])  # a "limit cycle" seen among decays
    assert not o.reached and o.hot_end_c == pytest.approx(3500, rel=0.02) and "an extrapolation" in o.statement
