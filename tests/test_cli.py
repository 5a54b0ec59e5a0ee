"""The command line as a user meets it: runs recorded, bad input refused in one line, nothing lost."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from fpse_lab.cli import main

ROOT = Path(__file__).parents[1]
CONFIG2 = ROOT / "configs" / "config2.yaml"


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_record_writes_a_complete_run(tmp_path, capsys):
    out_path = tmp_path / "run.h5"
    code, out, err = run_cli(capsys, "record", "--setup", CONFIG2, "--duration", 2, "--no-pace", "--output", out_path)
    assert code == 0 and out.strip() == str(out_path)
    assert "recording:" in err  # plain progress lines when stderr is not a terminal
    with h5py.File(out_path, "r") as f:
        assert f.attrs["status"] == "complete"
        assert f.attrs["setup_name"] == "config2"
        x = f["channels/x_p"]
        assert x.shape == (2000,) and x.attrs["units"] == "m" and x.attrs["sample_rate_hz"] == 1000
        assert x.chunks is not None and x.maxshape == (None,)
        assert f["setup"][()].decode() == CONFIG2.read_text()
        assert len(f["tec/temperature_c"]) >= 4


def test_record_without_output_goes_to_data_with_a_new_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    paths = []
    for _ in range(2):
        code, out, _ = run_cli(capsys, "record", "--setup", CONFIG2, "--duration", 0.5, "--no-pace")
        assert code == 0
        paths.append(Path(out.strip()))
    assert paths[0] != paths[1] and all(p.parent == Path("data") and p.exists() for p in paths)


def test_existing_output_is_refused_and_untouched(tmp_path, capsys):
    out_path = tmp_path / "old.h5"
    out_path.write_bytes(b"precious data")
    code, _, err = run_cli(capsys, "record", "--setup", CONFIG2, "--no-pace", "--output", out_path)
    assert code == 2 and "already exists" in one_line_error(err)
    assert out_path.read_bytes() == b"precious data"


@pytest.mark.parametrize("text, expected", [
    ("name: [unclosed", "not valid YAML"),
    ("- a\n- b\n", "mapping"),
])
def test_broken_setup_files(tmp_path, capsys, text, expected):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    code, _, err = run_cli(capsys, "record", "--setup", bad, "--no-pace", "--output", tmp_path / "r.h5")
    line = one_line_error(err)
    assert code == 2 and str(bad) in line and expected in line
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("old, new, key", [
    ("  sample_rate_hz: 1000", "  sample_rate_hz: 1000\n  sampel_rate: 5", "sensor.sampel_rate"),
    ("  sample_rate_hz: 1000", "  sample_rate_hz: fast", "sensor.sample_rate_hz"),
    ("  mean_pressure_pa: 101500", "  mean_pressure_pa: -5", "engine.mean_pressure_pa"),
    ("  setpoint_c: 315.0 ", "  setpoint_c: 400.0 ", "tec"),
    ("  dialect: arroyo", "  dialect: keithley", "tec.dialect"),
])
def test_bad_keys_and_values_name_the_key_and_file(tmp_path, capsys, old, new, key):
    text = CONFIG2.read_text()
    assert old in text
    bad = tmp_path / "typo.yaml"
    bad.write_text(text.replace(old, new, 1))
    code, _, err = run_cli(capsys, "record", "--setup", bad, "--no-pace", "--output", tmp_path / "r.h5")
    line = one_line_error(err)
    assert code == 2 and str(bad) in line and key in line


def test_missing_setup_and_bad_flags(tmp_path, capsys):
    code, _, err = run_cli(capsys, "record", "--setup", tmp_path / "nope.yaml")
    assert code == 2 and "not found" in one_line_error(err)
    with pytest.raises(SystemExit) as exc:
        main(["record", "--setup", str(CONFIG2), "--duration", "-3"])
    assert exc.value.code == 2
    one_line_error(capsys.readouterr().err)


def _spawn_record(out_path, cwd):
    return subprocess.Popen([sys.executable, "-m", "fpse_lab", "record", "--setup", str(CONFIG2), "--duration", "60",
                             "--output", str(out_path)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_samples(path, n, timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            try:
                with h5py.File(path, "r", swmr=True) as f:
                    if f["channels/x_p"].shape[0] >= n:
                        return
            except (OSError, KeyError):
                pass
        time.sleep(0.2)
    raise AssertionError(f"{path} never reached {n} samples")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_leaves_an_aborted_run_with_all_data(tmp_path, sig):
    out_path = tmp_path / "run.h5"
    proc = _spawn_record(out_path, tmp_path)
    _wait_for_samples(out_path, 1500)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode != 0 and "Traceback" not in err
    with h5py.File(out_path, "r") as f:
        assert f.attrs["status"] == "aborted"
        n = f["channels/x_p"].shape[0]
        assert n >= 1500 and f["channels/time"].shape[0] == n
        assert np.isfinite(f["channels/x_p"][:]).all()
        kinds = [k.decode() for k in f["events"]["kind"]]
        assert "abort" in kinds and "safe" in kinds


def test_killed_run_keeps_samples_and_recovers(tmp_path, capsys):
    out_path = tmp_path / "run.h5"
    proc = _spawn_record(out_path, tmp_path)
    _wait_for_samples(out_path, 3000)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    code, out, err = run_cli(capsys, "recover", out_path)
    assert code == 0, err
    with h5py.File(out_path, "r") as f:
        assert f["channels/x_p"].shape[0] >= 3000
        assert f.attrs["status"] == "aborted"


def test_record_runs_the_setups_profile_until_it_ends(tmp_path, capsys):
    setup = tmp_path / "profile.yaml"
    setup.write_text(CONFIG2.read_text() + "\nprofile:\n  - {step: ramp, to_c: 317, rate_c_per_min: 30}\n"
                     "  - {step: pluck}\n  - {step: wait, seconds: 2}\n")
    out = tmp_path / "p.h5"
    code, stdout, err = run_cli(capsys, "record", "--setup", setup, "--no-pace", "--output", out)
    assert code == 0 and stdout.strip() == str(out), err
    with h5py.File(out, "r") as f:
        kinds = [k.decode() for k in f["events"]["kind"]]
        assert kinds.count("step") == 3 and f.attrs["status"] == "complete"
        assert f["channels/time"][-1] == pytest.approx(4.0 + 0.3 + 2.0 + 1e-3, abs=0.01)  # ramp 4 s, pluck, wait 2 s
    code, stdout, err = run_cli(capsys, "record", "--setup", setup, "--no-pace", "--output", tmp_path / "q.h5",
                                "--duration", 1)
    assert code == 0
    with h5py.File(tmp_path / "q.h5", "r") as f:
        assert f.attrs["reason"] == "duration reached during profile step 1/3 ramp"
        assert f["channels/x_p"].shape == (1000,)


def test_a_bare_command_prints_the_usage_with_every_command(capsys):
    code, out, err = run_cli(capsys)
    assert code == 2 and out.startswith("usage: fpse-lab") and err == ""
    for command in ("record", "sweep", "identify", "summary", "stability", "tec", "recover", "schema"):
        assert f"    {command}" in out
    assert "a day in the lab" in out  # --help speaks to users: what to run, and the exit codes


def test_output_into_a_closed_pipe_is_no_traceback():
    proc = subprocess.Popen([sys.executable, "-m", "fpse_lab", "schema"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    proc.stdout.close()  # the reader is gone before anything is written (`fpse-lab ... | head`)
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 0 and "Traceback" not in err and "Error" not in err, err


def test_identify_loads_no_plotting_and_no_setup_schema():
    """`identify` without --plot starts without matplotlib, pydantic, YAML or scipy (half a
    second of the start-up of every call on a 2-core machine)."""
    code = ("import sys, io, contextlib\n"
            "from fpse_lab.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    assert main(['identify', {str(ROOT / 'tests' / 'data' / 'rigol_ds1054z.csv')!r}]) == 0\n"
            "print(sorted(m for m in ('matplotlib', 'pydantic', 'yaml', 'scipy') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
