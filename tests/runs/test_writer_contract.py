"""RunWriter's contract, read back with plain h5py: every attribute and dataset of the layout,
how a run ends (each way, with its reason), when it flushes, a disk that fills up (the end of
the run always fits, and the run is not stopped much earlier than it must be), write errors
in words, a file moved or deleted while recording, no descriptor left open (issue 11)."""

import json
import math
import os
import socket
import warnings
from datetime import datetime, timedelta, timezone

import h5py
import numpy as np
import pytest
import simrun

from fpse_lab.errors import UserError
from fpse_lab.runs import space
from fpse_lab.runs.writer import (
    DETAIL_BYTES, EVENT_CHUNK, EVENT_DTYPE, KIND_BYTES, MAX_FLUSH_BYTES, MIN_FLUSH_BYTES, RunFileError, RunFileFull,
    RunWriter, chunk_length,
)


@pytest.fixture
def unlimited(monkeypatch):
    """No file-size limit and an endless disk, whatever the machine running the tests has."""
    monkeypatch.setattr(space, "file_size_limit", lambda: math.inf)
    monkeypatch.setattr(space, "free_disk_bytes", lambda folder: math.inf)


def started(path, **kw):
    writer = RunWriter(path, **kw)
    writer(simrun.start_doc())
    writer(simrun.descriptor_doc())
    return writer


def events_of(f):
    return [(float(t), k.decode(), json.loads(d)) for t, k, d in f["events"][()]]


def open_fds():
    return set(os.listdir("/proc/self/fd"))


# -- the layout ----------------------------------------------------------------------------

def test_the_layout_attribute_by_attribute(tmp_path):
    path = tmp_path / "run.h5"
    fds = open_fds()
    writer = started(path)
    live = writer._file.attrs  # what a live reader sees during the run
    assert live["status"] == "running" and writer.status == "running"
    assert (live["writer_host"], live["writer_pid"]) == (socket.gethostname(), os.getpid())
    for i in range(3):
        for doc in simrun.blocks(i):
            writer(doc)
    writer({"kind": "stop", "time": "2024-05-01T12:00:01+00:00", "status": "complete",
            "attrs": {"tec_verified_off": True, "summary": {"decays": 2, "zeta": [0.2, math.nan]}}})
    assert writer.finished and writer.problem is None and writer.path == path
    assert open_fds() == fds  # nothing left open
    with h5py.File(path, "r") as f:
        assert (f.attrs["status"], f.attrs["reason"]) == ("complete", "")
        assert f.attrs["tec_verified_off"] == np.True_
        assert json.loads(f.attrs["summary"]) == {"decays": 2, "zeta": [0.2, None]}
        assert "dropped_samples" not in f.attrs
        assert f["setup"][()].decode() == simrun.SETUP_TEXT
        for name, spec in simrun.descriptor_doc()["streams"].items():
            group, rate = f[name], spec["sample_rate_hz"]
            time_ds = group["time"]
            assert (time_ds.dtype, time_ds.chunks, time_ds.maxshape) == (np.float64, (chunk_length(rate),), (None,))
            assert (time_ds.attrs["units"], time_ds.attrs["description"]) == ("s", "seconds since the run's start_time")
            assert h5py.h5ds.get_scale_name(time_ds.id) == b"time"
            assert "t0_s" not in time_ds.attrs  # t0_s belongs to the fields, not to their time axis
            assert (group.attrs["sample_rate_hz"] == rate) if rate else math.isnan(group.attrs["sample_rate_hz"])
            for key, value in spec["attrs"].items():
                assert group.attrs[key] == value
            for field, fspec in spec["fields"].items():
                ds = group[field]
                assert (ds.dtype, ds.chunks) == (np.dtype(fspec["dtype"]), (chunk_length(rate),))
                assert (ds.attrs["units"], ds.attrs["description"]) == (fspec["units"], fspec["description"])
                assert ds.attrs["t0_s"] == time_ds[0]
        event = f["event"]
        assert (event.shape, event.maxshape, event.chunks, event.dtype) == ((0,), (None,), (EVENT_CHUNK,), np.float32)


def test_a_stream_declared_without_attrs_or_descriptions_and_a_start_without_metadata(tmp_path):
    path = tmp_path / "run.h5"
    with RunWriter(path) as writer:
        writer({k: v for k, v in simrun.start_doc().items() if k != "metadata"})
        writer({"kind": "descriptor", "streams": {"probe": {"sample_rate_hz": 2e6,
                                                           "fields": {"v": {"units": "V", "dtype": "float32"}}}}})
        writer({"kind": "block", "stream": "probe", "time": [0.0, 5e-7], "data": {"v": [1.0, 2.0]}})
        writer({"kind": "event", "time_s": 0.0, "event": "note"})
    with h5py.File(path, "r") as f:
        assert json.loads(f.attrs["metadata_json"]) == {}
        assert f["probe/v"].attrs["description"] == "" and f["probe/v"].chunks == (65536,)
        assert events_of(f) == [(0.0, "note", {})]
        assert (f.attrs["status"], f.attrs["reason"]) == ("aborted", "writer closed without a stop document")
        end = datetime.fromisoformat(f.attrs["end_time"])
        assert end.utcoffset() == timedelta(0) and abs(datetime.now(timezone.utc) - end) < timedelta(minutes=5)
    assert chunk_length(1e6) == chunk_length(2e6) == 65536  # a power of two, at most 64 Ki


def test_event_kinds_and_details_are_cut_to_their_fields_whole_characters_only(tmp_path):
    kind = "état_" * 10  # 60 bytes of UTF-8: byte 31 falls inside an "é"
    whole_chars = "x" + kind  # here byte 31 ends a character
    fits = "x" * (DETAIL_BYTES - 1 - len('{"t": ""}'))  # JSON of exactly DETAIL_BYTES - 1 bytes
    docs = simrun.run_docs(0.1)[:-1] + [
        {"kind": "event", "time_s": 0.1, "event": kind, "detail": {"t": fits}},
        {"kind": "event", "time_s": 0.1, "event": whole_chars},
        {"kind": "event", "time_s": 0.1, "event": "long", "detail": {"t": fits + "x"}},  # one byte too many
        {"kind": "event", "time_s": 0.1, "event": "huge", "detail": {"log": "x" * (2 * DETAIL_BYTES)}},
    ]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simrun.write_run(tmp_path / "run.h5", docs)
    assert [str(w.message) for w in caught] == [
        f"event 'long': detail longer than {DETAIL_BYTES - 1} bytes, truncated",
        f"event 'huge': detail longer than {DETAIL_BYTES - 1} bytes, truncated"]
    with h5py.File(tmp_path / "run.h5", "r") as f:
        (_, k, whole), (_, k2, _), (_, _, long), (_, _, huge) = events_of(f)
    assert k == "état_" * 5 and k2 == "x" + "état_" * 5  # 30 and 31 bytes: whole characters that fit
    assert whole == {"t": fits}
    assert set(long) == {"truncated_json"} and long["truncated_json"].startswith('{"t": "xxx')
    kept = huge["truncated_json"]
    assert kept.startswith('{"log": "xxx') and len(kept) > 0.75 * (DETAIL_BYTES - 1)  # most of what fits


def test_metadata_details_and_end_attributes_of_any_kind_round_trip_as_strict_json(tmp_path):
    from dataclasses import dataclass
    from pathlib import Path

    @dataclass(frozen=True)
    class Fit:
        zeta: float
        modes: tuple

    value = {"array": np.array([[1.0, np.nan], [np.inf, 2.5]]), "path": Path("/data/run.h5"),
             "fit": Fit(np.float64(0.21), (np.int64(1), 2)), "flag": np.bool_(True)}
    plain = {"array": [[1.0, None], [None, 2.5]], "path": "/data/run.h5", "fit": {"zeta": 0.21, "modes": [1, 2]},
             "flag": True}
    docs = [{**simrun.start_doc(), "metadata": value}, simrun.descriptor_doc(),
            {"kind": "event", "time_s": 0.0, "event": "fit", "detail": value},
            {**simrun.stop_doc(), "attrs": {"result": value}}]
    simrun.write_run(tmp_path / "run.h5", docs)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert json.loads(f.attrs["metadata_json"]) == plain
        assert events_of(f) == [(0.0, "fit", plain)]
        assert json.loads(f.attrs["result"]) == plain


# -- how a run ends ------------------------------------------------------------------------

@pytest.mark.parametrize("how, status, reason", [
    ("exit", "aborted", "writer closed without a stop document"),
    ("close", "aborted", "writer closed without a stop document"),
    (KeyboardInterrupt, "aborted", "interrupted (KeyboardInterrupt)"),
    (RuntimeError, "failed", "RuntimeError: the DAQ went away"),
])
def test_every_way_out_records_its_reason(tmp_path, how, status, reason):
    path = tmp_path / "run.h5"
    fds = open_fds()
    try:
        with RunWriter(path) as writer:
            for doc in simrun.run_docs(0.2)[:-1]:
                writer(doc)
            if how == "close":
                writer.close()
                writer.close()  # once ended, a second close changes nothing
                writer.flush()
            elif how != "exit":
                raise how("the DAQ went away")
    except (KeyboardInterrupt, RuntimeError):
        pass
    assert writer.finished and writer.status == status and open_fds() == fds
    with h5py.File(path, "r") as f:
        assert (f.attrs["status"], f.attrs["reason"]) == (status, reason)
        assert f["channels/x_p"].shape == (2000,)


def test_a_stop_document_is_final(tmp_path):
    writer = started(tmp_path / "run.h5")
    writer(simrun.stop_doc("complete", "done"))
    writer.close()
    writer.flush()
    with pytest.raises(ValueError) as err:
        writer({"kind": "event", "time_s": 1.0, "event": "late"})
    assert str(err.value) == f"{tmp_path / 'run.h5'}: run already ended; got a 'event' document"
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert (f.attrs["status"], f.attrs["reason"]) == ("complete", "done")


def test_discard_deletes_only_a_file_nothing_was_recorded_to(tmp_path):
    with RunWriter(tmp_path / "empty.h5") as empty:
        empty.discard()
    assert not (tmp_path / "empty.h5").exists()
    gone = RunWriter(tmp_path / "gone.h5")
    (tmp_path / "gone.h5").unlink()  # already removed by someone: nothing to complain about
    gone.discard()
    kept = started(tmp_path / "kept.h5")
    kept.discard()
    with h5py.File(tmp_path / "kept.h5", "r") as f:
        assert f.attrs["status"] == "aborted"


@pytest.mark.parametrize("docs, message", [
    ([{"kind": "bogus"}], "unknown document kind 'bogus'"),
    ([{"kind": "descriptor", "streams": {}}], "descriptor document before the start document"),
    ([{"kind": "event", "time_s": 0, "event": "x"}], "event document before the start document"),
    ([simrun.start_doc(), simrun.start_doc()], "second start document"),
    ([simrun.start_doc(), simrun.descriptor_doc(), simrun.descriptor_doc()],
     "second descriptor document; all streams must be declared in one"),
    ([simrun.start_doc(), {"kind": "descriptor", "streams": {"s": {"fields": {"time": {"dtype": "float64"}}}}}],
     "stream 's': bad field 'time' (dtype 'float64')"),
    ([simrun.start_doc(), {"kind": "descriptor", "streams": {"s": {"fields": {"v": {"dtype": "complex64"}}}}}],
     "stream 's': bad field 'v' (dtype 'complex64')"),
])
def test_documents_out_of_order_or_malformed_are_refused_in_words(tmp_path, docs, message):
    with RunWriter(tmp_path / "run.h5") as writer:
        for doc in docs[:-1]:
            writer(doc)
        with pytest.raises(ValueError) as err:
            writer(docs[-1])
    assert str(err.value) == message


def test_a_run_file_that_cannot_be_started_says_why(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("not a folder")
    inside = tmp_path / "file" / "run.h5"
    with pytest.raises(UserError, match=rf"^{inside}: cannot create run file \(.*Not a directory"):
        RunWriter(inside)
    monkeypatch.setattr(space, "check_room_to_start", lambda path: (_ for _ in ()).throw(OSError("the disk is full")))
    with pytest.raises(UserError) as err:
        RunWriter(tmp_path / "run.h5")
    assert str(err.value) == f"{tmp_path / 'run.h5'}: cannot start a run file: the disk is full"


def test_a_live_readers_lock_does_not_keep_the_run_from_ending(tmp_path):
    import fcntl

    writer = started(tmp_path / "run.h5")
    fd = os.open(tmp_path / "run.h5", os.O_RDONLY)  # a viewer holding the file, as HDF5 readers lock it
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)
        writer(simrun.stop_doc())
    finally:
        os.close(fd)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f.attrs["status"] == "complete"


# -- when it flushes -----------------------------------------------------------------------

def test_the_disk_is_half_a_second_of_clock_behind_by_default(tmp_path, unlimited):
    now = [0.0]
    writer = started(tmp_path / "run.h5", clock=lambda: now[0])
    lengths = []
    for i in range(10):
        now[0] = 0.1 * (i + 1)
        for doc in simrun.blocks(i):
            writer(doc)
        lengths.append(writer._file["channels/x_p"].shape[0])
    assert lengths == [0, 0, 0, 0, 5000, 5000, 5000, 5000, 5000, 10000]
    writer(simrun.stop_doc())


def test_without_a_clock_the_writer_flushes_every_max_flush_bytes(tmp_path, unlimited):
    writer = RunWriter(tmp_path / "run.h5", clock=lambda: 0.0)  # unpaced: the clock never moves
    writer(simrun.start_doc())
    writer({"kind": "descriptor", "streams": {"s": {"sample_rate_hz": 1e4, "fields": {
        "v": {"units": "V", "dtype": "float64"}}}}})
    n = 4096  # float64 v and time: 64 KiB a block, 128 blocks make MAX_FLUSH_BYTES exactly
    per_block = 2 * 8 * n
    assert MAX_FLUSH_BYTES % per_block == 0
    on_disk = []
    for i in range(MAX_FLUSH_BYTES // per_block + 1):
        t = (i * n + np.arange(n)) / 1e4
        writer({"kind": "block", "stream": "s", "time": t, "data": {"v": t}})
        on_disk.append(writer._file["s/v"].shape[0])
    assert on_disk[-3:] == [0, MAX_FLUSH_BYTES // 16, MAX_FLUSH_BYTES // 16]
    writer(simrun.stop_doc())


# -- a disk that fills up ------------------------------------------------------------------

def chunk_bytes(path):
    """One chunk of every dataset of the file: what a flush may allocate beyond its samples."""
    with h5py.File(path, "r") as f:
        sizes = [EVENT_CHUNK * EVENT_DTYPE.itemsize]
        f.visititems(lambda name, ds: sizes.append(ds.chunks[0] * ds.dtype.itemsize)
                     if isinstance(ds, h5py.Dataset) and ds.chunks and name not in ("events", "event") else None)
    return sum(sizes)


@pytest.mark.parametrize("capacity_kib", [1500, 4000, 9000])
def test_a_file_size_limit_stops_the_run_while_its_end_fits_and_not_much_earlier(tmp_path, monkeypatch, capacity_kib):
    capacity = capacity_kib * space.KIB
    monkeypatch.setattr(space, "file_size_limit", lambda: float(capacity))  # ulimit -f
    monkeypatch.setattr(space, "free_disk_bytes", lambda folder: math.inf)
    path = tmp_path / "run.h5"
    now = [0.0]
    writer = started(path, clock=lambda: now[0])
    with pytest.raises(RunFileFull) as err:
        for i in range(10_000):
            now[0] = 0.1 * (i + 1)
            for doc in simrun.blocks(i):
                writer(doc)
    assert str(err.value) == (f"{path}: recording stopped before the run file reaches the file-size limit "
                              f"(ulimit -f) of {capacity_kib} KiB")
    assert writer.problem == str(err.value) and writer.dropped_samples == 0
    written = writer._file["channels/x_p"].shape[0]
    writer({"kind": "event", "time_s": now[0], "event": "error", "detail": {"reason": str(err.value)}})
    writer(simrun.stop_doc("failed", "file-size limit"))
    size = path.stat().st_size
    assert writer.finished and size <= capacity  # the end of the run fitted
    unused = capacity - size  # the reserve for the end, the metadata slack, a chunk of each dataset, one small flush
    assert unused <= space.RESERVE_BYTES + space.METADATA_SLACK_BYTES + chunk_bytes(path) + 2 * MIN_FLUSH_BYTES
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "failed" and f["channels/x_p"].shape == (written,)
        assert events_of(f)[-1][1] == "error"


def test_a_disk_filled_by_someone_else_drops_what_cannot_be_written_and_says_so(tmp_path, monkeypatch):
    free = [math.inf]
    monkeypatch.setattr(space, "file_size_limit", lambda: math.inf)
    monkeypatch.setattr(space, "free_disk_bytes", lambda folder: free[0])
    path = tmp_path / "run.h5"
    now = [0.0]
    writer = started(path, clock=lambda: now[0])
    for i in range(5):
        now[0] = 0.1 * (i + 1)
        for doc in simrun.blocks(i):
            writer(doc)  # flushed at 0.5 s: 5000 samples on disk
    for i in range(5, 9):
        for doc in simrun.blocks(i):
            writer(doc)  # buffered
    free[0] = space.DISK_MARGIN_BYTES + space.RESERVE_BYTES + 10 * space.KIB  # less than the next flush may need
    now[0] = 1.0
    with pytest.raises(RunFileFull) as err:
        writer(simrun.blocks(9)[0])
    # everything buffered since the flush at 0.5 s (during block 4's channels): block 4's sim and TEC
    # rows, blocks 5 to 8 (1000 channels + 1000 sim samples + 1 TEC row each), block 9's channels
    dropped = 1001 + 4 * 2001 + 1000
    assert writer.dropped_samples == dropped
    assert str(err.value).endswith(f"kept free); the last {dropped} samples could not be written")
    writer({"kind": "event", "time_s": 1.0, "event": "error", "detail": {}})  # the end still fits
    writer(simrun.stop_doc("failed", "disk full"))
    with h5py.File(path, "r") as f:
        assert f.attrs["dropped_samples"] == dropped and f["channels/x_p"].shape == (5000,)
        assert f.attrs["status"] == "failed" and events_of(f)[-1][1] == "error"


# -- write errors, a moved or deleted file -------------------------------------------------

@pytest.mark.parametrize("error, words", [
    (OSError("Unable to flush file (file write failed: errno = 5, error message = 'Input/output error')"),
     "Input/output error"),
    (OSError("Disk quota exceeded\nHDF5-DIAG: error detected in ..."), "Disk quota exceeded"),
    (OSError("x" * 300), "x" * 200),
    (OSError(), "OSError"),
])
def test_a_write_error_is_told_in_the_systems_words_and_nothing_more_is_written(tmp_path, monkeypatch, error, words):
    path = tmp_path / "run.h5"
    fds = open_fds()
    with RunWriter(path, flush_interval_s=0.0) as writer:
        for doc in simrun.run_docs(0.5)[:8]:
            writer(doc)
        monkeypatch.setattr(h5py.File, "flush", lambda self: (_ for _ in ()).throw(error))
        with pytest.raises(RunFileError) as err:
            writer(simrun.blocks(4)[0])
        monkeypatch.undo()
        writer(simrun.stop_doc("failed", "I/O error"))  # ignored: the file takes no more writes
    assert str(err.value) == f"{path}: cannot write the run file ({words})"
    assert writer.problem == (f"{path}: cannot write the run file ({words}); what reached the disk is read by "
                              f"`fpse-lab recover {path}`")
    assert not writer.finished and open_fds() == fds


def test_an_error_recording_the_end_is_a_run_file_error(tmp_path, monkeypatch):
    import fpse_lab.runs.writer as module

    writer = started(tmp_path / "run.h5")
    real = module.h5py.File

    def refuse_reopen(path, mode="r", **kw):
        if mode == "r+":
            raise OSError("Unable to open file (file locking disabled on this file system)")
        return real(path, mode, **kw)

    monkeypatch.setattr(module.h5py, "File", refuse_reopen)
    with pytest.raises(RunFileError) as err:
        writer(simrun.stop_doc())
    assert str(err.value) == writer.problem == (f"{tmp_path / 'run.h5'}: cannot record the end of the run "
                                                f"(Unable to open file (file locking disabled on this file system))")
    assert not writer.finished


def test_a_file_that_cannot_be_closed_is_a_run_file_error_in_the_systems_words(tmp_path, monkeypatch):
    writer = started(tmp_path / "run.h5")
    error = OSError("Unable to close file (file write failed: errno = 28, error message = 'No space left on device')")
    monkeypatch.setattr(h5py.File, "close", lambda self: (_ for _ in ()).throw(error))
    with pytest.raises(RunFileError) as err:
        writer(simrun.stop_doc())
    assert str(err.value) == (f"{tmp_path / 'run.h5'}: cannot write the run file (No space left on device); what "
                              f"reached the disk is read by `fpse-lab recover {tmp_path / 'run.h5'}`")
    assert not writer.finished


def test_a_run_file_moved_while_recording_is_finished_where_it_went(tmp_path):
    writer = started(tmp_path / "run.h5", flush_interval_s=0.0)
    (tmp_path / "run.h5").rename(tmp_path / "moved.h5")
    for doc in simrun.blocks(0):
        writer(doc)
    writer(simrun.stop_doc())
    assert writer.path == tmp_path / "moved.h5" and not (tmp_path / "run.h5").exists()
    with h5py.File(tmp_path / "moved.h5", "r") as f:
        assert f.attrs["status"] == "complete" and f["channels/x_p"].shape == (1000,)


def test_a_deleted_run_file_whose_name_was_taken_is_written_back_beside_it(tmp_path):
    path = tmp_path / "run.h5"
    writer = started(path, flush_interval_s=0.0)
    path.unlink()
    path.write_bytes(b"someone else's file")
    with pytest.raises(RunFileError, match="deleted while recording"):
        for doc in simrun.blocks(0):
            writer(doc)
    writer(simrun.stop_doc("failed", "deleted"))
    assert writer.path == tmp_path / "run-rescued.h5" and path.read_bytes() == b"someone else's file"
    with h5py.File(writer.path, "r") as f:
        assert f.attrs["status"] == "failed"
