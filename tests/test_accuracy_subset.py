"""A small subset of the accuracy benchmark's grid (benchmarks/decay_accuracy.py), run through
the same public path (``fl.identify`` on the benchmark's synthetic plucks, release from the
signal or from the pluck event in alternate trials, the Cramer-Rao bound of each record).

The full grid (100 trials a cell) is the benchmark and its table is in docs/identify.md; here
16 trials of two hard cells check what 16 trials can: no trial fails or is off by more than 5
standard errors, the regime is right, and the RMSE is within 2x the bound (the grid's goal is
1.2x at 40 dB; 16 trials estimate an RMSE to about +-18 %)."""

from __future__ import annotations

import pytest

from accuracy_bench import load  # tests/ is on sys.path (pytest's rootdir conftest)


@pytest.fixture(scope="module")
def bench():
    return load()


CELLS = [
    dict(zeta=0.31, fn=5.6, snr=40, noise="ar1", drift=0.0, lc=0.0),  # coloured noise: the -32 % bias of before
    dict(zeta=0.05, fn=1.59, snr=40, noise="white", drift=0.05, lc=0.1),  # drift, and a decay into a limit cycle
]


@pytest.mark.parametrize("cell", CELLS, ids=lambda c: f"zeta{c['zeta']}-{c['noise']}-drift{c['drift']}-lc{c['lc']}")
def test_a_cell_of_the_grid(bench, cell):
    result = bench.run_cell((cell, 16, bench.cell_seed(cell)))
    stats = result["stats"]["fpse"]
    assert result["bad_trials"] == [], result["bad_trials"]
    for q in ("zeta", "fn"):
        assert stats[f"{q}_rmse_crb"] < 2.0, (q, stats)
        assert stats[f"{q}_max_z"] < 5.0, (q, stats)
