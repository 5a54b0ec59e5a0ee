"""fl.summary / `fpse-lab summary` on a temperature sweep with a known zeta(T): rows, steps from
the sweep_point events (or clustered by temperature), the measured onset, the model's onset."""

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import h5py
import pytest

import fpse_lab as fl
from fpse_lab.app.results import IdentifyResult
from fpse_lab.cli import main

from .conftest import ONSET_C, PLUCKS, STEPS_C, true_zeta


@pytest.fixture(scope="module")
def sweep_summary(sweep_result):
    return fl.summary(sweep_result)


def test_rows_steps_and_weighted_means(sweep_summary):
    s = sweep_summary
    assert len(s.rows) == len(STEPS_C) * PLUCKS and all(r["regime"] == "decay" for r in s.rows)
    assert [st["setpoint_c"] for st in s.steps] == list(STEPS_C)  # from the sweep_point events
    for st, temp in zip(s.steps, STEPS_C):
        assert st["n_decays"] == PLUCKS and st["hot_end_c"] == pytest.approx(temp, abs=0.1)
        assert abs(st["zeta"] - true_zeta(temp)) < 4 * st["zeta_stderr"]
        assert abs(st["fn_hz"] - 5.6) < 4 * st["fn_stderr_hz"]
        members = [r for r in s.rows if r["step"] == st["index"]]
        w = [1 / r["zeta_stderr"] ** 2 for r in members]
        assert st["zeta"] == pytest.approx(sum(wi * r["zeta"] for wi, r in zip(w, members)) / sum(w), rel=1e-12)


def test_inputs_may_come_as_a_list(sweep_result, sweep_summary):
    """fl.summary(["a.h5", "b.h5"]) as the README writes it, the same as fl.summary("a.h5", "b.h5")."""
    listed = fl.summary([sweep_result.source])
    assert [r["zeta"] for r in listed.rows] == pytest.approx([r["zeta"] for r in sweep_summary.rows], rel=1e-9)


def test_measured_onset_of_the_sweep(sweep_summary):
    o = sweep_summary.onset
    assert set(o) >= {"hot_end_c", "ci_c", "method", "reached"}
    assert o["reached"] is False  # the hottest step (300 °C) still decays; the truth is 357 °C
    assert o["ci_c"][0] <= ONSET_C <= o["ci_c"][1]
    assert "extrapolation" in o["statement"]
    text = sweep_summary.text()
    assert "measured onset: the data do not reach the onset" in text and "model onset:" in text


def test_without_events_steps_are_clustered_by_temperature(sweep_result, tmp_path):
    copy = tmp_path / "no_events.h5"  # the same run without its events
    shutil.copy(sweep_result.source, copy)
    with h5py.File(copy, "r+") as f:
        del f["events"]
    s = fl.summary(IdentifyResult.from_dict({**sweep_result.to_dict(), "source": str(copy)}))
    assert [st["setpoint_c"] for st in s.steps] == [None] * len(STEPS_C)
    assert [round(st["hot_end_c"]) for st in s.steps] == [round(t) for t in STEPS_C]
    assert all(st["n_decays"] == PLUCKS for st in s.steps)


def test_model_onset_comes_from_fl_stability(sweep_result, monkeypatch):
    sweep_run = sweep_result  # identified once; the summary reads the run's setup and events again
    assert fl.summary(sweep_run).model_onset_c is None  # fl.stability not there (yet): None, and why
    calls = []

    def stand_in(setup):  # the model's fl.stability, as issue 8 names it
        calls.append(setup.name)
        return SimpleNamespace(onset_c=412.5)

    monkeypatch.setattr(fl, "stability", stand_in, raising=False)
    s = fl.summary(sweep_run)
    assert s.model_onset_c == 412.5 and calls == ["config2"]
    monkeypatch.setattr(fl, "stability", lambda setup: SimpleNamespace(onset_c=None), raising=False)
    s = fl.summary(sweep_run)
    assert s.model_onset_c is None and "never self-oscillates" in s.data["model_onset_note"]


def test_cli_summary_json_and_figure(capsys, tmp_path):
    csv = Path(__file__).parents[1] / "data" / "daq_tab.tsv"  # one decay at 180 °C
    code = main(["summary", str(csv), "--json", "--plot", str(tmp_path / "s.png")])
    out = capsys.readouterr().out
    assert code == 0
    d = json.loads(out)
    assert {"rows", "steps", "onset", "model_onset_c"} <= set(d)
    assert set(d["onset"]) >= {"hot_end_c", "ci_c", "method", "reached"}
    assert d["rows"][0]["hot_end_c"] == pytest.approx(180.0, abs=0.02) and d["onset"]["ci_c"][1] is None
    assert d["model_onset_c"] is None and "no setup" in d["model_onset_note"]
    assert (tmp_path / "s.png").stat().st_size > 20_000
    assert main(["summary", str(tmp_path / "nope.h5")]) == 2
    assert capsys.readouterr().err.strip() == f"error: {tmp_path / 'nope.h5'}: no such file"
