"""How long a temperature sweep takes on the simulated rig: `fpse-lab sweep ... --no-pace`.

Runs the command line (the public path) on config2 for 100:315:6 with 3 plucks, with the
defaults (30 C/min ramps, stable within 0.5 C for 10 s) and with a 30 s soak at the same rate,
from the setup's hot start (settled at 315 C) and from a cold start (``sim.thermal.initial_c:
25``), and prints simulated time, wall time, simulated seconds per wall second and file size.
Usage: python benchmarks/sweep_time.py
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fpse_lab.runs.reader import open_run

CONFIG2 = Path(__file__).parents[1] / "configs" / "config2.yaml"
COLD = ("     kp_a_per_k: 0.5, ki_a_per_k_s: 0.05}", "     kp_a_per_k: 0.5, ki_a_per_k_s: 0.05, initial_c: 25.0}")


def main() -> None:
    print(f"{'start':6s} {'ramp, soak':14s} {'simulated':>10s} {'wall':>7s} {'x real time':>12s} {'file':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        cold = Path(tmp) / "config2-cold.yaml"
        cold.write_text(CONFIG2.read_text().replace(*COLD))
        for start, setup in (("hot", CONFIG2), ("cold", cold)):
            for rate, settle in (("30", "10"), ("30", "30")):
                out = Path(tmp) / f"{start}-{rate}-{settle}.h5"
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "fpse_lab", "sweep", "--setup", str(setup), "--temperatures",
                                "100:315:6", "--plucks", "3", "--rate", rate, "--settle-for", settle, "--no-pace",
                                "--output", str(out)], check=True, capture_output=True)
                wall = time.perf_counter() - t0
                with open_run(out) as run:
                    simulated = len(run.streams["channels"]) / run.streams["channels"].sample_rate_hz
                print(f"{start:6s} {rate + ' C/min, ' + settle + ' s':14s} {simulated / 60:8.1f} min {wall:6.1f} s "
                      f"{simulated / wall:12.0f} {out.stat().st_size / 1e6:6.0f} MB")


if __name__ == "__main__":
    main()
