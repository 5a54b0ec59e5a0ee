import os
import subprocess

import h5py
import numpy as np
import pytest
import simrun
from simrun import set_superblock_flags

from fpse_lab.errors import UserError
from fpse_lab.runs.reader import open_run, write_analysis


def test_unreadable_files_are_user_errors_naming_the_path(tmp_path, finished_run):
    junk = tmp_path / "notes.h5"
    junk.write_text("not hdf5")
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(finished_run.read_bytes()[:50_000])
    other = tmp_path / "other.h5"
    with h5py.File(other, "w", libver="v110") as f:
        f["x"] = np.arange(3)
    cases = [(tmp_path / "missing.h5", "no such"), (junk, "not an fpse-lab"), (truncated, "truncated"), (other, "not an fpse-lab")]
    for path, message in cases:
        with pytest.raises(UserError, match=message) as info:
            open_run(path)
        assert str(path) in str(info.value)


def test_run_killed_outside_swmr_mode_is_read_from_a_recovered_copy(finished_run):
    set_superblock_flags(finished_run, 0b001)  # e.g. killed while recording how the run ended
    before = finished_run.read_bytes()
    with open_run(finished_run) as run:
        assert run.recovered_copy and not run.live
        assert len(run.channels["x_p"]) == 10_000
        copy = run._file.filename
    assert not os.path.exists(copy)  # the temporary copy is gone after close
    assert finished_run.read_bytes() == before  # the user's file is untouched


def raw_data(path):
    """Every stored sample and event as bytes, with where its chunks sit in the file."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("analysis"):
                chunks = [obj.id.get_chunk_info(i) for i in range(obj.id.get_num_chunks())] if obj.chunks else []
                out[name] = (np.asarray(obj[()]).tobytes(), [(c.byte_offset, c.size) for c in chunks], dict(obj.attrs))
        f.visititems(visit)
    return out


def test_write_analysis_leaves_raw_data_byte_identical(finished_run):
    before = raw_data(finished_run)
    name = write_analysis(finished_run, {"k_n_per_m": 851.2, "k_stderr": np.float64(0.4), "n": np.int64(3)}, "0.2.0")
    second = write_analysis(finished_run, {"zeta": 0.01}, "0.2.0")
    assert name.startswith("/analysis/") and second != name
    assert repr(raw_data(finished_run)) == repr(before)
    with open_run(finished_run) as run:
        assert run.status == "complete"
        first, last = run.analyses
        assert first.result == {"k_n_per_m": 851.2, "k_stderr": 0.4, "n": 3}
        assert (first.software_version, last.result) == ("0.2.0", {"zeta": 0.01})
        assert first.time <= last.time and first.time.endswith("+00:00")
        np.testing.assert_array_equal(run.channels["x_p"].read(0, 3), simrun.blocks(0)[0]["data"]["x_p"][:3])


def test_write_analysis_refuses_a_running_run(finished_run):
    with h5py.File(finished_run, "r+", libver=("v110", "v110")) as f:
        f.attrs["status"] = "running"  # written by this (live) process
    with pytest.raises(UserError, match=r"still running.*identify --no-store"):
        write_analysis(finished_run, {"k": 1.0}, "0.2.0")
    dead = subprocess.Popen(["true"])
    dead.wait()
    with h5py.File(finished_run, "r+", libver=("v110", "v110")) as f:
        f.attrs["writer_pid"] = dead.pid
    set_superblock_flags(finished_run, 0b101)  # the writer was killed
    with pytest.raises(UserError, match=r"writer died.*fpse-lab recover"):
        write_analysis(finished_run, {"k": 1.0}, "0.2.0")
