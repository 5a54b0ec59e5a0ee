"""The fast DOP853 against exact solutions and scipy's DOP853 (same method: same steps), and its bounds."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fpse_lab.model import integrate
from fpse_lab.model.integrate import IntegrationError, InlineRHS, dop853, dop853_batch


def test_damped_oscillator_is_exact_to_the_tolerance():
    t = np.linspace(0.0, 20.0, 401)
    sol = dop853(lambda t, x, v: (v, -4.0 * x - 0.2 * v), t, (1.0, 0.0), rtol=1e-11, atol=1e-13)
    wd = math.sqrt(4.0 - 0.01)
    exact = np.exp(-0.1 * t) * (np.cos(wd * t) + 0.1 / wd * np.sin(wd * t))
    assert np.max(np.abs(sol.y[0] - exact)) < 1e-9


def test_same_steps_as_scipy():
    # A nonlinear oscillator (Duffing): the accepted steps are scipy's DOP853 steps, up to the
    # rounding of the error estimate (summed in another order: 1e-4 of an error norm of 1e-8).
    def f(t, x, v):
        return v, -x - x**3 - 0.05 * v

    ref = solve_ivp(lambda t, y: np.array(f(t, *y)), (0.0, 15.0), [1.5, 0.0], method="DOP853", rtol=1e-8, atol=1e-10)
    sol = dop853(f, np.array([0.0, 15.0]), (1.5, 0.0), rtol=1e-8, atol=1e-10)
    assert sol.steps.size == ref.t.size and sol.rejected == (ref.nfev - 2) // 12 - (ref.t.size - 1)
    assert np.allclose(sol.steps, ref.t, rtol=1e-4, atol=1e-12)
    assert np.allclose(sol.y[:, -1], ref.y[:, -1], rtol=1e-9, atol=1e-11)


def test_inlined_source_and_replayed_steps_are_the_same_integration():
    def fun(t, x0, x1):
        return x1, -3.0 * x0 - 0.3 * x1 * abs(x1)

    inline = InlineRHS("D1 = -k * X0 - c * X1 * abs(X1)\n", 2, ("c", "k"), (0.3, 3.0), fun, aliases=((0, 1),))
    t = np.linspace(0.0, 10.0, 1001)
    a, b = dop853(fun, t, (1.0, 0.0)), dop853(inline, t, (1.0, 0.0))
    assert np.array_equal(a.steps, b.steps) and np.allclose(a.y, b.y, rtol=0, atol=1e-15)
    c = dop853(fun, t, (1.0, 0.0), steps=a.steps)
    assert np.allclose(c.y, a.y, rtol=0, atol=1e-15)


def test_batch_integrates_each_system_at_least_as_accurately_as_alone():
    k = np.array([1.0, 4.0, 9.0])[:, None]

    def vfun(t, y):
        return np.array([y[1], -k * y[0]])

    t = np.linspace(0.0, 5.0, 51)
    sol = dop853_batch(vfun, t, np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]), rtol=1e-10, atol=1e-12)
    for i, w in enumerate((1.0, 2.0, 3.0)):
        assert np.max(np.abs(sol.y[0, i] - np.cos(w * t))) < 1e-8


def test_step_budget_raises_with_the_time_reached():
    with pytest.raises(IntegrationError, match=r"step budget of 50 steps exhausted") as err:
        dop853(lambda t, x, v: (v, -1e6 * x), np.linspace(0.0, 1.0, 3), (1.0, 0.0), max_steps=50)
    assert 0.0 < err.value.t < 1.0 and err.value.t_end == 1.0
    with pytest.raises(IntegrationError, match="step budget"):
        dop853_batch(lambda t, y: np.array([y[1], -1e6 * y[0]]), np.linspace(0.0, 1.0, 3), np.array([[1.0], [0.0]]),
                     max_steps=50)


def test_blow_up_and_arithmetic_errors_raise_integration_error():
    # x' = x^2 from 1 blows up at t = 1: the step size collapses before it.
    with pytest.raises(IntegrationError, match="step size became too small") as err:
        dop853(lambda t, x: (x * x,), np.array([0.0, 2.0]), (1.0,))
    assert err.value.t == pytest.approx(1.0, abs=1e-3)
    # A division by zero inside the right-hand side, and a non-finite start.
    with pytest.raises(IntegrationError, match="arithmetic error"):
        dop853(lambda t, x: (1.0 / (0.5 - t) if t < 0.4 else 1.0 / 0.0,), np.array([0.0, 1.0]), (0.0,))
    with pytest.raises(IntegrationError, match="not finite"):
        dop853(lambda t, x: (x,), np.array([0.0, 1.0]), (math.nan,))


def test_default_budget_is_finite():
    assert 10_000 <= integrate.MAX_STEPS <= 1_000_000
