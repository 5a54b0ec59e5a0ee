import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import simrun  # noqa: E402
from simrun import killed_copy  # noqa: E402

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


@pytest.fixture
def killed_run(tmp_path) -> Path:
    return killed_copy(tmp_path)
