"""End to end: record the thesis's rigs on the simulated rig, identify them from the run file."""

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from fpse_lab.acquire.session import record_run
from fpse_lab.cli import main
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[1] / "configs"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name in ("config1", "config2"):
        setup, text = load_setup(CONFIGS / f"{name}.yaml")
        path = tmp_path_factory.mktemp(name) / f"{name}.h5"
        assert record_run(setup, text, name, path, 8.0, pace=False)[0] == "complete"
        out[name] = path
    return out


# The thesis's log-decrement figures (Fig. 5.7, 5.8); the issue asks for 10 % in zeta, 3 % in f_n.
@pytest.mark.parametrize("name, zeta, fn", [("config1", 0.31, 1.59), ("config2", 0.21, 5.60)])
def test_identify_gives_the_thesis_figures(runs, capsys, name, zeta, fn):
    path = runs[name]
    before = _datasets(path)
    assert main(["identify", str(path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    decay = result["channels"]["x_p"]["decay"]
    assert result["channels"]["x_p"]["regime"] == "decay"
    assert decay["zeta"] == pytest.approx(zeta, rel=0.10)
    assert decay["fn_hz"] == pytest.approx(fn, rel=0.03)
    for key in ("zeta_stderr", "fn_stderr_hz", "fd_hz", "method", "methods"):
        assert key in decay
    assert "peak_hz" in result["channels"]["x_p"]["spectrum"]
    assert len(result["channels"]["x_p"]["segments"]) == 1
    # The result went into /analysis; the raw data are untouched.
    with h5py.File(path, "r") as f:
        stored = [json.loads(f["analysis"][k][()]) for k in f["analysis"]]
        assert stored[-1]["channels"]["x_p"]["decay"]["zeta"] == decay["zeta"]
        assert f["analysis"][list(f["analysis"])[-1]].attrs["software_version"]
    after = _datasets(path)
    assert after.keys() == before.keys() and all(np.array_equal(after[k], before[k]) for k in before)


def test_fit_reaches_r2_with_stderr_on_every_parameter(runs, capsys, tmp_path):
    assert main(["identify", str(runs["config2"]), "--fit", "--json", "--no-store", "--plot", str(tmp_path / "r.png")]) == 0
    fit = json.loads(capsys.readouterr().out)["fit"]
    assert fit["r2"] >= 0.99 and fit["residual_rms"] > 0
    for name, p in fit["params"].items():
        assert p["stderr"] is not None and p["stderr"] > 0, name
    assert fit["params"]["linear_damping"]["value"] == pytest.approx(1.49, rel=0.02)
    assert fit["params"]["gas_stiffness_factor"]["value"] == pytest.approx(0.295, rel=0.02)
    assert (tmp_path / "r.png").stat().st_size > 10000


def _datasets(path):
    """Every raw dataset's values (everything but /analysis)."""
    out = {}

    def take(name, obj):
        if isinstance(obj, h5py.Dataset) and not name.startswith("analysis"):
            out[name] = obj[()]

    with h5py.File(path, "r") as f:
        f.visititems(take)
    return out


@pytest.mark.parametrize("name", ["config1", "config2"])
def test_probe_channel_agrees_with_the_fit_of_the_true_displacement(runs, name):
    """The simulator's own truth: identify on the recorded probe channel (noise, probe
    calibration, quantisation) and identify on /sim's true x_p_true of the same run, with white
    noise of the probe channel's level added, give the same decay within their standard errors.
    (Noiseless, the truth shows the displacer's heavily damped coupling as further modes, which
    moves f_n by about 0.1 %; at the probe's noise no test can tell them from the piston's decay,
    so the comparison is made at the same noise: it measures what the probe chain adds.)"""
    from fpse_lab.analysis.channel import ArrayChannel
    from fpse_lab.analysis.identify import identify
    from fpse_lab.runs.reader import open_run

    with open_run(runs[name]) as run:
        result = identify(run.channels, run.events)["channels"]["x_p"]
        probe = result["decay"]
        ch = run.channels["x_p"]
        with h5py.File(runs[name], "r") as f:
            true = f["sim/x_p_true"][:]
        noisy = true + result["noise_std"] * np.random.default_rng(7).standard_normal(true.size)
        truth = identify({"x_p": ArrayChannel("x_p", "m", ch.sample_rate_hz, noisy, ch.t0_s)},
                         run.events)["channels"]["x_p"]["decay"]
    for key, se in (("zeta", "zeta_stderr"), ("fn_hz", "fn_stderr_hz")):
        assert abs(probe[key] - truth[key]) < 4 * math.hypot(probe[se], truth[se]), key
