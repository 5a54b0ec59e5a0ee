"""RunWriter (what `fpse-lab record` and `fl.Lab` write through) against the best plain h5py.

Writes the same data (default 60 s at 10 kHz: time + 2 float64 channels, in 0.1 s blocks)
through ``RunWriter`` and through plain h5py as a competent user would write a crash-safe file
(SWMR, v110 format, the same chunked datasets, blocks buffered in memory and appended with one
resize per dataset at each flush, fields before time so a live reader never sees times without
samples, flush every 0.5 s), alternately in one process, and prints the median times and
raw_time / writer_time (goal: >= 0.8), for two flush clocks:

- wall: both flush every 0.5 s of wall-clock time (time.monotonic).  Unpaced, the whole run
  takes well under 0.5 s, so this measures a few large appends.
- data: both flush every 0.5 s of *data* time (every 5 blocks), as in a real-time run.

What RunWriter does beyond the baseline is what a run file needs: the start/descriptor/stop
metadata, the events table, free-space and file-size checks before each flush, signals held
during appends, and the reopen that records how the run ended.

    python benchmarks/run_writer.py [--seconds 60] [--rate 10000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from fpse_lab.runs.writer import LIBVER, RunWriter, chunk_length

BLOCK_S = 0.1
FLUSH_S = 0.5


def make_blocks(seconds: float, rate_hz: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    n = int(round(rate_hz * BLOCK_S))
    rng = np.random.default_rng(0)
    blocks = []
    for i in range(int(round(seconds / BLOCK_S))):
        t = (i * n + np.arange(n)) / rate_hz
        blocks.append((t, 1e-3 * np.sin(2 * np.pi * 20 * t), rng.normal(2.5, 0.01, n)))
    return blocks


class DataClock:
    """A clock that reads the time of the last block handed to the writer."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def with_writer(path: Path, blocks, rate_hz: float, data_clock: bool) -> None:
    field = {"units": "m", "dtype": "float64", "description": ""}
    clock = DataClock() if data_clock else time.monotonic
    with RunWriter(path, flush_interval_s=FLUSH_S, clock=clock) as writer:
        writer({"kind": "start", "time": "2024-01-01T00:00:00+00:00", "setup_name": "bench", "setup_text": "",
                "setup_path": "bench.yaml", "software_version": "bench", "metadata": {}})
        writer({"kind": "descriptor", "streams": {"channels": {
            "sample_rate_hz": rate_hz, "fields": {"x_p": field, "probe_v": {**field, "units": "V"}}, "attrs": {}}}})
        for t, x, v in blocks:
            if data_clock:
                clock.now = t[-1] + 1 / rate_hz
            writer({"kind": "block", "stream": "channels", "time": t, "data": {"x_p": x, "probe_v": v}})
        writer({"kind": "stop", "time": "2024-01-01T00:01:00+00:00", "status": "complete", "reason": ""})


def with_raw_h5py(path: Path, blocks, rate_hz: float, data_clock: bool) -> None:
    chunks = (chunk_length(rate_hz),)
    with h5py.File(path, "x", libver=LIBVER) as f:
        group = f.create_group("channels")
        datasets = [group.create_dataset(name, shape=(0,), maxshape=(None,), chunks=chunks, dtype="f8")
                    for name in ("x_p", "probe_v", "time")]
        datasets[-1].make_scale("time")
        for ds in datasets[:-1]:
            ds.dims[0].attach_scale(datasets[-1])
        f.swmr_mode = True
        pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

        def flush() -> None:
            for k, ds in enumerate(datasets):  # x_p, probe_v, then time
                values = np.concatenate([block[k] for block in pending])
                n = ds.shape[0]
                ds.resize((n + values.size,))
                ds[n:] = values
            pending.clear()
            f.flush()

        last_flush = 0.0 if data_clock else time.monotonic()
        for t, x, v in blocks:
            pending.append((x, v, t))
            now = t[-1] + 1 / rate_hz if data_clock else time.monotonic()
            if now - last_flush >= FLUSH_S:
                flush()
                last_flush = now
        if pending:
            flush()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=10_000.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    blocks = make_blocks(args.seconds, args.rate)
    print(f"{args.seconds:g} s at {args.rate:g} Hz, time + 2 float64 channels, {BLOCK_S} s blocks, "
          f"flush every {FLUSH_S} s, median of {args.repeats}")
    for data_clock in (False, True):
        times: dict[str, list[float]] = {"writer": [], "raw": []}
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.repeats):
                for name, write in (("writer", with_writer), ("raw", with_raw_h5py)):
                    path = Path(tmp) / f"{name}{i}.h5"
                    start = time.perf_counter()
                    write(path, blocks, args.rate, data_clock)
                    times[name].append(time.perf_counter() - start)
                    path.unlink()
        writer_s, raw_s = statistics.median(times["writer"]), statistics.median(times["raw"])
        print(f"{'data' if data_clock else 'wall'} clock: RunWriter {writer_s * 1e3:6.1f} ms, "
              f"raw h5py {raw_s * 1e3:6.1f} ms, raw_time / writer_time = {raw_s / writer_s:.2f} (goal >= 0.8)")

if __name__ == "__main__":
    main()
