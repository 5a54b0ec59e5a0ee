"""The thesis's experiment end to end: a temperature sweep of config2 on the simulated rig,
its summary, and the engine model's linearisation at each step's measured hot end.

The simulated rig integrates the nonlinear engine, so a pluck's amplitude matters: at 2 mm
f_n lies up to 0.12 % above the small-signal linearisation (7 standard errors at 315 C,
docs/stability-and-fit.md); at 0.5 mm that bias is a sixteenth of it and the measured steps
agree with the linearisation within their errors.
"""

from __future__ import annotations

import pytest

import fpse_lab as fl
from fpse_lab.model.engine import engine_params
from fpse_lab.model.linear import modes

from .conftest import CONFIG2


def _sweep(folder, amplitude_m: float):
    from fpse_lab.app.recording import RunOptions, sweep

    out = folder / "sweep.h5"
    setup = fl.load_setup(CONFIG2)  # the rig starts settled at the setup's 315 C
    outcome = sweep(setup, [315.0, 272.0], RunOptions(output=out, pace=False), plucks=2, amplitude_m=amplitude_m)
    assert outcome.status == "complete", outcome
    return setup, fl.summary(out)


def _piston(setup, hot_end_c: float):
    return next(m for m in modes(engine_params(setup.engine, hot_temperature_k=hot_end_c + 273.15)) if m.name == "piston")


@pytest.fixture(scope="module")
def small_plucks(tmp_path_factory):
    return _sweep(tmp_path_factory.mktemp("small"), 0.0005)


def test_each_step_agrees_with_the_linearised_engine(small_plucks):
    """Each step's weighted zeta and f_n against the linearisation at its measured hot end: the
    standardised differences z are consistent with chance (sum of z^2 below the 99.9 % point
    of chi-square with 4 degrees of freedom, no |z| above 4). Over seeds 1-6 of this sweep the
    largest |z| was 2.7."""
    from scipy.stats import chi2

    setup, summary = small_plucks
    assert len(summary.steps) == 2 and sorted(s["setpoint_c"] for s in summary.steps) == [272.0, 315.0]
    z = []
    for step in summary.steps:
        assert step["n_decays"] == 2 and abs(step["hot_end_c"] - step["setpoint_c"]) < 1.0
        piston = _piston(setup, step["hot_end_c"])
        assert (step["model_zeta"], step["model_fn_hz"]) == (piston.damping_ratio, piston.natural_frequency_hz)
        z += [(step["zeta"] - piston.damping_ratio) / step["zeta_stderr"],
              (step["fn_hz"] - piston.natural_frequency_hz) / step["fn_stderr_hz"]]
    assert max(map(abs, z)) < 4 and sum(v * v for v in z) < chi2.ppf(0.999, len(z)), z


def test_every_decay_of_a_default_sweep_is_the_piston_mode(tmp_path):
    """With the default 2 mm plucks the release also excites a heavily damped 8 Hz transient
    (zeta 0.8) that is larger than the piston's mode for its first tens of ms; every decay
    still reports the piston's mode: within the documented amplitude bias of the
    linearisation (f_n up to +0.12 %, zeta within 3 se), here allowed 1 % and 3 %."""
    setup, summary = _sweep(tmp_path, 0.002)
    assert len(summary.rows) == 4
    for row in summary.rows:
        piston = _piston(setup, row["hot_end_c"])
        assert row["regime"] == "decay"
        assert abs(row["fn_hz"] / piston.natural_frequency_hz - 1) < 0.01, row
        assert abs(row["zeta"] / piston.damping_ratio - 1) < 0.03, row
