"""The linearised engine: the analytic Jacobian against finite differences of the equations,
the growth-rate budget, and a growth rate the nonlinear engine really shows."""

import math

import numpy as np
import pytest

from fpse_lab.model import engine, linear


def numeric_jacobian(p, h=1e-7):
    rhs = engine.make_rhs(p)
    j = np.zeros((4, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        j[:, i] = (rhs(0.0, e) - rhs(0.0, -e)) / (2 * h)
    return j


@pytest.mark.parametrize("changes", [{}, {"a_r": math.pi * 0.004**2 / 4, "c_d": 0.02, "t_h": 900.0},
                                     {"friction_model": "turbulent"}, {"k_x": -50.0, "phi": 1.0}])
def test_analytic_jacobian_matches_finite_differences(params, changes):
    p = params("config1", **changes)
    assert np.allclose(linear.jacobian(p), numeric_jacobian(p), rtol=1e-6, atol=1e-7)


def test_modes_are_named_and_the_budget_adds_up(params):
    mds = linear.modes(params("config1"))
    assert sorted(m.name for m in mds) == ["displacer", "piston"]
    for m in mds:
        b = m.budget
        assert b["own_losses"] + b["gas_drive"] == pytest.approx(m.growth_rate, abs=1e-12)
        assert b["own_losses"] == pytest.approx(b["load_damping"] + b["cooler_loss"] + b["displacer_friction"], rel=1e-9)
    piston = next(m for m in mds if m.name == "piston")
    assert piston.displacer_share < 0.01  # the piston mode barely moves the displacer


def test_displacer_frequency_is_its_magnet_alone(params):
    # NOTES.md: 3.11 Hz with Appendix B's numbers and the thesis's magnet convention.
    d = next(m for m in linear.modes(params("config2")) if m.name == "displacer")
    assert d.natural_frequency_hz == pytest.approx(3.11, abs=0.01)


def test_turbulent_model_is_block_triangular_and_the_displacer_undamped(params):
    # NOTES.md: with dP quadratic in u the displacer is not coupled back; its pair is undamped at every T_h.
    p = params("config2", friction_model="turbulent")
    assert linear.is_block_triangular(p) and not linear.is_block_triangular(params("config2"))
    for t_h in (300.0, 588.0, 1500.0):
        d = next(m for m in linear.modes(p.with_hot_temperature(t_h)) if m.name == "displacer")
        assert abs(d.growth_rate) < 1e-12 and d.natural_frequency_hz == pytest.approx(3.11, abs=0.01)


def test_linear_growth_rate_is_what_the_engine_does(params):
    # With a rod the rest state is unstable; a tiny pluck grows at Re(lambda).
    p = params("config2", a_r=math.pi * 0.002**2 / 4, k_h=0.0)
    lam = max((m for m in linear.modes(p) if m.oscillatory), key=lambda m: m.growth_rate).eigenvalue
    assert lam.real > 0.3 and linear.growth_rate(p) == pytest.approx(lam.real)
    t = np.linspace(0.0, 6.0, 3001)
    x = engine.simulate(p, t, (1e-7, 0.0, 0.0, 0.0))[0]
    period = 2 * math.pi / lam.imag
    late, early = t > 6.0 - period, (t > 2.0) & (t < 2.0 + period)
    rate = math.log(np.max(np.abs(x[late])) / np.max(np.abs(x[early]))) / (t[late].mean() - t[early].mean())
    assert rate == pytest.approx(lam.real, rel=0.03)
