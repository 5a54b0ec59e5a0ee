"""Issue 11's hostile-setup procedure, through the command line: every way a setup can end a recording.

Each case is config2 with one numeric field (every field, defaults included) set to a hostile
value (0, 1e-9, -v, v x 1e3, v / 1e3, 10 v, v / 10, +-1e5, inf, nan, 1e308), or with
``--random N``, N setups with 2-4 fields changed at once; then hostile files (billion laughs,
10,000 brackets, /dev/zero, a FIFO, a folder). Each is recorded with ``fpse-lab record
--duration 0.5 --no-pace`` (in-process ``fpse_lab.cli.main``) and classified:

    refused     exit 2 with one ``error:`` line (nothing recorded)
    complete    exit 0, a complete run (flagged MOSTLY-NAN if over half its samples are NaN)
    failed      exit 1, a failed run with its reason
    TRACEBACK   an exception escaped the command line
    HANG        no answer after --timeout seconds (SIGALRM)

The issue's baseline (before this work): of 212 accepted hostile setups 25 crashed with
tracebacks, 7 hung over 45 s in the engine integration and 5 recorded complete runs over 50 %
NaN; inf and 1e308 were accepted in 46 numeric fields. Usage:

    python benchmarks/hostile_setups.py [--random N] [--seed S] [--timeout SECONDS]
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import math
import os
import random
import signal
import tempfile
import time
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import yaml

from fpse_lab.cli import main as cli
from fpse_lab.setupfile import parse_setup

CONFIG2 = Path(__file__).parents[1] / "configs" / "config2.yaml"


class Hang(Exception):
    pass


def leaves(data, path=()):
    if isinstance(data, dict):
        for k, v in data.items():
            yield from leaves(v, path + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data[:2]):
            yield from leaves(v, path + (i,))
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield path, data


def hostile(v: float) -> list[float]:
    return sorted({0.0, 1e-9, -v, v * 1e3, v * 1e-3, v * 10, v * 0.1, 1e5, -1e5, 1e308}, key=repr) + [math.inf, math.nan]


def record(text_or_path, folder: Path, timeout: float) -> tuple[str, float]:
    if isinstance(text_or_path, Path):
        setup = text_or_path
    else:
        setup = folder / "case.yaml"
        setup.write_text(text_or_path)
    out = folder / "case.h5"
    if out.exists():
        out.unlink()
    err = io.StringIO()
    started = time.monotonic()
    signal.alarm(int(timeout))
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cli(["record", "--setup", str(setup), "--duration", "0.5", "--no-pace", "--output", str(out)])
    except Hang:
        return "HANG", time.monotonic() - started
    except BaseException as exc:  # noqa: BLE001 - the point is to count them
        return f"TRACEBACK {type(exc).__name__}: {str(exc)[:100]}", time.monotonic() - started
    finally:
        signal.alarm(0)
    wall = time.monotonic() - started
    lines = [line for line in err.getvalue().splitlines() if line.startswith("error:")]
    if code == 2:
        return ("refused" if len(lines) == 1 else f"refused in {len(lines)} lines"), wall
    if code == 1:
        return "failed", wall
    if code == 0 and out.exists():
        with h5py.File(out, "r") as f:
            x = f["channels/x_p"][:]
        return ("complete MOSTLY-NAN" if x.size and np.isnan(x).mean() > 0.5 else "complete"), wall
    return f"exit {code}", wall


def cases(n_random: int, seed: int):
    text = CONFIG2.read_text()
    base = parse_setup(text).model_dump(mode="json")
    numeric = list(leaves(base))
    for path, v in numeric:
        for new in hostile(v):
            data = copy.deepcopy(base)
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = new
            yield f"{'.'.join(map(str, path))} = {new!r}", yaml.safe_dump(data)
    rng = random.Random(seed)
    for i in range(n_random):
        data = copy.deepcopy(base)
        changed = []
        for path, v in rng.sample(numeric, rng.randint(2, 4)):
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = new = rng.choice(hostile(v))
            changed.append(f"{'.'.join(map(str, path))}={new!r}")
        yield "random " + ", ".join(changed), yaml.safe_dump(data)
    laughs = "\n".join(["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
                       + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]) + "\n"
    yield "billion laughs", laughs
    yield "10,000 brackets", "name: " + "[" * 10_000 + "]" * 10_000
    yield "/dev/zero", Path("/dev/zero")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=0, help="setups with 2-4 hostile fields each")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()

    def expired(signum, frame):
        raise Hang()

    signal.signal(signal.SIGALRM, expired)
    counts: Counter = Counter()
    slowest = (0.0, "")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        fifo = folder / "fifo.yaml"
        os.mkfifo(fifo)
        all_cases = [*cases(args.random, args.seed), ("a FIFO without a writer", fifo), ("a folder", folder)]
        for name, case in all_cases:
            kind, wall = record(case, folder, args.timeout)
            counts[kind.split(":")[0]] += 1
            slowest = max(slowest, (wall, name))
            if kind not in ("refused", "complete", "failed"):
                print(f"{name}: {kind} [{wall:.1f} s]", flush=True)
    print(f"\n{sum(counts.values())} hostile setups recorded with `fpse-lab record --duration 0.5 --no-pace`:")
    for kind, n in counts.most_common():
        print(f"  {n:5d}  {kind}")
    print(f"  slowest case: {slowest[0]:.1f} s ({slowest[1]})")


if __name__ == "__main__":
    main()
