"""``fl.fit_engine`` on config2-like records made by the engine itself (known parameters plus noise).

The identify result is a small duck-typed stand-in here (``result.channels[NAME].units`` and
``.decays[i].t_start_s, .t_end_s, .fn_hz, .zeta``: all ``fit_engine`` reads of it).
"""

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fpse_lab as fl
from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.model import engine
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"
FS = 400.0
# The ``fit`` keys ``identify --fit --json`` printed before the application layer: kept.
KEYS = {"r2", "residual_rms", "residual_std", "n_samples", "params", "state", "correlation", "not_separable",
        "combinations", "relative_singular_values", "model_before", "model_after", "measured", "decays", "success",
        "message", "simulations", "label", "window_s", "noise_std", "start_estimate", "own_estimate", "setup", "free",
        "channels", "model"}


@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict = field(default_factory=dict)


@dataclass
class Run:
    channels: dict
    events: list
    setup_text: str | None
    path: str = "synthetic.h5"


def identified(units="m", decays=((0.5, 4.0, 5.60, 0.21),)):
    """What fl.identify's result object offers fit_engine."""
    ds = [SimpleNamespace(t_start_s=a, t_end_s=b, fn_hz=f, zeta=z) for a, b, f, z in decays]
    return SimpleNamespace(channels={"x_p": SimpleNamespace(units=units, decays=ds)})


def record(truth, releases=(0.5,), duration=4.0, noise=6e-6, seed=3, scale=1.0, units="m"):
    """A config2-like record: the piston held at 2 mm, released at each ``release``, decaying."""
    t = np.arange(int(duration * FS)) / FS
    x = np.full(t.size, 2e-3)
    for r in releases:
        after = t >= r
        x[after] = engine.simulate(truth, t[after] - t[after][0], (0.0, 0.0, 2e-3, 0.0))[2]
    x = x + np.random.default_rng(seed).normal(0.0, noise, t.size)
    return ArrayChannel("x_p", units, FS, x / scale), [Event(r, "pluck") for r in releases]


@pytest.fixture(scope="module")
def config2():
    s, text = load_setup(CONFIGS / "config2.yaml")
    return s, text, engine.engine_params(s.engine)


@pytest.fixture(scope="module")
def fitted(config2):
    s, text, p = config2
    ch, events = record(replace(p, f_l=1.2, phi=0.30))
    return fl.fit_engine(Run({"x_p": ch}, events, text), identified())


def test_recovers_the_engine_and_keeps_the_json(fitted):
    f = fitted
    assert f.r2 >= 0.99 and f.residual_rms == pytest.approx(6e-6, rel=0.15)
    lin, gas = f.parameters["linear_damping"], f.parameters["gas_stiffness_factor"]
    assert abs(lin.value - 1.2) < 4 * lin.stderr and lin.stderr / 1.2 < 0.01
    assert abs(gas.value - 0.30) < 4 * gas.stderr and gas.stderr / 0.30 < 0.003
    d = f.to_dict()
    assert KEYS <= set(d) and "identifiability" in d
    assert d["params"]["linear_damping"]["value"] == lin.value and d["setup"] == "synthetic.h5:/setup"
    assert d["channels"]["x_p"]["decays"][0]["n_samples"] < 3.5 * FS  # the quiet tail is not fitted for ever
    json.dumps(d, allow_nan=False)
    assert "R^2" in f.text() and "what the decays determine" in f.text()


def test_identifiability_says_what_the_decay_determines(fitted):
    ident = fitted.joint.identifiability
    assert {"linear_damping", "gas_stiffness_factor"} <= set(ident["determined"])
    # f_c was 0: the decay bounds it tightly at the level it would matter (f_c A^2 ~ f_l).
    assert ident["parameters"]["cubic_damping"]["relative_stderr"] < 0.2
    assert ident["parameters"]["linear_damping"]["variance_inflation"] >= 1.0


def test_two_plucks_are_fitted_alone_and_jointly(config2):
    s, text, p = config2
    truth = replace(p, f_l=1.4)
    ch, events = record(truth, releases=(0.5, 3.0), duration=5.5)
    f = fl.fit_engine(Run({"x_p": ch}, events, text), identified(decays=((0.5, 3.0, 5.6, 0.2), (3.0, 5.5, 5.6, 0.2))))
    c = f.channels["x_p"]
    assert len(c.decays) == 2 and c.joint.result.names[-3:] == ["x_p0[1]", "v_p0[1]", "offset[1]"]
    assert f.parameters["linear_damping"].value == pytest.approx(1.4, rel=0.01)
    assert c.joint.parameters["linear_damping"].stderr < min(d.parameters["linear_damping"].stderr for d in c.decays)


def test_a_millimetre_channel_is_converted_and_volts_are_refused(config2, fitted):
    s, text, p = config2
    ch, events = record(replace(p, f_l=1.2, phi=0.30), scale=1e-3, units="mm")
    f = fl.fit_engine(Run({"x_p": ch}, events, text), identified(units="mm"))
    # the same fit in other units: equal to far within its own uncertainty (a hundredth of it: the optimiser's tolerance)
    same, ref = f.parameters["gas_stiffness_factor"], fitted.parameters["gas_stiffness_factor"]
    assert abs(same.value - ref.value) < 1e-2 * ref.stderr and same.stderr == pytest.approx(ref.stderr, rel=1e-3)
    volts, events = record(p, units="V")
    with pytest.raises(fl.UserError, match=r"^synthetic.h5: channel 'x_p' is in 'V', not a displacement") as err:
        fl.fit_engine(Run({"x_p": volts}, events, text), identified(units="V"))
    assert "\n" not in str(err.value)


def test_needs_a_setup_and_a_decay(config2):
    s, text, p = config2
    ch, events = record(p, duration=1.5)
    with pytest.raises(fl.UserError, match="needs a setup"):
        fl.fit_engine(Run({"x_p": ch}, events, None), identified())
    with pytest.raises(fl.UserError, match="no free decay"):
        fl.fit_engine(Run({"x_p": ch}, events, text), identified(decays=()))
