import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import simrun  # noqa: E402
from simrun import killed_copy, write_run  # noqa: E402,F401  (write_run also for the tests)


@pytest.fixture
def finished_run(tmp_path) -> Path:
    """A complete 1 s run at 10 kHz with a pluck and a setpoint change."""
    return write_run(tmp_path / "run.h5", simrun.run_docs(1.0))


@pytest.fixture
def killed_run(tmp_path) -> Path:
    return killed_copy(tmp_path)
