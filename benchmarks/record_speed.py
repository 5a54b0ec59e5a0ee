"""How fast `fpse-lab record --no-pace` runs the simulated rig, as a multiple of real time.

Records each config for DURATION seconds of simulated time through the public API
(``fl.Lab.open(setup, pace=False)``: engine integration, Philtec curve, simulated DAQ, TEC
emulator over its dialect, HDF5 writer) and prints simulated seconds per wall-clock second.
Usage: python benchmarks/record_speed.py [DURATION]
"""

import sys
import tempfile
import time
from pathlib import Path

import fpse_lab as fl

CONFIGS = Path(__file__).parents[1] / "configs"


def main(duration: float = 60.0) -> None:
    print(f"record --no-pace, {duration:g} s of simulated time per config")
    print(f"{'setup':10s} {'wall s':>8s} {'x real time':>12s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("config1", "config2", "config3"):
            setup = fl.load_setup(CONFIGS / f"{name}.yaml")
            t0 = time.perf_counter()
            with fl.Lab.open(setup, output=Path(tmp) / f"{name}.h5", pace=False) as lab:
                lab.tec.set(setup.tec.setpoint_c)
                lab.record(duration)
            wall = time.perf_counter() - t0
            assert lab.outcome.status == "complete"
            print(f"{name:10s} {wall:8.2f} {duration / wall:12.1f}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0)
