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

