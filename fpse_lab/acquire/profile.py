"""Setup profiles: the YAML steps (ramp, soak, pluck, wait, sweep) run as the session's own calls.

The steps are the setup file's models (``fpse_lab.setupfile.RampStep`` and friends), so a
profile written in YAML and one built in Python are the same objects, and each step is exactly
one call of ``fpse_lab.Lab``::

    ramp   -> lab.tec.ramp(to_c, rate_c_per_min)
    soak   -> lab.tec.wait_stable(within_c, for_s, timeout_s)
    pluck  -> lab.pluck(amplitude_m, hold_s)
    wait   -> lab.record(seconds)
    sweep  -> lab.sweep(temperatures_c, plucks=..., settle_within_c=..., ...)

A ``step`` event (its index and fields) is recorded as each step begins. A soak that times out
raises ``NotStableError``: the run then ends 'failed' and, as on any end, the heater is made safe.
"""

from __future__ import annotations

from typing import Sequence

from ..setupfile import PluckStep, RampStep, SoakStep, SweepStep, WaitStep


def run_steps(lab, steps: Sequence) -> None:
    """Run ``steps`` in order in ``lab`` (a ``Session``; ``lab.run_profile`` is the public way)."""
    steps = list(steps)
    for index, step in enumerate(steps):
        lab._context = f"step {index + 1}/{len(steps)} {step.step}"
        lab.mark("step", index=index, **step.model_dump())
        if isinstance(step, RampStep):
            lab.tec.ramp(step.to_c, step.rate_c_per_min)
        elif isinstance(step, SoakStep):
            lab.tec.wait_stable(step.within_c, step.for_s, step.timeout_s)
        elif isinstance(step, PluckStep):
            lab.pluck(step.amplitude_m, step.hold_s)
        elif isinstance(step, WaitStep):
            lab.record(step.seconds)
        elif isinstance(step, SweepStep):
            lab.sweep(step.temperatures_c, plucks=step.plucks, settle_within_c=step.settle_within_c,
                      settle_for_s=step.settle_for_s, rate_c_per_min=step.rate_c_per_min, timeout_s=step.timeout_s,
                      amplitude_m=step.amplitude_m, hold_s=step.hold_s, max_decay_s=step.max_decay_s)
        else:
            raise TypeError(f"unknown profile step {step!r}")
