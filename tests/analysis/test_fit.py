"""Time-domain fit of the engine model: synthetic decays made by the engine itself (known
parameters plus noise), the separability report, and the ``identify --fit`` path."""

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

from fpse_lab.analysis import fit
from fpse_lab.errors import UserError
from fpse_lab.model import engine
from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"
FS = 400.0


def base(name="config2"):
    s, text = load_setup(CONFIGS / f"{name}.yaml")
    return s, text, engine.engine_params(s.engine)


def synthetic(truth, duration=2.5, x0=2e-3, v0=0.0, noise=5e-6, offset=3e-5, seed=1):
    t = np.arange(int(duration * FS)) / FS
    x = engine.simulate(truth, t, (0.0, 0.0, x0, v0))[2]
    return t, x + offset + np.random.default_rng(seed).normal(0.0, noise, t.size)


def fit_synthetic(truth, free, p_setup, **kw):
    t, x = synthetic(truth, **kw)
    fn, zeta = fit.damped_sinusoid(t, x)
    x0, v0, off = fit.sinusoid_state(t, x, fn, zeta)
    params = fit.parameters(p_setup, 1.0, 1.0)
    start = fit.start_values(p_setup, free, params, fn, zeta)
    return fit.fit_decays(p_setup, [fit.Decay(t, x, "synthetic", x0, v0, off)], free, params, start), params


def test_recovers_known_parameters_within_their_standard_errors():
    _, _, p = base()
    truth = replace(p, f_l=1.3, phi=0.31, f_c=2.0e4)
    fr, params = fit_synthetic(truth, ["linear_damping", "cubic_damping", "gas_stiffness_factor"], p)
    assert fr.success and not fr.not_separable
    expected = {"linear_damping": 1.3, "cubic_damping": 2.0e4, "gas_stiffness_factor": 0.31,
                "x_p0[0]": 2e-3, "v_p0[0]": 0.0, "offset[0]": 3e-5}
    for name, value, se in zip(fr.names, fr.values, fr.stderr):
        assert se > 0
        assert abs(value - expected[name]) < 3.5 * se, (name, value, se)
    assert fr.stderr[0] / 1.3 < 0.01 and fr.stderr[2] / 0.31 < 0.002  # the decay pins them down
    assert fr.r2 > 0.999
    assert fr.residual_std == pytest.approx(5e-6, rel=0.1)  # the noise that was added


def test_magnet_strength_and_gas_stiffness_are_not_separable():
    # The decay sees only the piston's total stiffness: both are reported as not separable, the
    # total stiffness is reported with its standard error instead.
    _, _, p = base()
    truth = replace(p, phi=0.30)
    fr, _ = fit_synthetic(truth, ["linear_damping", "piston_magnet_strength", "gas_stiffness_factor"], p)
    assert {"piston_magnet_strength", "gas_stiffness_factor"} <= set(fr.not_separable)
    assert "linear_damping" not in fr.not_separable
    k = next(c for c in fr.combinations if c["name"] == "piston_total_stiffness_n_per_m")
    k_true = engine.linear_stiffness(truth)[1, 1]
    assert abs(k["value"] - k_true) < 4 * k["stderr"] and k["stderr"] / k_true < 0.003
    m2r4 = next(c for c in fr.combinations if c["name"] == "piston_M2R4_factor")
    assert m2r4["value"] is None


def test_displacer_magnet_is_poorly_determined_from_the_piston():
    # The piston sees the displacer only through the weak gas coupling: a number, with a large stderr.
    _, _, p = base()
    fr, _ = fit_synthetic(p, ["linear_damping", "gas_stiffness_factor", "displacer_magnet_strength"], p, duration=1.5)
    i = fr.names.index("displacer_magnet_strength")
    assert fr.stderr[i] > 0.2 and abs(fr.values[i] - 1.0) < 3.5 * fr.stderr[i]
    assert fr.stderr[fr.names.index("gas_stiffness_factor")] / p.phi < 0.003


def test_window_stops_before_the_next_pluck():
    t = np.arange(4000) / 1000.0
    x = 2e-3 * np.exp(-7 * t) * np.cos(35 * t) + np.random.default_rng(0).normal(0, 5e-6, t.size)
    x[3000:] += 2e-3 * np.clip((t[3000:] - 3.0) / 0.1, 0, 1)  # a finger takes the piston again at 3 s
    end = fit.window_end(x, 1000.0, fit.noise_level(x))
    assert 1500 < end <= 3000


# --- identify --fit ------------------------------------------------------------------------------

@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict = field(default_factory=dict)


@dataclass
class Source:
    channels: dict
    events: list
    setup_text: str | None
    path: str = "synthetic.h5"


def run_like(truth, release=0.5, duration=4.0, noise=6e-6, seed=3):
    """A config2-like record: the piston held at 2 mm, released at ``release``, decaying."""
    n = int(duration * FS)
    t = np.arange(n) / FS
    x = np.full(n, 2e-3)
    after = t >= release
    x[after] = engine.simulate(truth, t[after] - t[after][0], (0.0, 0.0, 2e-3, 0.0))[2]
    x += np.random.default_rng(seed).normal(0.0, noise, n)
    return ArrayChannel("x_p", "m", FS, x), [Event(release, "pluck")]


def test_fit_run_on_a_config2_like_record():
    s, text, p = base()
    ch, events = run_like(p)
    i0 = int(0.5 * FS)
    result = {"channels": {"x_p": {"segments": [{  # what identify reports for the decay
        "index": 0, "regime": "decay", "start_s": 0.49, "stop_s": 4.0, "start_index": i0 - 4, "stop_index": len(ch),
        "decay": {"zeta": 0.21, "zeta_stderr": 0.001, "fn_hz": 5.60, "fn_stderr_hz": 0.01, "start_s": 0.5}}]}}}
    out = fit.fit_run(Source({"x_p": ch}, events, text), result)
    assert out["r2"] >= 0.99
    for name in s.fit.free:
        e = out["params"][name]
        assert e["stderr"] is not None and e["stderr"] > 0, name
    assert out["params"]["linear_damping"]["value"] == pytest.approx(p.f_l, rel=0.01)
    assert out["params"]["gas_stiffness_factor"]["value"] == pytest.approx(p.phi, rel=0.003)
    assert out["model_after"]["fn_hz"] == pytest.approx(5.60, rel=0.005)
    assert out["model_after"]["zeta"] == pytest.approx(0.21, rel=0.01)
    assert out["measured"]["zeta"] == 0.21 and out["model_before"]["fn_hz"] == pytest.approx(5.60, rel=0.005)
    assert out["decays"][0]["n_samples"] < len(ch) - i0  # the quiet tail is not fitted for ever
    json.dumps(out, allow_nan=False)
    assert "R^2" in fit.format_text(out)


def test_fit_through_identify():
    identify = pytest.importorskip("fpse_lab.analysis.identify")
    s, text, p = base()
    truth = replace(p, f_l=1.2, phi=0.30)
    ch, events = run_like(truth)
    src = Source({"x_p": ch}, events, text)
    result = identify.identify(src.channels, src.events, source="synthetic")
    out = fit.fit_run(src, result)
    assert out["r2"] >= 0.99
    assert out["params"]["linear_damping"]["value"] == pytest.approx(1.2, rel=0.02)
    assert out["params"]["gas_stiffness_factor"]["value"] == pytest.approx(0.30, rel=0.005)


def test_fit_needs_a_setup():
    ch, events = run_like(base()[2], duration=1.5)
    with pytest.raises(UserError, match="--setup"):
        fit.fit_run(Source({"x_p": ch}, events, None), {"channels": {}})
    with pytest.raises(UserError, match="no free decay"):
        fit.fit_run(Source({"x_p": ch}, events, base()[1]), {"channels": {"x_p": {"segments": []}}})
