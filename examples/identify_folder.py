"""Identify every run in a folder: damping ratio and natural frequency of each decay, with their errors.

    python examples/identify_folder.py FOLDER
    python examples/identify_folder.py --quick        # records two short runs into a temporary folder first

Uses ``fl.identify`` (the identification application), one result per run file; each decay
carries its hot-end temperature.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import fpse_lab as fl

ROOT = Path(__file__).resolve().parents[1]


def record_two_runs(folder: Path) -> None:
    """Two short config2 runs on the simulated rig, each with two plucks."""
    setup = fl.load_setup(ROOT / "configs" / "config2.yaml")
    for i, seed in enumerate((1, 2)):
        with fl.Lab.open(setup, output=folder / f"config2-{i}.h5", pace=False, seed=seed) as lab:
            lab.tec.set(setup.tec.setpoint_c)
            for _ in range(2):
                lab.pluck(amplitude_m=0.002)
                lab.record(seconds=4.0)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path)
    parser.add_argument("--quick", action="store_true", help="record two short runs to identify (for tests)")
    args = parser.parse_args(argv)
    if args.folder is None and not args.quick:
        parser.error("give a FOLDER of run files, or --quick")
    folder = args.folder or Path(tempfile.mkdtemp(prefix="fpse-lab-"))
    if args.quick:
        record_two_runs(folder)

    results = {}
    for path in sorted(folder.glob("*.h5")):
        result = fl.identify(path)
        results[path.name] = result
        for k, d in enumerate(result.channels["x_p"].decays):
            print(f"{path.name} decay {k}: zeta = {d.zeta:.4f} +- {d.zeta_stderr:.4f}, "
                  f"f_n = {d.fn_hz:.3f} +- {d.fn_stderr_hz:.3f} Hz, hot end {d.hot_end_c}")
    return results


if __name__ == "__main__":
    main()
