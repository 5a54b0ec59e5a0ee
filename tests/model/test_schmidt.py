"""Schmidt pressure coefficients and the cooler's pressure loss (thesis chapter 2) against hand values."""

import math

import pytest

from fpse_lab.model import schmidt


def test_martini_viscosity_is_in_micropoise():
    # NOTES.md: 1.85e-5 Pa s for air at 298 K and 0.1 MPa (Exp1's scaling is four orders too high).
    assert schmidt.martini_viscosity(298.0, 101500) == pytest.approx(1.85e-5, rel=0.01)


def test_laminar_loss_is_hagen_poiseuille_and_opposes_the_flow():
    mu = schmidt.martini_viscosity(298.0, 101500)
    u = 1e-3
    dp = schmidt.pressure_drop(u, 1.0, mu, 0.013, 0.01, 0.0, 0.0457, -0.2, "reynolds")
    assert dp == pytest.approx(32 * mu * 0.01 * u / 0.013**2, rel=1e-12)
    assert schmidt.laminar_resistance(1.0, mu, 0.013, 0.01, "reynolds") == pytest.approx(dp / u, rel=1e-12)
    assert schmidt.laminar_resistance(1.0, mu, 0.013, 0.01, "turbulent") == 0.0
    # The sign of eq. 2.43: a displacer moving up (u < 0) sees a loss that opposes it.
    assert schmidt.pressure_drop(-u, 1.0, mu, 0.013, 0.01, 0.05, 0.0457, -0.2, "turbulent") < 0


def test_fanning_factor_is_continuous_at_the_crossover():
    re_x = (16.0 / 0.0457) ** (1.0 / 0.8)  # 16/Re = C_f Re^n
    below = schmidt.fanning_factor(re_x * (1 - 1e-9), 0.0457, -0.2, "reynolds")
    above = schmidt.fanning_factor(re_x * (1 + 1e-9), 0.0457, -0.2, "reynolds")
    assert below == pytest.approx(above, rel=1e-8) and below == pytest.approx(16 / re_x, rel=1e-8)


def test_schmidt_coefficients_of_appendix_b():
    # S = V_em/T_h + V_cm/T_k; a = A_p/(T_k S); b = (A_d/T_k - A_d/T_h)/S (eq. 2.13-2.15).
    a_p, a_d = math.pi * 0.0175**2, math.pi * 0.07**2
    s = schmidt.schmidt_s(2.359e-4, 2.007e-4, 588.0, 298.0)
    assert s == pytest.approx(2.359e-4 / 588 + 2.007e-4 / 298, rel=1e-12)
    a, b = schmidt.schmidt_ab(a_p, a_d, s, 588.0, 298.0)
    assert a == pytest.approx(a_p / (298 * s), rel=1e-12)
    assert b == pytest.approx((a_d / 298 - a_d / 588) / s, rel=1e-12)
    # A rod of area A_r takes A_r/T_k off b (eq. 2.29); the regenerator term is its log-mean.
    assert schmidt.schmidt_ab(a_p, a_d, s, 588.0, 298.0, a_r=1e-5)[1] == pytest.approx(b - 1e-5 / (298 * s), rel=1e-12)
    assert schmidt.schmidt_s(0, 0, 588.0, 298.0, v_r=1e-5) == pytest.approx(1e-5 * math.log(588 / 298) / 290, rel=1e-12)
