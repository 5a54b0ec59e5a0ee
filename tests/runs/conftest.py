import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import simrun  # noqa: E402

from fpse_lab.runs.writer import RunWriter  # noqa: E402


def write_run(path: Path, docs: list[dict]) -> Path:
    with RunWriter(path) as writer:
        for doc in docs:
            writer(doc)
    return path


@pytest.fixture
def finished_run(tmp_path) -> Path:
    """A complete 1 s run at 10 kHz with a pluck and a setpoint change."""
    return write_run(tmp_path / "run.h5", simrun.run_docs(1.0))


def set_superblock_flags(path: Path, flags: int) -> None:
    """Make a closed file look as if its writer died with these file-consistency flags set."""
    import struct

    from fpse_lab.runs.recover import lookup3, read_superblock

    sb = read_superblock(path)
    body = bytearray(sb.raw[:-4])
    body[11] = flags
    with open(path, "r+b") as fh:
        fh.seek(sb.offset)
        fh.write(bytes(body) + struct.pack("<I", lookup3(bytes(body))))


def killed_copy(src_dir: Path, seconds: float = 0.5, rate_hz: float = 2000.0) -> Path:
    """The file a writer killed mid-run leaves: status 'running', SWMR flags set, samples flushed.

    Copied from a live RunWriter's file after a flush (one after every block, as a 0.1 s block,
    0.5 s flush interval run would leave), so it is exactly what SIGKILL would leave.
    """
    import shutil
    import subprocess
    from unittest import mock

    gone = subprocess.Popen(["true"])
    gone.wait()  # the pid of a process that has exited: the "killed" writer
    live, dead = src_dir / "live.h5", src_dir / "killed.h5"
    with RunWriter(live) as writer:
        docs = simrun.run_docs(seconds, rate_hz)[:-1]  # no stop document
        with mock.patch("fpse_lab.runs.writer.os.getpid", return_value=gone.pid):
            writer(docs[0])
        for doc in docs[1:]:
            writer(doc)
            writer.flush()  # as often as a real run's flush interval
        shutil.copyfile(live, dead)
    live.unlink()
    return dead


@pytest.fixture
def killed_run(tmp_path) -> Path:
    return killed_copy(tmp_path)
