"""`fpse-lab record` when things go wrong: file-size limits, write errors, a heater that stays on,
bursts of Ctrl-C and SIGTERM, bad arguments. Nothing lost, nothing hangs, the heater never left on."""

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from tec_faults import ignore_output_off  # tests/ is on sys.path (pytest's rootdir conftest)

from test_cli import _wait_for_samples  # noqa: E402  (tests/ is on the path: pytest's rootdir import)

from fpse_lab.acquire import session as session_module
from fpse_lab.cli import main
from fpse_lab.runs.reader import open_run

ROOT = Path(__file__).parents[1]
CONFIG2 = ROOT / "configs" / "config2.yaml"
RECORD = [sys.executable, "-m", "fpse_lab", "record", "--setup", str(CONFIG2)]


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if not line.startswith(("recording", "fpse-lab: signal"))]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def limited(nbytes):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))


def check_failed_but_readable(path, err):
    """A run that ended 'failed': heater off and shown off, samples readable with fpse-lab's reader."""
    with open_run(path) as run:
        assert run.status == "failed" and not run.live
        kinds = [e.kind for e in run.events]
        assert kinds[-2:] == ["error", "safe"] and run.events[-1].detail["tec_output_off"] is True
        n = len(run.streams["channels"])
        tec = run.streams["tec"].read()
        assert tec["output_on"][-1] == 0
        x = run.streams["channels"].read()
        assert np.all(np.diff(x["time"]) > 0) and np.isfinite(x["x_p"]).all()
        return n, run.attrs["reason"]


WRITE_ERROR = """
import sys
import fpse_lab.runs.space as space
space.room_bytes = lambda folder, size: (float("inf"), "no check")  # let the write hit the limit for real
from fpse_lab.cli import main
sys.exit(main(sys.argv[1:]))
"""
LIMITS_KIB = (400, 900, 2000)


@pytest.fixture(scope="module")
def limited_runs(tmp_path_factory):
    """Recordings under file-size limits, run side by side: name -> (path, completed process)."""
    folder = tmp_path_factory.mktemp("limits")
    jobs = {f"limit{kib}": (RECORD, kib, "600") for kib in LIMITS_KIB}
    jobs["tiny"] = (RECORD, 100, "5")
    jobs["efbig"] = ([sys.executable, "-c", WRITE_ERROR, "record", "--setup", str(CONFIG2)], 1500, "600")
    procs = {}
    for name, (cmd, kib, duration) in jobs.items():
        out = folder / f"{name}.h5"
        procs[name] = out, subprocess.Popen(cmd + ["--duration", duration, "--no-pace", "--output", str(out)],
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                            preexec_fn=limited(kib * 1024))
    done = {}
    for name, (out, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        done[name] = out, subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    return done


@pytest.mark.parametrize("kib", LIMITS_KIB)
def test_file_size_limit_ends_the_run_failed_with_its_samples(limited_runs, kib):
    out, proc = limited_runs[f"limit{kib}"]
    assert proc.returncode == 1, proc.stderr  # never 139 (the segfault), never 0
    line = error_line(proc.stderr)
    assert "file-size limit (ulimit -f)" in line and str(out) in line
    n, reason = check_failed_but_readable(out, proc.stderr)
    assert out.stat().st_size <= kib * 1024 and "file-size limit" in reason
    if kib >= 900:
        assert n >= (kib - 600) * 4  # at least a quarter of what the room beyond the reserve could hold (8 B x 7)


def test_a_file_size_limit_too_small_for_any_run_is_refused_before_the_heater_goes_on(limited_runs):
    out, proc = limited_runs["tiny"]
    assert proc.returncode == 2 and "needs at least" in error_line(proc.stderr) and not out.exists()


def test_a_real_write_error_is_a_failed_run_not_a_crash(limited_runs):
    out, proc = limited_runs["efbig"]
    assert proc.returncode == 1, proc.stderr[-2000:]  # not 139
    line = error_line(proc.stderr)
    assert "File too large" in line and "fpse-lab recover" in line
    with h5py.File(out, "r", swmr=True) as f:  # what reached the disk (recover: engineer "robust")
        assert f["channels/x_p"].shape[0] > 1000


def test_a_heater_that_stays_on_fails_the_run_with_exit_1(tmp_path, capsys, monkeypatch):
    real = session_module.build_rig

    def stuck(setup, *args, **kwargs):
        rig = real(setup, *args, **kwargs)
        ignore_output_off(rig.sim_tec)
        return rig

    monkeypatch.setattr(session_module, "build_rig", stuck)
    monkeypatch.setattr("fpse_lab.acquire.safety.time.sleep", lambda s: None)
    out = tmp_path / "stuck.h5"
    code, stdout, err = run_cli(capsys, "record", "--setup", CONFIG2, "--duration", 0.5, "--no-pace", "--output", out)
    assert code == 1 and stdout.strip() == str(out)
    assert "THE HEATER MAY STILL BE ON" in error_line(err)
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "failed"


BURSTS = {
    "double Ctrl-C, --no-pace": ((signal.SIGINT, signal.SIGINT), ["--no-pace"]),  # the signals land where it writes
    "Ctrl-C, SIGTERM, Ctrl-C": ((signal.SIGINT, signal.SIGTERM, signal.SIGINT), []),
    "triple SIGTERM, --no-pace": ((signal.SIGTERM, signal.SIGTERM, signal.SIGTERM), ["--no-pace"]),
}


@pytest.fixture(scope="module")
def burst_runs(tmp_path_factory):
    """Recordings interrupted by bursts of signals 3 ms apart, run side by side."""
    folder = tmp_path_factory.mktemp("bursts")
    procs = {}
    for i, (name, (burst, extra)) in enumerate(BURSTS.items()):
        out = folder / f"burst{i}.h5"
        procs[name] = out, burst, subprocess.Popen(RECORD + ["--duration", "3600", "--output", str(out), *extra],
                                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    done = {}
    for name, (out, burst, proc) in procs.items():
        _wait_for_samples(out, 300)
        for sig in burst:
            proc.send_signal(sig)
            time.sleep(0.003)
    for name, (out, burst, proc) in procs.items():
        stdout, stderr = proc.communicate(timeout=60)
        done[name] = out, subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    return done


@pytest.mark.parametrize("name", BURSTS)
def test_signal_bursts_are_acknowledged_not_obeyed(burst_runs, name):
    out, proc = burst_runs[name]
    assert proc.returncode == 130 and proc.stdout.strip() == str(out)
    assert "error: run aborted" in error_line(proc.stderr)
    with open_run(out) as run:
        kinds = [e.kind for e in run.events]  # every row parses
        assert run.status == "aborted" and "abort" in kinds and kinds[-1] == "safe"
        assert run.events[-1].detail["tec_output_off"] is True
        assert run.attrs["reason"].startswith("interrupted by the user")
        assert all(e.kind for e in run.events)  # no blank row
        n = len(run.streams["channels"])
        assert n >= 300 and run.streams["channels"].read()["time"][-1] == pytest.approx((n - 1) / 1000)


@pytest.mark.parametrize("args, message", [
    (["--duration", "inf"], "not finite"),
    (["--duration", "1e308"], "too long"),
    (["--duration", "1e-6"], "no sample"),
    (["--output", "run.txt"], "must end in .h5"),
])
def test_bad_values_are_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "record", "--setup", CONFIG2, "--no-pace", *args)
    assert code == 2 and message in error_line(err)
    assert list(tmp_path.iterdir()) == []


def test_infinite_duration_in_the_setup_file_is_refused(tmp_path, capsys):
    bad = tmp_path / "inf.yaml"
    bad.write_text(CONFIG2.read_text().replace("duration_s: 20.0", "duration_s: .inf"))
    code, _, err = run_cli(capsys, "record", "--setup", bad, "--no-pace", "--output", tmp_path / "r.h5")
    assert code == 2 and "inf" in error_line(err).lower() and not (tmp_path / "r.h5").exists()


def test_default_output_where_data_cannot_be_made(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").write_text("not a folder")
    code, _, err = run_cli(capsys, "record", "--setup", CONFIG2, "--no-pace", "--duration", 1)
    assert code == 2 and "data" in error_line(err)
    (tmp_path / "data").unlink()
    (tmp_path / "data").mkdir()
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # as a read-only folder is to a non-root user
    code, _, err = run_cli(capsys, "record", "--setup", CONFIG2, "--no-pace", "--duration", 1)
    assert code == 2 and "permission denied" in error_line(err) and list((tmp_path / "data").iterdir()) == []


def test_record_says_where_the_run_goes_at_the_start_and_reports_progress(tmp_path, capsys):
    out = tmp_path / "r.h5"
    code, stdout, err = run_cli(capsys, "record", "--setup", CONFIG2, "--duration", 3, "--no-pace", "--output", out,
                                "--seed", 11)
    lines = err.strip().splitlines()
    assert code == 0 and stdout.strip() == str(out) and lines[0] == f"recording to {out}"
    assert lines[1].startswith("recording: elapsed 0:00:00, 0:00:03 left, ")  # --no-pace reports progress too
    assert lines[-1].startswith("recording: elapsed 0:00:03, 0:00:00 left, 3000 samples, hot end 31")
    with h5py.File(out, "r") as f:
        assert json.loads(f.attrs["metadata_json"])["seed"] == 11
        assert "CLASS" not in f["events"].attrs  # a plain table, not a dimension scale
        text = {k: v for k, v in f.attrs.items() if not isinstance(v, (int, np.integer))}
        assert text and all(isinstance(v, str) for v in text.values())  # strings read back as str, never bytes
        assert f.attrs["probe_out_of_range_samples"] == 0 and f.attrs["probe_rail_samples"] == 0


def test_sweep_command_records_one_run(tmp_path, capsys):
    out = tmp_path / "sweep.h5"
    code, stdout, err = run_cli(capsys, "sweep", "--setup", CONFIG2, "--temperatures", "316:317:2", "--plucks", 1,
                                "--settle-for", 1, "--no-pace", "--output", out)
    assert code == 0 and stdout.strip() == str(out), err
    with open_run(out) as run:
        points = [e.detail for e in run.events if e.kind == "sweep_point"]
        assert [p["setpoint_c"] for p in points] == [316.0, 317.0]
        assert [e.kind for e in run.events].count("decay_end") == 2
    code, _, err = run_cli(capsys, "sweep", "--setup", CONFIG2, "--temperatures", "300:400:3", "--no-pace")
    assert code == 2 and "--temperatures: 350 C is outside [0, 345] C" in error_line(err)


@pytest.mark.parametrize("args, message", [
    (["--amplitude", "inf"], "--amplitude: Input should be a finite number"),
    (["--rate", "inf"], "--rate: Input should be a finite number"),
    (["--amplitude", "0.01"], "--amplitude: a pluck of 0.01 m takes the target to a gap of -0.004 m, off the far side"),
    (["--amplitude", "5"], "--amplitude: Input should be less than or equal to 1"),
])
def test_bad_sweep_values_are_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch, args, message):
    """The sweep's step is checked as a setup's sweep step is (limits, finite values, the plucks on
    the probe's chart), each problem named by its flag, before a file exists."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "sweep", "--setup", CONFIG2, "--temperatures", "315,300", "--no-pace", *args)
    assert code == 2 and message in error_line(err)
    assert list(tmp_path.iterdir()) == []
