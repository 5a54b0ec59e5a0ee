"""The configs' effective parameters against physical mechanisms (docs/engine-model.md): which can
produce the measured 1.59 Hz / 0.31 (config1) and 5.60 Hz / 0.21 (config2), and which cannot."""

import math
from pathlib import Path

import pytest

from fpse_lab.model import effective, engine, linear
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"


@pytest.fixture(scope="module")
def results():
    out = {}
    for name, fn, zeta in (("config1", 1.59, 0.31), ("config2", 5.60, 0.21)):
        p = engine.engine_params(load_setup(CONFIGS / f"{name}.yaml")[0].engine)
        out[name] = (p, {c.mechanism: c for c in effective.compare(p, fn, zeta)})
    return out


def test_appendix_b_engine_rings_at_9_hz(results):
    p, _ = results["config2"]
    fn, zeta, stable = effective._piston(effective.nominal(p))
    assert fn == pytest.approx(9.1, abs=0.1) and zeta < 0.01 and stable  # NOTES.md: 9.1 Hz
    assert effective.sealed_gas_stiffness(effective.nominal(p)) == pytest.approx(293.4, abs=0.5)


def test_the_configs_fit_reproduces_both_pairs_by_construction(results):
    for name in ("config1", "config2"):
        c = results[name][1]["configs' fit"]
        assert c.reproduces and "fitted to 2 numbers" in c.why
    assert "one left free" in results["config1"][1]["configs' fit"].why
    assert "no degree of freedom left" in results["config2"][1]["configs' fit"].why


def test_a_leak_cannot_produce_either_pair(results):
    c1 = results["config1"][1]["leak"]
    assert not c1.reproduces and c1.fn_hz == pytest.approx(3.11, abs=0.01)  # never below the magnet alone
    c2 = results["config2"][1]["leak"]
    # It can reach 5.60 Hz, but the leak dissipates zeta ~0.5 by itself: the load would have to be negative.
    assert not c2.reproduces and c2.parameters["f_l"] < -1.0
    assert c2.parameters["leak_damping_n_s_per_m"] > 3.0


def test_leak_is_a_complex_stiffness(results):
    # g/x of leak_jacobian at s = i w is k_s i w tau / (1 + i w tau).
    p = effective.nominal(results["config2"][0])
    tau, w = 0.02, 30.0
    j = effective.leak_jacobian(p, tau, 0.0)
    # the gas state driven by a prescribed x = e^{iwt}: i w g = k_s (i w x) - g / tau
    k_s = effective.sealed_gas_stiffness(p)
    g = j[2, 1] * 1j * w / (1j * w - j[2, 2])
    assert g == pytest.approx(k_s * 1j * w * tau / (1 + 1j * w * tau), rel=1e-12)


def test_dead_volume_can_produce_config2_but_not_config1(results):
    c2 = results["config2"][1]["dead volume"]
    assert c2.reproduces and c2.parameters["dead_volume_m3"] == pytest.approx(7.7e-4, rel=0.02)
    assert c2.parameters["f_l"] == pytest.approx(1.49, rel=0.01)  # the damping still has to come from elsewhere
    c1 = results["config1"][1]["dead volume"]
    assert not c1.reproduces and c1.fn_hz > 3.0


def test_eddy_currents_damp_but_cannot_lower_the_frequency(results):
    for name, c_needed in (("config1", 0.576), ("config2", 1.44)):
        c = results[name][1]["eddy currents"]
        assert not c.reproduces and c.fn_hz == pytest.approx(9.1, abs=0.1)
        assert c.parameters["c_e_n_s_per_m"] == pytest.approx(c_needed, rel=0.01)
        assert 3e-3 < c.parameters["conductor_distance_m"] < 12e-3  # a conductor within about a centimetre


def test_eddy_current_damping_far_field():
    # Far away (d >> R) the integral is sigma 9 (mu0 m)^2 R^4 t / (32 pi d^8).
    mu0_m, sigma, r, t, d = 1.7e-5, 7e5, 0.0254, 0.003175, 2.0
    far = sigma * 9 * mu0_m**2 * r**4 / (32 * math.pi) * (d**-7 - (d + t) ** -7) / 7
    assert effective.eddy_current_damping(d, mu0_m, sigma, r, t) == pytest.approx(far, rel=2e-3)


def test_interaction_spring_makes_config1_flutter(results):
    # NOTES.md: a spring between the two magnets turns the displacer's stiffness to -4.6 N/m and
    # the model flutters at +14.7 1/s, 2.7 Hz; the measured decay contradicts it.
    c = results["config1"][1]["interaction spring"]
    assert not c.reproduces and not c.stable_engine
    assert c.parameters["displacer_stiffness_n_per_m"] == pytest.approx(-4.6, abs=0.05)
    assert "+14.7" in c.why and "2.7 Hz" in c.why
    assert linear.growth_rate(results["config1"][0]) < 0  # the config itself (k_x on the piston alone) decays
