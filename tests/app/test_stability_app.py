"""``fl.stability`` and ``fpse-lab stability``: the result object, its JSON, the onset, sweeps and errors."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

import fpse_lab as fl
from fpse_lab.cli import main
from fpse_lab.model import linear
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"

# Every key ``fpse-lab stability --json`` printed before the application layer: kept (issue 8).
KEYS = {"setup", "model", "equilibrium", "jacobian", "eigenvalues", "modes", "max_growth_rate_per_s", "stable",
        "self_oscillates", "verdict", "hopf", "reasons", "sweeps", "plot"}
SWEEP_KEYS = {"text", "parameter", "key", "values", "eigenvalues", "max_growth_rate_per_s", "natural_frequency_hz",
              "damping_ratio", "hopf_points"}


def setup(name):
    return load_setup(CONFIGS / f"{name}.yaml")[0]


def with_rod(s, diameter_m):
    return s.model_copy(update={"engine": s.engine.model_copy(update={
        "rod": s.engine.rod.model_copy(update={"diameter_m": diameter_m})})})


@pytest.fixture(scope="module")
def config1():
    return fl.stability(setup("config1"), sweeps=[fl.Sweep("hot_temperature_k", 300.0, 700.0, 9),
                                                  "engine.load.linear_damping_n_s_per_m=0:0.0002:5"])


def test_result_object_and_its_json(config1):
    r = config1
    d = r.to_dict()
    assert KEYS <= set(d) and {"onset_c", "onset_range_c"} <= set(d)
    assert all(SWEEP_KEYS <= set(s) for s in d["sweeps"])
    json.dumps(d, allow_nan=False)
    assert d["setup"] == r.setup == "config1" and d["stable"] is r.stable is True
    piston = next(m for m in r.modes if m.name == "piston")
    assert piston.natural_frequency_hz == pytest.approx(1.59, rel=0.005)  # the configs' fit (docs/engine-model.md)
    assert piston.damping_ratio == pytest.approx(0.31, rel=0.01)
    with pytest.raises(AttributeError):
        r.onset_c = 1.0  # frozen


def test_config1_load_damping_hopf_point_and_its_sweep(config1):
    lin = config1.hopf["linear_damping"]
    assert lin.found and lin.mode == "piston" and lin.unstable == "below" and 0 < lin.value < 1e-3
    below, above = (linear.growth_rate(replace(config1.params, f_l=lin.value * f)) for f in (0.9, 1.1))
    assert above < 0 < below
    hot, damp = config1.sweeps
    assert hot.sweep.key == "engine.hot_temperature_k" and len(hot.eigenvalues) == 9 and hot.hopf_points == ()
    assert damp.hopf_points[0].value == pytest.approx(lin.value, rel=1e-6)
    assert lin.lyapunov.onset in ("supercritical", "subcritical")


def test_onset_none_when_the_model_never_starts():
    # NOTES.md: with equal magnets the displacer's gas drive stays below half its loss at any T_h.
    r = fl.stability(setup("config2"))
    assert r.onset_c is None and r.onset_range_c == (pytest.approx(24.85), 800.0)
    assert not r.hopf["hot_temperature_k"].found and "0.46 of its own losses" in r.hopf["hot_temperature_k"].reason
    assert "none for a hot end from 25 C to 800 C" in r.text()


def test_onset_is_where_the_linearised_model_starts_to_grow():
    # With a 0.2 mm displacer rod config2 has a Hopf point in T_h: the onset, in degC.
    r = fl.stability(with_rod(setup("config2"), 0.0002))
    assert r.onset_c == pytest.approx(r.hopf["hot_temperature_k"].value - 273.15)
    assert 150 < r.onset_c < 220 and r.hopf["hot_temperature_k"].within_tec_limit
    p = r.params
    assert linear.growth_rate(p.with_hot_temperature(r.onset_c + 273.15 - 1)) < 0
    assert linear.growth_rate(p.with_hot_temperature(r.onset_c + 273.15 + 1)) > 0
    assert f"hot end at {r.onset_c:.1f} C" in r.text()


def test_onset_at_the_cold_end_when_it_always_grows():
    r = fl.stability(with_rod(setup("config2"), 0.002))
    assert r.self_oscillates and r.onset_c is not None and r.onset_c < 30.0


def test_sweep_grammar_and_errors():
    assert fl.Sweep.parse("linear_damping=0.1:10:3:log").values.tolist() == pytest.approx([0.1, 1.0, 10.0])
    assert fl.Sweep.parse("temperature_difference_k=10:20:2").key == "hot_temperature_k = cold_temperature_k + value"
    assert fl.Sweep.parse("linear_damping_n_s_per_m=0:1:2").key == "engine.load.linear_damping_n_s_per_m"
    for bad in ["hot_temperature_k", "nonsense=1:2:3", "linear_damping=1:2", "linear_damping=a:2:3",
                "linear_damping=0:1:1", "linear_damping=1:1:3", "linear_damping=0:1:2:log", "linear_damping=0:inf:3"]:
        with pytest.raises(fl.UserError, match=r"^sweep '" + bad.split("=")[0]):
            fl.Sweep.parse(bad)
    with pytest.raises(fl.UserError, match=r"--sweep 'linear_damping=-1:1:3': engine.load.linear_damping"):
        fl.stability(setup("config3"), sweeps=[fl.Sweep.parse("linear_damping=-1:1:3", source="--sweep")])


def test_cli_prints_to_dict_and_writes_the_figure(tmp_path, capsys):
    s = str(CONFIGS / "config3.yaml")
    assert main(["stability", "--setup", s, "--json", "--sweep", "gas_stiffness_factor=0.2:1:5",
                 "--plot", str(tmp_path / "s.png")]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = fl.stability(setup("config3"), sweeps=["gas_stiffness_factor=0.2:1:5"]).to_dict()
    expected["plot"] = str(tmp_path / "s.png")
    assert out == json.loads(json.dumps(expected))
    assert (tmp_path / "s.png").stat().st_size > 10000
    assert main(["stability", "--setup", s, "--sweep", "x=1"]) == 2
    assert capsys.readouterr().err.startswith("error: --sweep 'x=1'")
    assert main(["stability", "--setup", s, "--plot", str(tmp_path / "s.txt")]) == 2
    assert "--plot must end in" in capsys.readouterr().err
