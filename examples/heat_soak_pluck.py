"""Heat, soak, pluck: bring the hot end to a temperature, wait until it is stable, pluck the piston, record the decay.

    python examples/heat_soak_pluck.py [--setup configs/config2.yaml] [--to-c 250] [--output RUN.h5] [--quick]

On the simulated rig with ``pace=False`` simulated time passes only inside the calls that take
it, so this runs in seconds. On the lab rig (a setup whose sensor and tec backends are real)
use ``pace=True`` (the only choice there): the same calls then take real time, the heater is
switched off however the script ends, and ``lab.pluck()`` asks you to pluck by hand.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import fpse_lab as fl

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> fl.Lab:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setup", type=Path, default=ROOT / "configs" / "config2.yaml")
    parser.add_argument("--to-c", type=float, default=250.0, help="hot-end temperature to soak at, C")
    parser.add_argument("--output", type=Path, help="run file (default: a new file in a temporary folder)")
    parser.add_argument("--quick", action="store_true", help="a short version (for tests): a small step, short soak")
    args = parser.parse_args(argv)

    setup = fl.load_setup(args.setup)
    output = args.output or Path(tempfile.mkdtemp(prefix="fpse-lab-")) / "heat-soak-pluck.h5"
    to_c, soak_s = (setup.tec.setpoint_c + 3.0, 3.0) if args.quick else (args.to_c, 30.0)

    with fl.Lab.open(setup, output=output, pace=False) as lab:
        lab.tec.set(lab.temperature_c)                     # hold where the hot end is, output on
        lab.tec.ramp(to_c=to_c, rate_c_per_min=30.0)       # every setpoint validated and read back
        waited = lab.tec.wait_stable(within_c=0.5, for_s=soak_s, timeout_s=1800.0)
        print(f"stable at {lab.temperature_c:.2f} C after {waited:.0f} s of soak")
        for amplitude in (0.002, 0.001):
            released = lab.pluck(amplitude_m=amplitude)    # the simulated finger; the lab rig asks you
            lab.record(seconds=3.0 if args.quick else 8.0)
            lab.mark("note", text=f"pluck of {amplitude * 1e3:g} mm released at {released} s")
    o = lab.outcome
    print(f"{o.path}: {o.status}, {o.duration_s:.0f} s recorded, heater off: {o.heater_off}")
    return lab


if __name__ == "__main__":
    main()
