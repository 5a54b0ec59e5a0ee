"""Runs for the application tests: a short config2 recording and a synthetic temperature sweep."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[2]
CONFIG2 = ROOT / "configs" / "config2.yaml"

# The sweep's truth: zeta falls linearly with the hot end and would reach zero at ONSET_C.
FN_HZ, FS_HZ, ONSET_C, SLOPE = 5.6, 500.0, 357.0, -7e-4  # zeta(T) = SLOPE * (T - ONSET_C)
STEPS_C = (100.0, 170.0, 240.0, 310.0)
PLUCKS, DECAY_S, SETTLE_S = 2, 1.2, 0.8


@pytest.fixture
def cli(capsys):
    """``cli("identify", path, ...)`` -> (exit code, stdout, stderr) of the command line."""
    from fpse_lab.cli import main

    def run(*args):
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def true_zeta(t_c: float) -> float:
    return SLOPE * (t_c - ONSET_C)


@pytest.fixture(scope="session")
def config2_run(tmp_path_factory):
    """4 s of config2 on the simulated rig (one pluck at 1 s), as `fpse-lab record` writes it."""
    from fpse_lab.acquire.session import record_run
    from fpse_lab.setupfile import load_setup

    setup, text = load_setup(CONFIG2)
    path = tmp_path_factory.mktemp("config2") / "config2.h5"
    assert record_run(setup, text, str(CONFIG2), path, 4.0, pace=False)[0] == "complete"
    return path


def write_sweep(path: Path, events: bool = True, seed: int = 7) -> Path:
    """A sweep run file as the acquisition writes one: at each temperature step the TEC settles
    (a ``sweep_point`` event when stable), then PLUCKS free decays of a 5.6 Hz piston whose zeta
    is ``true_zeta(T)``; the last decay of a step rings on through the next step's settling, as a
    piston does, and the hot end moves to the next step only at the end of the settling (the
    ramp starts once the decay has rung out). The TEC stream polls the hot end at 2 Hz with
    0.05 °C noise."""
    from fpse_lab.runs.writer import RunWriter

    rng = np.random.default_rng(seed)
    wn = 2 * math.pi * FN_HZ
    x_parts, t_parts, docs_events, changes = [], [], [], []  # changes: when the hot end reaches each step
    t_now, ringing = 0.0, None  # ringing: (release time, zeta) of the decay still under way

    def free(tt, release, zeta):
        s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
        u = tt - release
        return 2e-3 * np.exp(-s * u) * (np.cos(wd * u) + s / wd * np.sin(wd * u))

    for i, temp in enumerate(STEPS_C):
        n = int(SETTLE_S * FS_HZ)
        tt = t_now + np.arange(n) / FS_HZ
        t_parts.append(tt)
        x_parts.append(free(tt, *ringing) if ringing else np.zeros(n))
        changes.append(t_now + SETTLE_S - 0.05 if i else -math.inf)  # after the last decay rang out
        if events:
            docs_events.append({"kind": "event", "time_s": t_now + SETTLE_S - 0.05, "event": "sweep_point",
                                "detail": {"index": i, "setpoint_c": temp, "plucks": PLUCKS}})
        t_now += SETTLE_S
        for _ in range(PLUCKS):
            n = int(DECAY_S * FS_HZ)
            tt = t_now + np.arange(n) / FS_HZ
            ringing = (t_now, true_zeta(temp))
            t_parts.append(tt)
            x_parts.append(free(tt, *ringing))
            docs_events.append({"kind": "event", "time_s": t_now, "event": "pluck", "detail": {"amplitude_m": 2e-3}})
            t_now += DECAY_S
    tec_t = 0.25 + np.arange(int(t_now * 2)) / 2
    tec_v = np.array(STEPS_C)[np.searchsorted(changes, tec_t) - 1] + 0.05 * rng.standard_normal(tec_t.size)
    t = np.concatenate(t_parts)
    x = np.concatenate(x_parts) + 5e-6 * rng.standard_normal(t.size)
    setup_text = CONFIG2.read_text()
    with RunWriter(path) as w:
        w({"kind": "start", "time": "2026-01-01T00:00:00+00:00", "setup_name": "config2", "setup_text": setup_text,
           "setup_path": str(CONFIG2), "software_version": "test", "metadata": {}})
        f64 = "float64"
        w({"kind": "descriptor", "streams": {
            "channels": {"sample_rate_hz": FS_HZ, "attrs": {},
                         "fields": {"x_p": {"units": "m", "dtype": f64, "description": "piston"}}},
            "tec": {"sample_rate_hz": None, "attrs": {},
                    "fields": {"temperature_c": {"units": "degC", "dtype": f64, "description": "hot end"}}}}})
        w({"kind": "block", "stream": "channels", "time": t, "data": {"x_p": x}})
        w({"kind": "block", "stream": "tec", "time": tec_t, "data": {"temperature_c": tec_v}})
        for e in docs_events:
            w(e)
        w({"kind": "stop", "time": "2026-01-01T00:01:00+00:00", "status": "complete", "reason": ""})
    return path


@pytest.fixture(scope="session")
def sweep_run(tmp_path_factory):
    return write_sweep(tmp_path_factory.mktemp("sweep") / "sweep.h5")


@pytest.fixture(scope="session")
def sweep_result(sweep_run):
    import fpse_lab as fl

    return fl.identify(sweep_run)
