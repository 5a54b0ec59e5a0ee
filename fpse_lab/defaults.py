"""Defaults of a temperature sweep, shared by the setup schema (the ``sweep`` step), ``Lab.sweep``
and ``fpse-lab sweep`` (imports nothing: the command line builds its help without loading the
setup schema). docs/run-file.md has the times they give."""

SWEEP_RATE_C_PER_MIN = 30.0  # half the configs' max_rise_c_per_min (a ramp runs at most 0.75 of it)
SWEEP_SETTLE_WITHIN_C = 0.5  # C: the hot end is stable within this of the setpoint ...
SWEEP_SETTLE_FOR_S = 10.0  # ... for this long, s
SWEEP_TIMEOUT_S = 1800.0  # s: a point not stable by then fails the run
SWEEP_MAX_DECAY_S = 30.0  # s: the longest record of one decay
