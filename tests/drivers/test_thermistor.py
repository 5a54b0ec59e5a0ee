"""Thermistor and RTD models against their defining equations and the standards' tables;
least-squares fits from tables of any length, with residuals."""

import numpy as np
import pytest

from drivers.errors import ConfigError
from drivers.tec.sim import SEMITEC_104GT2
from drivers.tec.thermistor import (
    PT100_IEC60751,
    BetaThermistor,
    PlatinumRTD,
    SteinhartHart,
    fit_beta,
    fit_steinhart_hart,
)

# ATC Semitec 104GT-2 table points (Klipper): C -> ohm
TABLE_C = np.array([20.0, 150.0, 300.0])
TABLE_OHM = np.array([126800.0, 1360.0, 80.65])


def test_steinhart_hart_reproduces_the_table_both_ways():
    np.testing.assert_allclose(SEMITEC_104GT2.resistance_ohm(TABLE_C), TABLE_OHM, rtol=1e-9)
    np.testing.assert_allclose(SEMITEC_104GT2.temperature_c(TABLE_OHM), TABLE_C, atol=1e-9)


def test_steinhart_hart_defining_equation_and_round_trip():
    r = np.logspace(1, 6, 50).reshape(5, 10)
    t_k = SEMITEC_104GT2.temperature_c(r) + 273.15
    ln_r = np.log(r)
    sh = SEMITEC_104GT2
    np.testing.assert_allclose(1 / t_k, sh.a + sh.b * ln_r + sh.c * ln_r**3, rtol=1e-12)
    np.testing.assert_allclose(SEMITEC_104GT2.resistance_ohm(t_k - 273.15), r, rtol=1e-10)
    assert isinstance(SEMITEC_104GT2.temperature_c(1000.0), float)


def test_fit_through_three_points_recovers_coefficients():
    fit = SteinhartHart.fit(TABLE_C, TABLE_OHM)
    assert fit.a == pytest.approx(SEMITEC_104GT2.a, rel=1e-9)
    assert fit.b == pytest.approx(SEMITEC_104GT2.b, rel=1e-9)
    assert fit.c == pytest.approx(SEMITEC_104GT2.c, rel=1e-7)


def test_beta_model_and_its_steinhart_hart_equivalent():
    beta = BetaThermistor(r0_ohm=10_000.0, t0_c=25.0, beta_k=3950.0)
    assert beta.resistance_ohm(25.0) == pytest.approx(10_000.0, rel=1e-14)
    expected = 10_000.0 * np.exp(3950.0 * (1 / 373.15 - 1 / 298.15))
    assert beta.resistance_ohm(100.0) == pytest.approx(expected, rel=1e-12)
    assert beta.temperature_c(expected) == pytest.approx(100.0, abs=1e-10)
    # beta model == Steinhart-Hart with c = 0, a = 1/T0 - ln(R0)/beta, b = 1/beta
    sh = SteinhartHart(1 / 298.15 - np.log(10_000.0) / 3950.0, 1 / 3950.0, 0.0)
    t = np.linspace(-20, 300, 33)
    np.testing.assert_allclose(sh.resistance_ohm(t), beta.resistance_ohm(t), rtol=1e-10)


def test_validation():
    with pytest.raises(ConfigError, match="resistance_ohm must be finite and > 0, got -5.0"):
        SEMITEC_104GT2.temperature_c(np.array([100.0, -5.0]))
    with pytest.raises(ConfigError, match="above -273.15 C, got -300.0"):
        SEMITEC_104GT2.resistance_ohm(-300.0)
    with pytest.raises(ConfigError, match="b > 0"):
        SteinhartHart(1e-3, -2e-4, 1e-7)
    with pytest.raises(ConfigError, match="beta_k"):
        BetaThermistor(10_000.0, 25.0, 0.0)
    with pytest.raises(ConfigError, match="at least 3 points, got 2"):
        SteinhartHart.fit([20.0, 30.0], [1e5, 8e4])
    with pytest.raises(ConfigError, match=r"resistance must fall .* row 1 \(30.0 C, 200000.0 ohm\)"):
        fit_steinhart_hart([20.0, 30.0, 40.0], [1e5, 2e5, 5e4])
    with pytest.raises(ConfigError, match="distinct resistances"):
        fit_beta([20.0, 30.0], [1e5, 1e5])
    with pytest.raises(ConfigError, match="turn over below 850 C"):
        PlatinumRTD(100.0, 3.9e-3, -1e-5)


def test_least_squares_fit_of_a_long_table_recovers_the_curve_and_reports_residuals():
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 300.0, 61)
    r = SEMITEC_104GT2.resistance_ohm(t)
    exact = fit_steinhart_hart(t, r)
    assert exact.max_abs_c < 1e-9 and exact.residuals_c.shape == (61,)
    assert exact.model.b == pytest.approx(SEMITEC_104GT2.b, rel=1e-7)
    noisy = fit_steinhart_hart(t, r * (1 + 1e-3 * rng.standard_normal(t.size)))
    # 0.1 % resistance noise: residuals of the size dT/dlnR * 1e-3 (0.2 C at 300 C), fit much better than that
    assert 0.01 < noisy.rms_c < 0.2
    truth = SEMITEC_104GT2.temperature_c(np.array([50.0e3, 1e3, 100.0]))
    assert np.max(np.abs(noisy.model.temperature_c(np.array([50.0e3, 1e3, 100.0])) - truth)) < 0.1
    np.testing.assert_allclose(noisy.residuals_c, noisy.model.temperature_c(noisy.resistances_ohm) - t, atol=1e-12)


def test_beta_fit_is_exact_on_beta_data_and_shows_the_beta_models_error_on_a_real_ntc():
    beta = BetaThermistor(10_000.0, 25.0, 3950.0)
    t = np.array([0.0, 25.0, 60.0, 100.0, 150.0])
    fit = fit_beta(t, beta.resistance_ohm(t))
    assert fit.model.beta_k == pytest.approx(3950.0, rel=1e-10) and fit.model.r0_ohm == pytest.approx(1e4, rel=1e-10)
    assert fit.max_abs_c < 1e-9
    t = np.linspace(20.0, 300.0, 15)
    sh, b = fit_steinhart_hart(t, SEMITEC_104GT2.resistance_ohm(t)), fit_beta(t, SEMITEC_104GT2.resistance_ohm(t))
    assert sh.max_abs_c < 1e-9 < 1.0 < b.max_abs_c  # the two-parameter model misses a 280 C span by degrees


def test_pt100_against_the_iec_60751_table():
    # IEC 60751:2008 reference values (ohm): -200 C 18.52, 0 C 100.00, 100 C 138.51, 300 C 212.05, 450 C 264.18
    table_c = np.array([-200.0, -100.0, 0.0, 100.0, 300.0, 450.0])
    table_ohm = np.array([18.52, 60.26, 100.00, 138.51, 212.05, 264.18])
    np.testing.assert_allclose(PT100_IEC60751.resistance_ohm(table_c), table_ohm, atol=0.006)
    np.testing.assert_allclose(PT100_IEC60751.temperature_c(table_ohm), table_c, atol=0.02)
    t = np.linspace(-190.0, 600.0, 80)
    np.testing.assert_allclose(PT100_IEC60751.temperature_c(PT100_IEC60751.resistance_ohm(t)), t, atol=1e-9)
    assert isinstance(PT100_IEC60751.temperature_c(217.381), float)


def test_beta_is_steinhart_hart_with_c_zero():
    beta = BetaThermistor(10_000.0, 25.0, 3950.0)
    t = np.linspace(-20.0, 300.0, 33)
    np.testing.assert_allclose(beta.steinhart_hart().resistance_ohm(t), beta.resistance_ohm(t), rtol=1e-10)
