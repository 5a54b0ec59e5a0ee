"""fl.open_run / fl.identify and `fpse-lab identify` as a user meets them: result objects, the hot
end of each decay, many files, per-channel errors and exit codes, storing, bad input."""

import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import fpse_lab as fl
from fpse_lab.app.results import IdentifyResult

ROOT = Path(__file__).parents[2]
DATA = ROOT / "tests" / "data"


def test_result_objects_and_hot_end_from_the_tec_record(config2_run):
    with fl.open_run(config2_run) as run:
        assert run.status == "complete" and run.setup.name == "config2" and run.hot_end.source == "/tec/temperature_c"
        result = fl.identify(run)
    ch = result.channels["x_p"]
    d = ch.decays[0]
    assert d.zeta == pytest.approx(0.21, rel=0.05) and d.fn_hz == pytest.approx(5.6, rel=0.02)
    assert d.zeta_stderr > 0 and d.fn_stderr_hz > 0 and d.fd_hz < d.fn_hz and d.regime == "decay"
    assert set(d.methods) >= {"least_squares", "log_decrement"} and d.methods["least_squares"].zeta == d.zeta
    assert 1.0 <= d.t_start_s < 1.2 and d.t_end_s > d.t_start_s  # released by the 1 s pluck
    # hot_end_c: the mean of the TEC readings while the decay is active, read independently here
    a, b = d.data["active_s"]
    with h5py.File(config2_run, "r") as f:
        t, temp = f["tec/time"][:], f["tec/temperature_c"][:]
    inside = (t >= a) & (t <= b)
    assert inside.sum() >= 1
    expected = temp[inside].mean() if inside.sum() >= 2 else np.interp((a + b) / 2, t, temp)
    assert d.hot_end_c == pytest.approx(expected, abs=1e-9)
    assert ch.decay.hot_end_c == pytest.approx(d.hot_end_c)
    # to_dict keeps the analysis's keys and adds the application's
    out = result.to_dict()
    assert out["channels"]["x_p"]["segments"][0]["decay"]["hot_end_c"] == d.hot_end_c
    assert {"source", "software_version", "format", "channels"} <= set(out)
    assert json.loads(json.dumps(out)) == out
    with pytest.raises(Exception):
        d.zeta = 1.0  # frozen


def test_added_analysis_keys_survive_to_dict():
    from fpse_lab.app.results import IdentifyResult

    d = {"source": "x", "channels": {"x_p": {"units": "m", "new_channel_key": [1, 2], "segments": [
        {"index": 0, "regime": "decay", "start_s": 0.0, "stop_s": 1.0,
         "decay": {"zeta": 0.1, "zeta_stderr": 0.01, "start_s": 0.0, "duration_s": 1.0, "new_decay_key": {"a": 1},
                   "methods": {"new_method": {"zeta": 0.1}}}}]}}, "new_top_key": 3}
    r = IdentifyResult.from_dict(d)
    assert r.to_dict() == d and r.channels["x_p"].decays[0].methods["new_method"].zeta == 0.1


def test_cli_json_is_to_dict_and_says_where_it_stored(config2_run, cli, tmp_path):
    path = tmp_path / "run.h5"
    shutil.copy(config2_run, path)
    code, out, err = cli("identify", path, "--json")
    assert code == 0, err
    printed = json.loads(out)
    with h5py.File(path, "r") as f:
        stored_name = list(f["analysis"])[-1]
        stored = json.loads(f["analysis"][stored_name][()])
    assert printed["stored"] == f"/analysis/{stored_name}"
    assert stored["channels"] == printed["channels"]
    assert printed == fl.identify(path).to_dict() | {"stored": printed["stored"]}
    text = IdentifyResult.from_dict(printed).text()  # what `identify` prints without --json
    assert f"stored: /analysis/{stored_name} (in {path})" in text and "hot end: from /tec/temperature_c" in text
    assert "±" in text and "+-" not in text


def test_many_files_folders_and_globs(config2_run, cli, tmp_path, monkeypatch):
    for name in ("config2-a.h5", "config2-b.h5"):
        shutil.copy(config2_run, tmp_path / name)
    folder = tmp_path / "scopes"
    folder.mkdir()
    for name in ("rigol_ds1054z.csv", "lecroy_wr6100.csv"):
        shutil.copy(DATA / name, folder / name)
    monkeypatch.chdir(tmp_path)
    # the README's Quick start, the pattern unexpanded by a shell: one result per file
    code, out, err = cli("identify", "config2-*.h5", "--json", "--no-store")
    assert code == 0, err
    assert [r["source"] for r in json.loads(out)] == ["config2-a.h5", "config2-b.h5"]
    code, out, _ = cli("identify", folder, "--json")  # a folder: each file, sorted
    assert code == 0 and [Path(r["source"]).name for r in json.loads(out)] == ["lecroy_wr6100.csv", "rigol_ds1054z.csv"]
    code, out, _ = cli("identify", folder / "rigol_ds1054z.csv", folder / "lecroy_wr6100.csv")
    assert code == 0 and out.count("source: ") == 2 and "Rigol DS1000Z CSV export" in out
    code, out, err = cli("identify", folder, "missing.h5", "--json")  # one bad input: the others printed
    entries = json.loads(out)
    assert code == 1 and err.strip() == "error: missing.h5: no such file"
    assert len(entries) == 3 and entries[-1] == {"source": "missing.h5", "error": "missing.h5: no such file"}
    code, _, err = cli("identify", "nothing-*.h5")
    assert code == 2 and err.strip() == "error: nothing-*.h5: no file matches"


def _csv(path, columns):
    t = np.arange(2000) / 1000.0
    head = "time [s]," + ",".join(columns)
    rows = [f"{ti:.4f}," + ",".join(f"{col(ti):.6f}" for col in columns.values()) for ti in t]
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path


def _decay(ti):
    return math.exp(-0.05 * 2 * math.pi * 5 * ti) * math.cos(2 * math.pi * 5 * ti)


def test_a_channel_that_fails_does_not_sink_the_others(cli, tmp_path):
    path = _csv(tmp_path / "two.csv", {"x_p [mm]": _decay, "x_d [mm]": lambda t: 1.25})
    code, out, err = cli("identify", path, "--json")
    assert code == 1
    assert err.strip() == f"error: {path}: channel 'x_d': the signal is flat (every sample is 1.25 mm)"
    result = json.loads(out)
    assert "flat" in result["channels"]["x_d"]["error"]
    assert result["channels"]["x_p"]["decay"]["zeta"] == pytest.approx(0.05, rel=0.01)
    code, out, _ = cli("identify", path)
    assert code == 1 and "x_d [mm]: error: channel 'x_d': the signal is flat" in out
    only_flat = _csv(tmp_path / "flat.csv", {"x_d [mm]": lambda t: 1.25})
    code, out, err = cli("identify", only_flat)
    assert code == 2 and out == "" and err.count("error: ") == 1 and "flat" in err


def test_voltage_channels_in_volts_and_converted(cli, tmp_path):
    path = _csv(tmp_path / "probe.csv", {"probe [V]": lambda t: 2.5 + 0.8 * _decay(t)})
    volts = fl.identify(path).channels["probe"]
    assert volts.units == "V" and volts.decay.zeta == pytest.approx(0.05, rel=0.01)
    metres = fl.identify(path, sensitivity_v_per_m=2000.0).channels["probe"]
    assert metres.units == "m" and metres.decay.zeta == pytest.approx(volts.decay.zeta, rel=1e-6)
    amplitude = [c.decays[0].methods["least_squares"].data["modes"][0]["amplitude"] for c in (volts, metres)]
    assert amplitude[1] == pytest.approx(amplitude[0] / 2000, rel=1e-6)
    code, _, err = cli("identify", path, "--fit", "--setup", ROOT / "configs" / "config2.yaml")
    assert code == 2 and "the engine model is fitted to displacement" in err and err.count("\n") == 1


def test_philtec_calibration_sheet(tmp_path):
    from drivers.probe.philtec import PhiltecCalibration

    gap = np.linspace(0.5e-3, 3e-3, 11)
    volts = 5.0 - 1.2e3 * gap  # far side: the output falls as the gap grows
    sheet = tmp_path / "sheet.csv"
    sheet.write_text("gap [mm],volts [V]\n" + "\n".join(f"{g * 1e3:.3f},{v:.4f}" for g, v in zip(gap, volts)) + "\n")
    cal = PhiltecCalibration(gap, volts, "far")
    x_true = lambda t: 1.5e-3 + 0.4e-3 * _decay(t)  # noqa: E731  (the gap, m)
    path = _csv(tmp_path / "probe.csv", {"probe [V]": lambda t: float(cal.volts_from_gap(x_true(t)))})
    ch = fl.identify(path, calibration=sheet).channels["probe"]
    assert ch.units == "m" and ch.data["converted_from"]["with"].startswith("Philtec calibration")
    assert ch.decay.zeta == pytest.approx(0.05, rel=0.01)
    assert ch.decays[0].methods["least_squares"].data["offset"] == pytest.approx(1.5e-3, rel=0.01)


@pytest.mark.parametrize("plot, message", [("r.txt", "must end in .png, .pdf or .svg"), ("missing/r.png", "does not exist")])
def test_bad_plot_paths_are_refused_before_any_work(config2_run, cli, tmp_path, plot, message):
    path = tmp_path / "run.h5"
    shutil.copy(config2_run, path)
    code, out, err = cli("identify", path, "--plot", tmp_path / plot)
    assert code == 2 and message in err and out == ""
    with h5py.File(path, "r") as f:
        assert "analysis" not in f


def test_empty_run_says_there_is_no_data(cli, tmp_path):
    from fpse_lab.runs.writer import RunWriter

    path = tmp_path / "empty.h5"
    with RunWriter(path) as w:
        w({"kind": "start", "time": "2026-01-01T00:00:00+00:00", "setup_name": "x", "setup_text": "name: x\n",
           "setup_path": "x.yaml", "software_version": "test", "metadata": {}})
        w({"kind": "descriptor", "streams": {"channels": {"sample_rate_hz": 1000.0, "attrs": {}, "fields": {
            "x_p": {"units": "m", "dtype": "float64", "description": "piston"}}}}})
        w({"kind": "stop", "time": "2026-01-01T00:00:01+00:00", "status": "aborted", "reason": "no samples"})
    code, _, err = cli("identify", path)
    assert code == 2 and err.strip() == f"error: {path}: no data: the run holds no samples (status aborted)"


def test_a_run_still_being_recorded_asks_for_no_store(cli, tmp_path):
    path = tmp_path / "live.h5"
    writer = subprocess.Popen([sys.executable, str(ROOT / "tests" / "runs" / "simrun.py"), str(path), "30"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline().strip() == "started"
        time.sleep(1.2)  # a second of samples flushed
        code, _, err = cli("identify", path)
        assert code == 2 and "still being recorded" in err and "--no-store" in err and "recover" not in err
        code, out, err = cli("identify", path, "--no-store", "--json")
        assert code in (0, 1), err
        assert json.loads(out)["channels"]["x_p"]["n_samples"] >= 5000 and "stored" not in json.loads(out)
    finally:
        writer.terminate()
        writer.wait(timeout=30)


def test_a_stored_result_keeps_its_fit(config2_run, tmp_path):
    """identify --fit on a finished run stores the analysis and still reports the fit (the
    stored result was rebuilt from its dict and lost the fit's text)."""
    path = tmp_path / "run.h5"
    shutil.copy(config2_run, path)
    result = fl.identify(path, store=True, fit=True)
    assert result.stored and result.stored.startswith("/analysis/")
    assert result.fit is not None and "fit of the engine model" in result.text()
    assert result.to_dict()["stored"] == result.stored and result.to_dict()["fit"] == result.fit.to_dict()
