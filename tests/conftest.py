"""Two tiers of tests (PyMeasure style): everything runs without hardware; tests marked
``hardware`` talk to a real instrument and run only when pytest is given its address:

    python -m pytest --tec-resource ASRL/dev/ttyUSB0::INSTR --tec-dialect arroyo
    python -m pytest --daq-channel Dev1/ai0
"""

import pytest


def pytest_addoption(parser):
    group = parser.getgroup("fpse-lab hardware")
    group.addoption("--tec-resource", default=None, help="VISA resource of a real TEC controller")
    group.addoption("--tec-dialect", default="arroyo", choices=["arroyo", "ilx", "thorlabs"])
    group.addoption("--tec-baud", type=int, default=None, help="serial baud rate (default: the dialect's)")
    group.addoption("--daq-channel", default=None, help="NI-DAQmx channel with a Philtec probe on it")


def pytest_configure(config):
    config.addinivalue_line("markers", "hardware: needs a real instrument (given by --tec-resource / --daq-channel)")



# mypy over the public API takes several seconds: it starts in a second process as soon as the
# tests are collected (the other core works while the suite runs) and the test collects it.
_MYPY: dict = {}


def pytest_collection_finish(session):
    if any(item.name == "test_the_public_api_type_checks" for item in session.items):
        import subprocess
        import sys
        import tempfile
        from pathlib import Path

        root = Path(__file__).parents[1]
        cache = tempfile.mkdtemp(prefix="fpse-lab-mypy-")
        _MYPY["proc"] = subprocess.Popen([sys.executable, "-m", "mypy", "--cache-dir", cache], cwd=root,
                                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture
def mypy_run():
    def collect():
        proc = _MYPY["proc"]
        out, _ = proc.communicate(timeout=300)
        return out, proc.returncode
    return collect
