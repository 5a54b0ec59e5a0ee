import json
import os

import h5py
import numpy as np
import pytest
import simrun
from simrun import write_run

from fpse_lab.errors import UserError
from fpse_lab.runs.reader import Event, open_run
from fpse_lab.runs.writer import DETAIL_BYTES, RunWriter, _os_message, chunk_length


def test_round_trip_through_documents(finished_run):
    with open_run(finished_run) as run:
        assert run.status == "complete"
        assert run.attrs["start_time"] == "2024-05-01T12:00:00.000000+00:00"
        assert run.attrs["end_time"] == "2024-05-01T12:00:02.000000+00:00"
        assert run.attrs["setup_name"] == "bench-rig"
        assert run.attrs["setup_path"] == "configs/bench-rig.yaml"
        assert run.attrs["software_version"] == "0.1.0"
        assert run.setup_text == simrun.SETUP_TEXT  # verbatim, UTF-8
        assert run.metadata == simrun.start_doc()["metadata"]
        assert set(run.streams) == {"channels", "tec", "sim"}
        x_p = run.channels["x_p"]
        assert (x_p.units, x_p.sample_rate_hz, x_p.t0_s, len(x_p)) == ("m", 10_000.0, 0.0, 10_000)
        expected = np.concatenate([simrun.blocks(i)[0]["data"]["x_p"] for i in range(10)])
        np.testing.assert_array_equal(x_p.read(), expected)
        np.testing.assert_array_equal(x_p.read(100, 200), expected[100:200])
        assert run.channels["probe_v"].units == "V"
        tec = run.streams["tec"]
        assert tec.sample_rate_hz is None and len(tec) == 10
        data = tec.read()
        assert data["output_on"].dtype == np.int8 and data["current_a"].dtype == np.float32
        np.testing.assert_allclose(data["time"], 0.1 * np.arange(10) + 0.01)
        assert json.loads(run.streams["sim"].attrs["parameters_json"])["k_n_per_m"] == 850.0


def test_layout_in_plain_h5py(finished_run):
    with h5py.File(finished_run, "r") as f:
        for name in ["channels/x_p", "channels/probe_v", "sim/x_p_true", "tec/temperature_c"]:
            ds = f[name]
            assert ds.maxshape == (None,) and ds.chunks is not None
            assert {"units", "sample_rate_hz"} <= set(ds.attrs)
            assert ds.dims[0][0] == f[name.split("/")[0] + "/time"]  # time axis as a dimension scale
        assert f["channels/time"].attrs["units"] == "s"
        assert np.isnan(f["tec/temperature_c"].attrs["sample_rate_hz"])  # irregular stream
        assert f["setup"][()].decode("utf-8") == simrun.SETUP_TEXT
        assert f["events"].dtype.names == ("time_s", "kind", "detail")


def test_chunk_lengths_are_about_a_second():
    assert chunk_length(10_000) == 16384
    assert chunk_length(1_000) == 1024
    assert chunk_length(100) == 1024
    assert chunk_length(None) == 512


def test_existing_path_is_refused(finished_run):
    before = finished_run.read_bytes()
    with pytest.raises(UserError, match="exists"):
        RunWriter(finished_run)
    assert finished_run.read_bytes() == before


def test_events_round_trip(tmp_path):
    docs = simrun.run_docs(0.3)[:-1] + [
        {"kind": "event", "time_s": 0.29, "event": "error", "detail": {"message": "TEC fault ✗", "code": np.int64(3)}},
        {"kind": "event", "time_s": 0.3, "event": "abort", "detail": {"log": "x" * (2 * DETAIL_BYTES)}},
        simrun.stop_doc("aborted", "operator pressed Ctrl-C"),
    ]
    with pytest.warns(UserWarning, match="truncated"):
        path = write_run(tmp_path / "run.h5", docs)
    with open_run(path) as run:
        events = run.events
    assert [e.kind for e in events] == ["pluck", "error", "abort"]
    assert events[0] == Event(0.25, "pluck", {"amplitude_m": 1e-3})
    assert events[1] == Event(0.29, "error", {"message": "TEC fault ✗", "code": 3})
    assert events[2].detail["truncated_json"].startswith('{"log": "xxx')


def test_aborted_stop_document_is_recorded_with_all_data(tmp_path):
    path = write_run(tmp_path / "run.h5", simrun.run_docs(0.5, status="aborted")[:-1] + [simrun.stop_doc("aborted", "SIGTERM")])
    with open_run(path) as run:
        assert (run.status, run.attrs["reason"]) == ("aborted", "SIGTERM")
        assert len(run.channels["x_p"]) == 5000


@pytest.mark.parametrize("exc, status", [(KeyboardInterrupt, "aborted"), (RuntimeError, "failed")])
def test_leaving_without_stop_document_never_says_complete(tmp_path, exc, status):
    path = tmp_path / "run.h5"
    with pytest.raises(exc):
        with RunWriter(path) as writer:
            for doc in simrun.run_docs(0.3)[:-1]:
                writer(doc)
            raise exc("interrupted")
    with open_run(path) as run:
        assert run.status == status
        assert len(run.channels["x_p"]) == 3000  # buffered blocks were flushed, not lost


def test_bad_documents_are_rejected(tmp_path):
    with RunWriter(tmp_path / "run.h5") as writer:
        writer(simrun.start_doc())
        writer(simrun.descriptor_doc())
        block = simrun.blocks(0)[0]
        with pytest.raises(ValueError, match="fields"):
            writer({**block, "data": {"x_p": block["data"]["x_p"]}})
        with pytest.raises(ValueError, match="shape"):
            writer({**block, "data": {**block["data"], "x_p": block["data"]["x_p"][:-1]}})
        with pytest.raises(ValueError, match="undeclared"):
            writer({**block, "stream": "nope"})
        with pytest.raises(ValueError, match="status"):
            writer(simrun.stop_doc("done"))
        writer(simrun.stop_doc("complete"))
        with pytest.raises(ValueError, match="already ended"):
            writer(block)


def test_flushes_on_the_clock_and_on_every_event(tmp_path):
    now = [0.0]
    writer = RunWriter(tmp_path / "run.h5", flush_interval_s=0.5, clock=lambda: now[0])
    writer(simrun.start_doc())
    writer(simrun.descriptor_doc())
    on_disk = writer._file["channels/x_p"]
    for i in range(3):
        for doc in simrun.blocks(i):
            writer(doc)
    assert on_disk.shape == (0,)  # buffered: the clock has not moved
    now[0] = 0.5
    writer(simrun.blocks(3)[0])
    assert on_disk.shape == (4000,)
    writer(simrun.blocks(4)[0])
    assert on_disk.shape == (4000,)  # the clock restarted at that flush: buffered again
    writer({"kind": "event", "time_s": 0.45, "event": "pluck", "detail": {}})
    assert on_disk.shape == (5000,) and writer._file["events"].shape == (1,)
    writer(simrun.stop_doc())
    assert writer.status == "complete"


def test_events_are_a_plain_table_on_a_netcdf_dimension(finished_run):
    with h5py.File(finished_run, "r") as f:
        events = f["events"]
        assert not h5py.h5ds.is_scale(events.id) and "CLASS" not in events.attrs
        assert events.dims[0][0].name == "/event" and h5py.h5ds.is_scale(f["event"].id)
        assert all(isinstance(value, str) for value in f.attrs.values() if not isinstance(value, (int, np.integer)))


def test_a_signal_during_a_flush_arrives_after_it(tmp_path):
    """SIGINT is held back while the writer appends: never a blank row, the interrupt comes after."""
    import signal

    writer = RunWriter(tmp_path / "run.h5")
    for doc in simrun.run_docs(0.3)[:-1]:
        writer(doc)
    real_append = __import__("fpse_lab.runs.writer", fromlist=["append"]).append
    calls = []

    def append_then_signal(ds, values, length=None):
        n = ds.shape[0] if length is None else length
        ds.resize((n + len(values),))
        if not calls:
            # between the resize and the assignment; raised in this thread (os.kill of the process
            # may land in another thread, its handler then runs a few bytecodes later: once in CI
            # after the hold had ended, a KeyboardInterrupt out of place and "DID NOT RAISE" here)
            signal.raise_signal(signal.SIGINT)
        calls.append(ds.name)
        ds[n:] = values
        return n + len(values)

    import fpse_lab.runs.writer as writer_module
    writer_module.append = append_then_signal
    try:
        with pytest.raises(KeyboardInterrupt):
            writer({"kind": "event", "time_s": 0.3, "event": "note", "detail": {"text": "x"}})
    finally:
        writer_module.append = real_append
    writer(simrun.stop_doc("aborted", "Ctrl-C"))
    with open_run(writer.path) as run:
        assert [e.kind for e in run.events] == ["pluck", "note"] and len(run.channels["x_p"]) == 3000


def test_disk_nearly_full_stops_the_run_before_the_end_cannot_be_written(tmp_path, monkeypatch):
    from fpse_lab.runs import space
    from fpse_lab.runs.writer import RunFileFull

    free = [float("inf")]
    monkeypatch.setattr(space, "free_disk_bytes", lambda folder: free[0])
    writer = RunWriter(tmp_path / "run.h5", flush_interval_s=0.0)
    docs = simrun.run_docs(3.0)[:-1]
    with pytest.raises(RunFileFull, match="free space on the disk"):
        for i, doc in enumerate(docs):
            if i == 20:
                free[0] = space.DISK_MARGIN_BYTES + space.RESERVE_BYTES + 600_000  # someone filled the disk
            writer(doc)
    n_written = writer._file["channels/x_p"].shape[0]
    writer({"kind": "event", "time_s": 1.0, "event": "error", "detail": {"reason": "disk full"}})  # the end still fits
    writer(simrun.stop_doc("failed", "disk full"))
    assert writer.finished and writer.dropped_samples == 0
    with open_run(writer.path) as run:
        assert run.status == "failed" and [e.kind for e in run.events][-1] == "error"
        assert len(run.channels["x_p"]) == n_written >= 1000


def test_a_deleted_run_file_is_written_back_when_the_run_ends(tmp_path):
    from fpse_lab.runs.writer import RunFileError

    path = tmp_path / "run.h5"
    writer = RunWriter(path, flush_interval_s=0.0)
    docs = simrun.run_docs(0.5)
    for doc in docs[:6]:
        writer(doc)
    path.unlink()  # a clean-up script, a slip of the hand
    with pytest.raises(RunFileError, match="deleted while recording"):
        for doc in docs[6:12]:
            writer(doc)
    writer({"kind": "event", "time_s": 0.3, "event": "error", "detail": {"reason": "deleted"}})
    writer(simrun.stop_doc("failed", "the run file was deleted"))
    assert writer.finished and writer.path == path
    with open_run(path) as run:
        assert run.status == "failed" and len(run.channels["x_p"]) >= 2000 and run.events[-1].kind == "error"


def test_a_write_error_closes_the_file_without_another_write(tmp_path, monkeypatch):
    from fpse_lab.runs.writer import RunFileError

    writer = RunWriter(tmp_path / "run.h5", flush_interval_s=0.0)
    for doc in simrun.run_docs(0.5)[:8]:
        writer(doc)
    monkeypatch.setattr(h5py.File, "flush", lambda self: (_ for _ in ()).throw(
        OSError("Unable to flush file (file write failed: errno = 5, error message = 'Input/output error')")))
    with pytest.raises(RunFileError, match="Input/output error"):
        writer(simrun.blocks(4)[0])
    writer(simrun.stop_doc("failed", "I/O error"))  # ignored: the file takes no more writes
    assert not writer.finished and "fpse-lab recover" in writer.problem


@pytest.mark.parametrize("exc", [
    OSError(27, "Unable to extend file properly, errno = 27, error message = 'file too large' (file write failed: "
                "time = Tue Dec 15 12:31:33 2026\n, filename = 'r8.h5', file descriptor = 3, errno = 27, "
                "error message = 'File too large', buf = 0x55a738ede1a9, total write size = 2143)"),
    RuntimeError("Unable to synchronously flush file (file write failed: time = Tue Dec 15 12:29:37 2026\n, "
                 "filename = 'j2200.h5', file descriptor = 3, errno = 27, error message = 'File too large', buf = 0x1)"),
])
def test_a_write_error_is_named_in_the_systems_words_however_hdf5_words_it(exc):
    """HDF5 words one full-file failure in several ways (texts seen under ``ulimit -f``; the first
    one's lower-case 'file too large' made the run's message differ from run to run)."""
    assert _os_message(exc) == os.strerror(27)
