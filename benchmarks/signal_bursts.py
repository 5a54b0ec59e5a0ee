"""Ctrl-C / SIGTERM bursts against `fpse-lab record`: how many runs are left running, unsafe or unreadable.

Each trial starts `fpse-lab record` on config2 (real time, or --no-pace where the signals land
in the thread that writes), waits a random 0.3-2 s after the run file appears, then sends a
burst of 2 or 3 signals (SIGINT or SIGTERM at random) 0-20 ms apart, and checks the result
with fpse-lab's own reader: the status (never 'running'), a `safe` event with the output read
back off, the file readable (`open_run`, every event row parsed), the exit code (130) and no
traceback on stderr. Usage:

    python benchmarks/signal_bursts.py [TRIALS] [--seed N]

The goal is 0 / 0 / 0 (left running / without `safe` / unreadable).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fpse_lab.errors import UserError
from fpse_lab.runs.reader import open_run

CONFIG2 = Path(__file__).parents[1] / "configs" / "config2.yaml"


def trial(folder: Path, rng: random.Random, index: int) -> dict:
    out = folder / f"burst{index}.h5"
    paced = rng.random() < 0.5
    cmd = [sys.executable, "-X", "faulthandler", "-m", "fpse_lab", "record", "--setup", str(CONFIG2), "--duration", "3600", "--output", str(out)]
    if not paced:
        cmd.append("--no-pace")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not out.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(rng.uniform(0.3, 2.0))
    burst = [rng.choice([signal.SIGINT, signal.SIGTERM]) for _ in range(rng.choice([2, 3]))]
    for sig in burst:
        try:
            os.kill(proc.pid, sig)
        except ProcessLookupError:
            break
        time.sleep(rng.uniform(0.0, 0.02))
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGQUIT)  # the faulthandler shows where it hung
        _, err = proc.communicate()
        return {"paced": paced, "burst": [s.name for s in burst], "hung": True, "running": True, "unsafe": True,
                "unreadable": True, "stderr": err.splitlines()[-40:]}
    result = {"paced": paced, "burst": [s.name for s in burst], "code": proc.returncode, "hung": False,
              "traceback": "Traceback" in err, "stderr": [line for line in err.splitlines() if not line.startswith("recording:")]}
    try:
        with open_run(out) as run:
            kinds = [e.kind for e in run.events]  # parses every row's JSON
            safe = [e.detail for e in run.events if e.kind == "safe"]
            result.update(running=run.status == "running", unsafe=not (safe and safe[-1].get("tec_output_off")),
                          unreadable=False, status=run.status, abort="abort" in kinds)
    except (UserError, OSError, ValueError) as exc:
        result.update(running=True, unsafe=True, unreadable=True, error=str(exc))
    out.unlink(missing_ok=True)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trials", nargs="?", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.trials):
            results.append(trial(Path(tmp), rng, i))
            bad = {k for k in ("running", "unsafe", "unreadable", "traceback", "hung") if results[-1].get(k)}
            if bad or results[-1].get("code") != 130:
                print(f"trial {i}: {results[-1]}", flush=True)
    n = len(results)
    count = lambda key: sum(bool(r.get(key)) for r in results)  # noqa: E731
    print(f"{n} bursts ({sum(r['paced'] for r in results)} real time, {n - sum(r['paced'] for r in results)} --no-pace): "
          f"left running {count('running')}, without their safe event {count('unsafe')}, unreadable {count('unreadable')}, "
          f"tracebacks {count('traceback')}, hung {count('hung')}, exit code not 130: "
          f"{sum(r.get('code') != 130 for r in results)}; runs that acknowledged a later signal of the burst: "
          f"{sum(any('signal received again' in line for line in r.get('stderr', [])) for r in results)}")


if __name__ == "__main__":
    main()
