"""Every script in examples/ runs on the simulated rig (in its --quick form, to keep CI short)."""

import runpy
from pathlib import Path

import pytest

import fpse_lab as fl

EXAMPLES = Path(__file__).parents[1] / "examples"


def run_example(name, *argv):
    return runpy.run_path(str(EXAMPLES / name), run_name="example")["main"](list(argv))


def test_heat_soak_pluck(tmp_path, capsys):
    lab = run_example("heat_soak_pluck.py", "--quick", "--output", str(tmp_path / "hsp.h5"))
    assert lab.outcome.status == "complete" and lab.outcome.heater_off
    from fpse_lab.runs.reader import open_run

    with open_run(lab.outcome.path) as run:
        assert [e.kind for e in run.events].count("pluck") == 2  # the example's two (a script plucks for itself)
    assert "stable at" in capsys.readouterr().out


def test_temperature_sweep(tmp_path, capsys):
    points = run_example("temperature_sweep.py", "--quick", "--output", str(tmp_path / "sweep.h5"))
    assert [p.setpoint_c for p in points] == [316.0, 317.0] and all(d.reason == "noise" for p in points for d in p.decays)
    assert "complete" in capsys.readouterr().out


def test_identify_a_folder(tmp_path, capsys):
    results = run_example("identify_folder.py", str(tmp_path), "--quick")
    assert len(results) == 2
    for result in results.values():
        d = result.channels["x_p"].decays[0]
        assert d.zeta == pytest.approx(0.21, abs=0.03) and d.fn_hz == pytest.approx(5.6, abs=0.3)
    assert "decay 0: zeta" in capsys.readouterr().out
