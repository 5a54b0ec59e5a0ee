"""The accuracy benchmark (benchmarks/decay_accuracy.py) as a module, for tests that run a few of
its trials through the same public identify path."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

PATH = Path(__file__).parents[1] / "benchmarks" / "decay_accuracy.py"


def load():
    """The benchmark module, fpse-lab only (no peers: they are the benchmark's business)."""
    if "decay_accuracy" not in sys.modules:
        spec = importlib.util.spec_from_file_location("decay_accuracy", PATH)
        module = importlib.util.module_from_spec(spec)
        sys.modules["decay_accuracy"] = module  # its dataclasses look their module up
        spec.loader.exec_module(module)
    module = sys.modules["decay_accuracy"]
    module.ESTIMATORS = ("fpse",)
    return module


def trial(cell: dict, k: int) -> tuple:
    """The benchmark module and trial ``k`` (from 0) of ``cell``, the record the benchmark makes
    for it (a cell's trials share one generator seeded by the cell, so trials 0..k are made)."""
    import numpy as np

    bench = load()
    rng = np.random.default_rng(bench.cell_seed(cell))
    for _ in range(k + 1):
        rec = bench.make_record(cell, rng)
    return bench, rec


def identified(cell: dict, k: int, event: bool, within: float = 3.0) -> dict:
    """Trial ``k`` of ``cell`` through identify (``run_fpse``, the pluck event given if
    ``event``), asserted identified with zeta and f_n within ``within`` of their standard
    errors of the truth; its row."""
    bench, rec = trial(cell, k)
    out = bench.run_fpse(rec, with_event=event)
    assert "failed" not in out, out
    assert abs(out["zeta"] - cell["zeta"]) < within * out["zeta_se"], out
    assert abs(out["fn"] - cell["fn"]) < within * out["fn_se"], out
    return out
