"""Time-domain fit of the engine model (pure): synthetic decays made by the engine itself (known
parameters plus noise), the start estimate, the separability and identifiability report."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fpse_lab.analysis import fit
from fpse_lab.model import engine
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"
FS = 400.0


@pytest.fixture(scope="module")
def p2():
    return engine.engine_params(load_setup(CONFIGS / "config2.yaml")[0].engine)


def synthetic(truth, duration=2.5, x0=2e-3, v0=0.0, noise=5e-6, offset=3e-5, seed=1):
    t = np.arange(int(duration * FS)) / FS
    x = engine.simulate(truth, t, (0.0, 0.0, x0, v0))[2]
    return t, x + offset + np.random.default_rng(seed).normal(0.0, noise, t.size)


def fit_synthetic(truth, free, p_setup, **kw):
    t, x = synthetic(truth, **kw)
    fn, zeta = fit.damped_sinusoid(t, x)
    x0, v0, off = fit.sinusoid_state(t, x, fn, zeta)
    params = fit.parameters(p_setup)
    start = fit.start_values(p_setup, free, params, fn, zeta)
    return fit.fit_decays(p_setup, [fit.Decay(t, x, "synthetic", x0, v0, off)], free, params, start), params


def test_parameters_come_from_the_registry(p2):
    from fpse_lab.parameters import FIT_PARAMETERS
    params = fit.parameters(p2, {"piston_magnet_strength": 2.0})
    assert tuple(params) == FIT_PARAMETERS
    assert params["linear_damping"].get(p2) == p2.f_l and params["linear_damping"].unit == "N s/m"
    assert params["piston_magnet_strength"].get(p2) == pytest.approx(2.0)  # relative to the setup's B0, R
    assert params["piston_magnet_strength"].set(p2, 1.0).c_mag_p == pytest.approx(p2.c_mag_p / 2)


def test_decay_estimate_of_a_known_damped_sinusoid():
    t = np.arange(2000) / 1000.0
    wn, zeta = 2 * np.pi * 5.6, 0.21
    x = 1e-3 * np.exp(-zeta * wn * t) * np.cos(wn * np.sqrt(1 - zeta**2) * t) + 2e-5
    x += np.random.default_rng(0).normal(0, 2e-6, t.size)
    fn, z = fit.damped_sinusoid(t, x)
    assert fn == pytest.approx(5.6, rel=2e-3) and z == pytest.approx(0.21, rel=5e-3)
    x0, v0, off = fit.sinusoid_state(t, x, 5.6, 0.21)
    assert x0 == pytest.approx(1e-3, rel=2e-3) and off == pytest.approx(2e-5, abs=2e-6)
    assert fit.window_noise(x, 1000.0) == pytest.approx(2e-6, rel=0.15)


def test_recovers_known_parameters_within_their_standard_errors(p2):
    truth = replace(p2, f_l=1.3, phi=0.31, f_c=2.0e4)
    fr, _ = fit_synthetic(truth, ["linear_damping", "cubic_damping", "gas_stiffness_factor"], p2)
    assert fr.success and not fr.not_separable
    expected = {"linear_damping": 1.3, "cubic_damping": 2.0e4, "gas_stiffness_factor": 0.31,
                "x_p0[0]": 2e-3, "v_p0[0]": 0.0, "offset[0]": 3e-5}
    for name, value, se in zip(fr.names, fr.values, fr.stderr):
        assert se > 0
        assert abs(value - expected[name]) < 3.5 * se, (name, value, se)
    assert fr.stderr[0] / 1.3 < 0.01 and fr.stderr[2] / 0.31 < 0.002  # the decay pins them down
    assert fr.r2 > 0.999
    assert fr.residual_std == pytest.approx(5e-6, rel=0.1)  # the noise that was added
    assert fr.model[0].shape == (1000,) and np.std(fr.model[0] - synthetic(truth)[1]) == pytest.approx(5e-6, rel=0.1)
    assert all(v >= 1.0 - 1e-9 for v in fr.variance_inflation)  # correlations only inflate variances


def test_magnet_strength_and_gas_stiffness_are_not_separable(p2):
    # The decay sees only the piston's total stiffness: both are reported as not separable, the
    # total stiffness is reported with its standard error instead.
    truth = replace(p2, phi=0.30)
    fr, _ = fit_synthetic(truth, ["linear_damping", "piston_magnet_strength", "gas_stiffness_factor"], p2)
    assert {"piston_magnet_strength", "gas_stiffness_factor"} <= set(fr.not_separable)
    assert "linear_damping" not in fr.not_separable
    k = next(c for c in fr.combinations if c["name"] == "piston_total_stiffness_n_per_m")
    k_true = engine.linear_stiffness(truth)[1, 1]
    assert abs(k["value"] - k_true) < 4 * k["stderr"] and k["stderr"] / k_true < 0.003
    assert next(c for c in fr.combinations if c["name"] == "piston_M2R4_factor")["value"] is None
    assert fr.engine_singular_values[-1] < 0.05  # one engine direction the decay hardly sees


def test_displacer_magnet_is_poorly_determined_from_the_piston(p2):
    # The piston sees the displacer only through the weak gas coupling: a number, with a large stderr.
    fr, _ = fit_synthetic(p2, ["linear_damping", "gas_stiffness_factor", "displacer_magnet_strength"], p2, duration=1.5)
    i = fr.names.index("displacer_magnet_strength")
    assert fr.stderr[i] > 0.2 and abs(fr.values[i] - 1.0) < 3.5 * fr.stderr[i]
    assert fr.relative_stderr(i) > fit.POORLY
    assert fr.stderr[fr.names.index("gas_stiffness_factor")] / p2.phi < 0.003


def test_window_stops_before_the_next_pluck():
    t = np.arange(4000) / 1000.0
    x = 2e-3 * np.exp(-7 * t) * np.cos(35 * t) + np.random.default_rng(0).normal(0, 5e-6, t.size)
    x[3000:] += 2e-3 * np.clip((t[3000:] - 3.0) / 0.1, 0, 1)  # a finger takes the piston again at 3 s
    end = fit.window_end(x, 1000.0, fit.window_noise(x[:2500], 1000.0))
    assert 1500 < end <= 3000
