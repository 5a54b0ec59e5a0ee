"""A temperature sweep: at each hot-end temperature ramp, soak, pluck three times and record each decay.

    python examples/temperature_sweep.py [--setup configs/config2.yaml] [--temperatures 100:315:6] [--quick]

The same as ``fpse-lab sweep --setup ... --temperatures 100:315:6 --no-pace``. Each decay is
recorded until its envelope is down at the noise floor measured just before the plucks; a
``sweep_point`` event marks when each temperature was stable (``fpse-lab summary`` groups the
decays by them). On config2 the whole sweep is about 29 minutes of simulated time (most of it
the hot end cooling from 315 C to 100 C first) and takes about 11 s.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import fpse_lab as fl
from fpse_lab.setupfile import parse_temperatures

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> tuple:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setup", type=Path, default=ROOT / "configs" / "config2.yaml")
    parser.add_argument("--temperatures", default="100:315:6", help="START:STOP:COUNT or T1,T2,... in C")
    parser.add_argument("--output", type=Path, help="run file (default: a new file in a temporary folder)")
    parser.add_argument("--quick", action="store_true", help="two temperatures near the start, one pluck each (for tests)")
    args = parser.parse_args(argv)

    setup = fl.load_setup(args.setup)
    temperatures = parse_temperatures(args.temperatures)
    plucks = 3
    if args.quick:
        temperatures, plucks = [setup.tec.setpoint_c + 1.0, setup.tec.setpoint_c + 2.0], 1
    output = args.output or Path(tempfile.mkdtemp(prefix="fpse-lab-")) / "sweep.h5"

    with fl.Lab.open(setup, output=output, pace=False) as lab:
        points = lab.sweep(temperatures, plucks=plucks, settle_within_c=0.5)
    print(f"{lab.outcome.path}: {lab.outcome.status}, {lab.outcome.duration_s / 60:.1f} min of simulated time")
    for p in points:
        ends = ", ".join(f"{d.end_s - d.release_s:.1f} s ({d.reason})" for d in p.decays)
        print(f"  {p.setpoint_c:6.1f} C  stable at {p.stable_s:7.1f} s  noise {p.noise_rms_m * 1e6:.1f} um  decays: {ends}")
    return points


if __name__ == "__main__":
    main()
