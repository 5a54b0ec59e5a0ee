import os
import shutil
import subprocess
from datetime import datetime, timedelta

import h5py
import pytest
from simrun import set_superblock_flags

from fpse_lab.errors import UserError
from fpse_lab.runs.recover import clear_consistency_flags, lookup3, read_superblock, recover_run
from fpse_lab.runs.writer import LIBVER


def test_lookup3_matches_published_values():
    # Bob Jenkins' lookup3.c driver5(): hashlittle("Four score and seven years ago", 30, 0 / 1)
    assert lookup3(b"Four score and seven years ago") == 0x17770551
    assert lookup3(b"Four score and seven years ago", 1) == 0xCD628161
    assert lookup3(b"") == 0xDEADBEEF


def kill(path, extra_samples=0, writer_pid=None):
    """Turn a finished run into what a SIGKILLed writer leaves: 'running', SWMR flags set."""
    if writer_pid is None:  # the fixture's writer was this (live) process: use a dead one
        dead = subprocess.Popen(["true"])
        dead.wait()
        writer_pid = dead.pid
    with h5py.File(path, "r+", libver=LIBVER) as f:
        f.attrs["status"] = "running"
        f.attrs["writer_pid"] = writer_pid
        for name in ("end_time", "reason"):
            del f.attrs[name]
        x_p = f["channels/x_p"]
        x_p.resize((x_p.shape[0] + extra_samples,))  # killed between resizing x_p and time
    set_superblock_flags(path, 0b101)


def test_recover_killed_run(finished_run):
    kill(finished_run, extra_samples=1000)
    with pytest.raises(OSError):
        h5py.File(finished_run, "r")
    report = recover_run(finished_run)
    assert (report.status_before, report.status_after) == ("running", "aborted")
    assert any("truncated /channels/x_p from 11000 to 10000" in a for a in report.actions), report.actions
    assert "cleared superblock" in str(report)
    with h5py.File(finished_run, "r") as f:
        assert f.attrs["status"] == "aborted" and "recovered" in f.attrs["reason"]
        assert f["channels/x_p"].shape == f["channels/time"].shape == (10_000,)
        start = datetime.fromisoformat(f.attrs["start_time"])
        assert datetime.fromisoformat(f.attrs["end_time"]) == start + timedelta(seconds=0.9999)


@pytest.mark.skipif(shutil.which("h5clear") is None, reason="h5clear (hdf5-tools) not installed")
def test_clearing_flags_is_byte_identical_to_h5clear(finished_run, tmp_path):
    kill(finished_run)
    theirs = tmp_path / "h5clear.h5"
    shutil.copyfile(finished_run, theirs)
    subprocess.run(["h5clear", "-s", str(theirs)], check=True, capture_output=True)
    clear_consistency_flags(finished_run, read_superblock(finished_run))
    assert finished_run.read_bytes() == theirs.read_bytes()


def test_recover_on_a_complete_file_is_a_no_op(finished_run):
    before = finished_run.read_bytes()
    report = recover_run(finished_run)
    assert not report.changed and report.status_after == "complete"
    assert "nothing to recover" in str(report)
    assert finished_run.read_bytes() == before


def test_recover_refuses_bad_files(tmp_path, finished_run):
    junk = tmp_path / "notes.h5"
    junk.write_text("not hdf5")
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(finished_run.read_bytes()[:50_000])
    for path, message in [(tmp_path / "missing.h5", "no such"), (junk, "not an HDF5"), (truncated, "truncated")]:
        with pytest.raises(UserError, match=message) as info:
            recover_run(path)
        assert str(path) in str(info.value)


def test_recover_refuses_a_file_still_being_written_or_open(finished_run):
    kill(finished_run, writer_pid=os.getpid())  # this process is alive: a live SWMR writer
    with pytest.raises(UserError, match="still being written by process"):
        recover_run(finished_run)
    set_superblock_flags(finished_run, 0)
    with h5py.File(finished_run, "r"):  # another program has it open
        with pytest.raises(UserError, match="open in another process"):
            recover_run(finished_run)
    assert recover_run(finished_run).status_after == "aborted"
