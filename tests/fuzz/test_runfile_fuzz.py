"""Damaged run files: truncation at any offset, bit flips, zeroed ranges, missing parts, killed writers.

Each example ends in a ``UserError`` / one-line ``error:`` of the command line, or a valid result:
the reader reads what is there; ``identify`` answers or refuses in one line; ``recover`` refuses,
finishes a whole file in place, or salvages into a new file without touching the original, and
what it salvages from a merely truncated file is exactly the original's samples (nothing invented).
"""

import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import simrun
from fuzzing import examples, one_line_error, time_bound
from hypothesis import event, given
from hypothesis import strategies as st

from fpse_lab.cli import main
from fpse_lab.errors import UserError
from fpse_lab.runs.reader import open_run
from fpse_lab.runs.recover import open_readonly, read_superblock, recover_run
from fpse_lab.runs.writer import LIBVER, STOP_STATUSES, RunWriter


def _finished(folder: Path) -> Path:
    path = folder / "finished.h5"
    with RunWriter(path) as writer:
        for doc in simrun.run_docs(0.5, 2000.0):
            writer(doc)
    return path


BASES = {}


@pytest.fixture(scope="module", autouse=True)
def bases():
    folder = Path(tempfile.mkdtemp(prefix="fpse-fuzz-"))
    BASES["finished"] = _finished(folder)
    BASES["killed"] = simrun.killed_copy(folder)
    for name, path in list(BASES.items()):
        with open_readonly(path, swmr=read_superblock(path).flags != 0) as f:
            BASES[name + ":x_p"] = f["channels/x_p"][:]
            raw = np.zeros(path.stat().st_size, bool)
            for ds in (f[g][n] for g in ("channels", "sim", "tec") for n in f[g]):
                for i in range(ds.id.get_num_chunks()):
                    c = ds.id.get_chunk_info(i)
                    raw[c.byte_offset:c.byte_offset + c.size] = True
            BASES[name + ":metadata"] = np.flatnonzero(~raw)
    yield
    shutil.rmtree(folder, ignore_errors=True)


OBJECTS = ["setup", "events", "channels", "channels/time", "channels/x_p", "sim", "tec/temperature_c"]
ATTRS = ["status", "start_time", "metadata_json", "channels/x_p:sample_rate_hz", "channels:sample_rate_hz"]

damage = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip-metadata"), st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 7)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 7)),
    st.tuples(st.just("zero"), st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 4096)),
    st.tuples(st.just("delete"), st.sampled_from(OBJECTS)),
    st.tuples(st.just("delete-attr"), st.sampled_from(ATTRS)),
    st.tuples(st.just("attr"), st.sampled_from(ATTRS), st.sampled_from([np.nan, -1.0, 1e300, "x", b"\xff\xfe", 0])),
)


def damaged_copy(base: str, ops, folder: Path) -> tuple[Path, bool]:
    """The base file with ``ops`` applied; True if the only damage is truncation."""
    path = folder / f"{base}.h5"
    shutil.copyfile(BASES[base], path)
    only_truncated = True
    for op in ops:
        kind = op[0]
        only_truncated &= kind == "truncate"
        if kind in ("delete", "delete-attr", "attr"):  # edits through HDF5: only on a file that opens for writing
            try:
                with h5py.File(path, "r+", libver=LIBVER) as f:
                    if kind == "delete":
                        del f[op[1]]
                    else:
                        obj, _, name = op[1].rpartition(":") if ":" in op[1] else ("", "", op[1])
                        target = f[obj] if obj else f
                        if kind == "delete-attr":
                            del target.attrs[name]
                        else:
                            target.attrs[name] = op[2]
            except (OSError, KeyError, ValueError, TypeError, RuntimeError):
                pass  # HDF5 could not make that edit in a file already damaged
            continue
        data = bytearray(path.read_bytes())
        if not data:
            continue
        if kind == "truncate":
            data = data[: int(op[1] * len(data))]
        elif kind == "flip-metadata":
            meta = BASES[base + ":metadata"]
            i = int(meta[int(op[1] * len(meta))])
            if i < len(data):
                data[i] ^= 1 << op[2]
        elif kind == "flip":
            data[int(op[1] * len(data))] ^= 1 << op[2]
        else:
            start = int(op[1] * len(data))
            data[start:start + op[2]] = bytes(len(data[start:start + op[2]]))
        path.write_bytes(bytes(data))
    return path, only_truncated


def read_everything(path: Path) -> None:
    with open_run(path) as run:
        for ch in run.channels.values():
            values = ch.read()
            assert values.shape == (len(ch),)
        for stream in run.streams.values():
            block = stream.read()
            assert {len(v) for v in block.values()} <= {len(stream)}
        run.events, run.setup_text, run.analyses, run.metadata, run.status


@examples(30)
@given(st.sampled_from(["finished", "killed"]), st.lists(damage, min_size=1, max_size=3))
def test_a_damaged_run_is_read_or_refused_in_one_line(capsys, base, ops):
    folder = Path(tempfile.mkdtemp(prefix="fpse-fuzz-case-"))
    try:
        path, only_truncated = damaged_copy(base, ops, folder)
        with time_bound():
            try:
                read_everything(path)
                event("read")
            except UserError as exc:
                one_line_error(str(exc), str(path))
                event("refused by the reader")
            code = main(["identify", "--no-store", str(path)])
            err = capsys.readouterr().err.strip()
            assert code in (0, 2) and "Traceback" not in err, err
            if code == 2:
                one_line_error(err, f"error: {path}")

            before = path.read_bytes()
            try:
                report = recover_run(path)
            except UserError as exc:
                one_line_error(str(exc), str(path))
                assert path.read_bytes() == before  # refused: untouched
                event("recover refused")
                return
            if report.output is not None:
                event("recover salvaged")
                assert path.read_bytes() == before  # salvaged: the original untouched
                read_everything(report.output)
                if only_truncated:
                    with h5py.File(report.output, "r") as f:
                        kept = f["channels/x_p"][:] if "channels/x_p" in f else np.array([])
                    full = BASES[base + ":x_p"]
                    np.testing.assert_array_equal(kept, full[: kept.size])  # nothing invented
            else:
                event("recover finished in place" if report.changed else "recover: nothing to do")
                with h5py.File(path, "r") as f:  # a plain HDF5 reader opens the result
                    assert f.attrs["status"] in STOP_STATUSES
                read_everything(path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
