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


def test_the_oracles_cycle_test_holds_its_false_alarm_rate_and_finds_a_clear_cycle(bench):
    """The oracle's likelihood-ratio test of the limit cycle, which the goal lines quote for the
    regimes (what a test at the regime's false-alarm rate can call): on pure decays given a
    cycle to test at the mode's natural frequency, its p-values are uniform (about 5 % below
    0.05); on a 10 % cycle at 40 dB it is far below the regime's 1e-5."""
    import numpy as np

    cell = dict(zeta=0.31, fn=5.6, snr=20, noise="white", drift=0.0, lc=0.0)
    rng = np.random.default_rng(11)
    p = []
    for _ in range(60):
        rec = bench.make_record(cell, rng)
        rec["params"] = [*rec["params"][:6], 1e-9, 0.0, 2 * np.pi * cell["fn"]]  # a cycle to test, not there
        p.append(bench.run_oracle(rec, cell)["lc_p"])
    p = np.array(p)
    assert np.all((p > 0) & (p <= 1))
    assert 0 <= np.sum(p < 0.05) <= 8  # binomial(60, 0.05): 3 expected, P(> 8) = 0.4 %
    assert np.sum(p < 0.5) >= 18  # not all near 1 (a statistic that is always 0)
    cell = dict(zeta=0.05, fn=5.6, snr=40, noise="white", drift=0.0, lc=0.1)
    rng = np.random.default_rng(12)
    for _ in range(3):
        assert bench.run_oracle(bench.make_record(cell, rng), cell)["lc_p"] < 1e-5
