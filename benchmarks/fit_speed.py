"""How long a time-domain fit of the engine model to a 6 s free decay takes (goal: under 10 s).

    python benchmarks/fit_speed.py

A decay is simulated with the engine itself from known parameters (config1 and config2 with
their effective parameters changed a little), sampled at 1 kHz for 6 s with 6 um of white noise
(about what the Philtec probe gives at 2 mm), and fitted with the setup's ``fit.free``
parameters plus the initial state and the offset, from the decay estimate (a damped-sinusoid
fit) -- the whole 6 s, not trimmed to where the decay sinks into the noise as ``fl.fit_engine``
does. Printed: wall and CPU time (the machine is shared: CPU time is the steadier number), simulations,
R^2 and each parameter against its true value in standard errors.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fpse_lab.analysis import fit
from fpse_lab.model import engine
from fpse_lab.setupfile import load_setup

ROOT = Path(__file__).resolve().parents[1]
FS, DURATION, NOISE = 1000.0, 6.0, 6e-6


def case(name: str, changes: dict, seed: int) -> None:
    setup, _ = load_setup(ROOT / "configs" / f"{name}.yaml")
    p = engine.engine_params(setup.engine)
    truth = replace(p, **changes)
    t = np.arange(int(DURATION * FS)) / FS
    x = engine.simulate(truth, t, (0.0, 0.0, 2e-3, 0.0))[2] + 2e-5
    x = x + np.random.default_rng(seed).normal(0.0, NOISE, t.size)
    free = list(setup.fit.free)
    t0, c0 = time.perf_counter(), time.process_time()
    fn, zeta = fit.damped_sinusoid(t, x)
    x0, v0, off = fit.sinusoid_state(t, x, fn, zeta)
    params = fit.parameters(p)
    start = fit.start_values(p, free, params, fn, zeta)
    fr = fit.fit_decays(p, [fit.Decay(t, x, name, x0, v0, off)], free, params, start)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"{name}: {DURATION:g} s at {FS:g} Hz, free {free}: {wall:.2f} s wall ({cpu:.2f} s CPU), {fr.nfev} simulations, "
          f"R^2 = {fr.r2:.5f}, residual {fr.residual_rms:.2e} m")
    true = {n: params[n].get(truth) for n in free} | {"x_p0[0]": 2e-3, "v_p0[0]": 0.0, "offset[0]": 2e-5}
    for n, v, se in zip(fr.names, fr.values, fr.stderr):
        print(f"    {n:22s} {v:12.6g} +- {se:9.2g}   true {true[n]:10.4g}   ({(v - true[n]) / se:+.2f} stderr)")


def main() -> None:
    case("config2", {"f_l": 1.35, "phi": 0.30, "f_c": 1.0e4}, 1)
    case("config1", {"f_l": 0.60, "phi": 0.29}, 2)


if __name__ == "__main__":
    main()
