"""Damaged run files: one line, never a traceback or a hang; recover never makes a file worse."""

import resource
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
import simrun
from simrun import killed_copy

from fpse_lab.cli import main
from fpse_lab.errors import UserError
from fpse_lab.runs.reader import open_run
from fpse_lab.runs.recover import open_readonly, read_superblock, recover_run
from fpse_lab.runs.writer import LIBVER


def bounded(fun, limit_s=20.0):
    """fun() in a thread; a failure (not a hung suite) if it has not returned after limit_s."""
    out = {}

    def target():
        try:
            out["value"] = fun()
        except Exception as exc:  # noqa: BLE001 - handed back to the test
            out["value"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(limit_s)
    assert not thread.is_alive(), f"no answer after {limit_s} s"
    return out["value"]


def one_line(capsys, *args) -> tuple[int, str]:
    code = bounded(lambda: main([str(a) for a in args]))
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) <= 1, err
    return code, err


def read_everything(path: Path):
    """Everything a reader of the run would touch; a UserError or the data."""
    with open_run(path) as run:
        out = {name: ch.read() for name, ch in run.channels.items()}
        out["_events"] = run.events
        out["_setup"] = run.setup_text
        for stream in run.streams.values():
            stream.read()
        run.analyses
        return out, run.problems


def x_p(path: Path) -> np.ndarray:
    with open_readonly(path, swmr=read_superblock(path).flags != 0) as f:
        return f["channels/x_p"][:]


def test_a_file_whose_end_was_never_written_is_salvaged_beside_it(killed_run):
    full = x_p(killed_run)
    cut = killed_run.read_bytes()[: int(killed_run.stat().st_size * 0.8)]
    killed_run.write_bytes(cut)
    with pytest.raises(UserError, match="truncated.*fpse-lab recover"):
        open_run(killed_run)
    report = recover_run(killed_run)
    assert killed_run.read_bytes() == cut  # the original is never touched
    assert report.output == killed_run.with_name("killed.recovered.h5") and report.lost
    assert "salvaged into" in str(report) and "left as it was" in str(report)
    (data, problems), salvaged = read_everything(report.output), x_p(report.output)
    assert 0 < salvaged.size <= full.size
    np.testing.assert_array_equal(salvaged, full[: salvaged.size])  # what is kept is exact, nothing invented
    with open_run(report.output) as run:
        assert run.status == "aborted" and "recovered from a damaged file" in run.attrs["reason"]
        assert run.attrs["recovered_from"] == str(killed_run)
        assert set(run.streams["channels"].lengths().values()) == {salvaged.size}
    again = recover_run(killed_run)  # a second salvage never overwrites the first
    assert again.output == killed_run.with_name("killed.recovered-1.h5")


def test_a_write_error_during_a_recording_leaves_samples_fpse_lab_reads_back(tmp_path, capsys):
    """A writer process under ``ulimit -f``: whatever it flushed before the limit is readable by
    fpse-lab afterwards: the writer ends the run itself before the limit ('failed'), and if a
    file's end was never written, ``recover`` salvages what it holds beside it."""
    path = tmp_path / "limited.h5"
    limit = 2_000_000
    proc = subprocess.run([sys.executable, str(Path(simrun.__file__)), str(path), "30"], capture_output=True,
                          timeout=60, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    assert proc.returncode != 0 and path.stat().st_size <= limit
    code, err = one_line(capsys, "recover", path)
    assert code == 0, err
    salvaged = path.with_name("limited.recovered.h5")
    readable = salvaged if salvaged.exists() else path
    n = x_p(readable).size
    assert n >= 4096  # the chunks flushed before the limit: at least 0.4 s of the 10 kHz run
    np.testing.assert_array_equal(x_p(readable), np.concatenate([simrun.blocks(i)[0]["data"]["x_p"] for i in range(n // 1000 + 1)])[:n])
    data, problems = read_everything(readable)
    assert data["x_p"].size == n and problems == []


def flip(path: Path, offset: int, bit: int = 0) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 1 << bit
    path.write_bytes(bytes(data))


def metadata_offsets(path: Path) -> np.ndarray:
    """Byte offsets of the file that are not raw sample data (object headers, B-trees, heaps)."""
    raw = np.zeros(path.stat().st_size, bool)
    with h5py.File(path, "r", swmr=read_superblock(path).flags != 0) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.chunks:
                for i in range(obj.id.get_num_chunks()):
                    c = obj.id.get_chunk_info(i)
                    raw[c.byte_offset:c.byte_offset + c.size] = True
        f.visititems(visit)
    return np.flatnonzero(~raw)


def test_damaged_metadata_is_one_line_and_recover_never_makes_it_worse(tmp_path, capsys):
    """Bit flips in the metadata of a killed (SWMR) run: no traceback, no hang (HDF5 retries a bad
    checksum for minutes in SWMR mode), and recover either salvages into a new file or refuses."""
    base = killed_copy(tmp_path)
    offsets = metadata_offsets(base)
    rng = np.random.default_rng(7)
    outcomes = set()
    for k, offset in enumerate(rng.choice(offsets[offsets > 64], 8, replace=False)):  # not the superblock
        path = tmp_path / f"flip{k}.h5"
        shutil.copyfile(base, path)
        flip(path, int(offset), k % 8)
        result = bounded(lambda: read_everything(path))
        outcomes.add(type(result).__name__)
        assert isinstance(result, (UserError, tuple)), repr(result)
        before = path.read_bytes()
        report = bounded(lambda: recover_run(path))
        if isinstance(report, UserError) or report.output is not None:
            assert path.read_bytes() == before, offset
        else:
            assert not isinstance(report, Exception), repr(report)
        code, err = one_line(capsys, "identify", "--no-store", path)
        assert code in (0, 2) and (code == 0 or err.startswith(f"error: {path}")), err
    assert "UserError" in outcomes  # some flips did hit something that matters


def test_a_running_file_with_contiguous_datasets_is_salvaged_not_crashed(tmp_path):
    path = tmp_path / "contiguous.h5"
    with h5py.File(path, "w", libver=LIBVER) as f:  # what another tool might write: no chunks, uneven lengths
        f.attrs.update(status="running", start_time="2024-05-01T12:00:00+00:00", setup_name="x")
        f["setup"] = "name: x\n"
        g = f.create_group("channels")
        g.attrs["sample_rate_hz"] = 1000.0
        g["time"] = np.arange(1000) / 1000
        g["x_p"] = np.sin(np.arange(1001) / 10)
        g["x_p"].attrs.update(units="m", sample_rate_hz=1000.0)
    before = path.read_bytes()
    report = recover_run(path)  # was: TypeError: Only chunked datasets can be resized
    assert path.read_bytes() == before and report.output is not None
    with open_run(report.output) as run:
        assert run.status == "aborted" and len(run.channels["x_p"]) == 1000
        np.testing.assert_array_equal(run.channels["x_p"].read(), np.sin(np.arange(1000) / 10))


def test_a_dataset_claiming_more_samples_than_the_file_holds_is_refused(tmp_path, capsys):
    path = tmp_path / "sparse.h5"
    with h5py.File(path, "w", libver=LIBVER) as f:  # 2**40 samples in a 6 kB file (issue 11: identify > 60 s)
        f.attrs.update(status="complete", start_time="2024-05-01T12:00:00+00:00", setup_name="x")
        f["setup"] = "name: x\n"
        g = f.create_group("channels")
        g.attrs["sample_rate_hz"] = 1000.0
        for name in ("time", "x_p"):
            ds = g.create_dataset(name, shape=(2**40,), maxshape=(None,), chunks=(65536,), dtype="f8")
            ds.attrs.update(units="m", sample_rate_hz=1000.0)
    result = bounded(lambda: open_run(path))
    assert isinstance(result, UserError) and "claims 1099511627776 samples but the file holds at most 0" in str(result)
    code, err = one_line(capsys, "identify", "--no-store", path)
    assert code == 2 and err.startswith(f"error: {path}: damaged run file")


def test_damaged_event_rows_are_kept_or_skipped_and_reported(finished_run, capsys):
    with h5py.File(finished_run, "r+", libver=LIBVER) as f:
        events = f["events"]
        n = events.shape[0]
        events.resize((n + 2,))
        events[n] = (0.0, b"", b"")  # an append interrupted between resize and assignment
        events[n + 1] = (0.9, b"safe", b"{not json")
    with open_run(finished_run) as run:
        assert [e.kind for e in run.events] == ["pluck", "setpoint", "safe"]
        assert run.events[-1].detail == {}
        assert len(run.problems) == 2 and "blank" in run.problems[0] and "not a JSON object" in run.problems[1]
    code, err = one_line(capsys, "identify", "--no-store", finished_run)  # was: JSONDecodeError traceback
    assert code == 0, err


def test_files_that_are_not_runs_are_one_line(tmp_path, capsys):
    folder = tmp_path / "folder.h5"
    folder.mkdir()
    layout = tmp_path / "layout.h5"
    with h5py.File(layout, "w", libver=LIBVER) as f:
        f.attrs["status"] = "complete"
        f["setup"] = "name: x\n"
        g = f.create_group("channels")
        g["time"] = np.zeros((10, 2))
        g["x_p"] = np.zeros((10, 2))
    for path, expected in [(folder, "holds no run file"), (layout, "not an fpse-lab run file layout")]:
        code, err = one_line(capsys, "identify", "--no-store", path)
        assert code == 2 and expected in err, err
        code, err = one_line(capsys, "recover", path)
        assert code == 2 and err.startswith("error: "), err
