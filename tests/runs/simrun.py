"""Documents of a small simulated run, as the acquisition loop would emit them.

Run as a script it plays a writer process: ``python simrun.py PATH [SECONDS]`` writes blocks
paced to real time until SECONDS (default: forever); SIGTERM ends the run as 'aborted' the
way the acquisition loop does (KeyboardInterrupt -> stop document with status 'aborted').
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from fpse_lab.runs.writer import RunWriter

RATE_HZ = 10_000.0
BLOCK_S = 0.1
SETUP_TEXT = "name: bench-rig\n# probe calibration: Philtec D63, µm side\nsample_rate_hz: 10000\n"


def start_doc() -> dict:
    return {
        "kind": "start",
        "time": "2024-05-01T12:00:00.000000+00:00",
        "setup_name": "bench-rig",
        "setup_text": SETUP_TEXT,
        "setup_path": "configs/bench-rig.yaml",
        "software_version": "0.1.0",
        "metadata": {"operator": "test", "piston_mass_kg": 0.0123, "tags": ["sim", "decay"]},
    }


def descriptor_doc(rate_hz: float = RATE_HZ) -> dict:
    f64 = "float64"
    return {
        "kind": "descriptor",
        "streams": {
            "channels": {
                "sample_rate_hz": rate_hz,
                "fields": {
                    "x_p": {"units": "m", "dtype": f64, "description": "piston displacement"},
                    "probe_v": {"units": "V", "dtype": f64, "description": "Philtec probe output"},
                },
                "attrs": {"probe": "Philtec D63"},
            },
            "tec": {
                "sample_rate_hz": None,
                "fields": {
                    "temperature_c": {"units": "degC", "dtype": f64, "description": "hot end"},
                    "setpoint_c": {"units": "degC", "dtype": f64, "description": "TEC setpoint"},
                    "current_a": {"units": "A", "dtype": "float32", "description": "TEC current"},
                    "output_on": {"units": "1", "dtype": "int8", "description": "TEC output state"},
                },
                "attrs": {},
            },
            "sim": {
                "sample_rate_hz": rate_hz,
                "fields": {
                    "x_p_true": {"units": "m", "dtype": f64, "description": "true piston displacement"},
                    "x_d_true": {"units": "m", "dtype": f64, "description": "true displacer displacement"},
                },
                "attrs": {"parameters_json": json.dumps({"m_p_kg": 0.0123, "k_n_per_m": 850.0})},
            },
        },
    }


def blocks(i: int, rate_hz: float = RATE_HZ) -> list[dict]:
    """The block documents of the i-th BLOCK_S interval: channels, sim and one TEC poll."""
    n = int(round(rate_hz * BLOCK_S))
    t = (i * n + np.arange(n)) / rate_hz
    x = 1e-3 * np.exp(-t / 5) * np.sin(2 * np.pi * 20 * t)
    return [
        {"kind": "block", "stream": "channels", "time": t, "data": {"x_p": x, "probe_v": 2.5 + 1000 * x}},
        {"kind": "block", "stream": "sim", "time": t, "data": {"x_p_true": x, "x_d_true": 0.5 * x}},
        {
            "kind": "block",
            "stream": "tec",
            "time": t[:1] + 0.01,
            "data": {
                "temperature_c": np.array([40 + 0.1 * i]),
                "setpoint_c": np.array([45.0]),
                "current_a": np.array([1.5]),
                "output_on": np.array([1]),
            },
        },
    ]


def stop_doc(status: str = "complete", reason: str = "") -> dict:
    return {"kind": "stop", "time": "2024-05-01T12:00:02.000000+00:00", "status": status, "reason": reason}


def run_docs(seconds: float = 1.0, rate_hz: float = RATE_HZ, status: str = "complete") -> list[dict]:
    """A whole run: start, descriptor, blocks with a pluck and a setpoint change, stop."""
    docs = [start_doc(), descriptor_doc(rate_hz)]
    for i in range(int(round(seconds / BLOCK_S))):
        docs += blocks(i, rate_hz)
        if i == 2:
            docs.append({"kind": "event", "time_s": 0.25, "event": "pluck", "detail": {"amplitude_m": 1e-3}})
        if i == 5:
            docs.append({"kind": "event", "time_s": 0.55, "event": "setpoint", "detail": {"from_c": 40, "to_c": 45}})
    return docs + [stop_doc(status)]


def killed_copy(src_dir, seconds: float = 0.5, rate_hz: float = 2000.0) -> Path:
    """The file a writer killed mid-run leaves: status 'running', SWMR flags set, samples flushed.

    Copied from a live RunWriter's file after a flush (one after every block, as a 0.1 s block,
    0.5 s flush interval run would leave), so it is exactly what SIGKILL would leave.
    """
    import shutil
    import subprocess
    from unittest import mock

    from fpse_lab.runs.writer import RunWriter

    gone = subprocess.Popen(["true"])
    gone.wait()  # the pid of a process that has exited: the "killed" writer
    live, dead = Path(src_dir) / "live.h5", Path(src_dir) / "killed.h5"
    with RunWriter(live) as writer:
        docs = run_docs(seconds, rate_hz)[:-1]  # no stop document
        with mock.patch("fpse_lab.runs.writer.os.getpid", return_value=gone.pid):
            writer(docs[0])
        for doc in docs[1:]:
            writer(doc)
            writer.flush()  # as often as a real run's flush interval
        shutil.copyfile(live, dead)
    live.unlink()
    return dead


def main(path: str, seconds: float) -> None:

    def on_sigterm(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_sigterm)
    with RunWriter(path) as writer:
        writer(start_doc())
        writer(descriptor_doc())
        print("started", flush=True)
        t_start, i = time.monotonic(), 0
        try:
            while i * BLOCK_S < seconds:
                time.sleep(max(0.0, t_start + (i + 1) * BLOCK_S - time.monotonic()))  # wait for the block
                for doc in blocks(i):
                    writer(doc)
                i += 1
        except KeyboardInterrupt:
            writer({"kind": "event", "time_s": i * BLOCK_S, "event": "abort", "detail": {"signal": "SIGTERM"}})
            writer(stop_doc("aborted", "SIGTERM"))
            return
        writer(stop_doc("complete"))


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]) if len(sys.argv) > 2 else float("inf"))


def write_run(path: Path, docs: list[dict]) -> Path:
    with RunWriter(path) as writer:
        for doc in docs:
            writer(doc)
    return path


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
