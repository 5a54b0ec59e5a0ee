"""One recording from a setup into a new run file: the rig, the loop and the writer joined."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from ..runs.writer import RunWriter
from ..setupfile import Setup, check_simulation
from .loop import Progress, record
from .rig import build_rig


def simulated(setup: Setup) -> Setup:
    """The same setup with every instrument on its simulated backend."""
    return setup.model_copy(update={
        "sensor": setup.sensor.model_copy(update={"backend": "sim"}),
        "tec": setup.tec.model_copy(update={"backend": "sim"}),
    })


def record_run(setup: Setup, setup_text: str, setup_path: str, path: Path, duration_s: float | None = None,
               pace: bool = True, progress: Callable[[Progress], None] | None = None, profile: Sequence | None = None,
               ask_pluck: Callable[[], None] | None = None) -> tuple[str, str]:
    """Record ``setup`` into the new file ``path``; returns the run's (status, reason).

    ``profile`` defaults to the setup's own; without a profile the run lasts ``duration_s``
    (default: the setup's ``duration_s``), with one until the profile ends or ``duration_s``
    (if given) runs out.
    """
    profile = setup.profile if profile is None else profile
    if duration_s is None and not profile:
        duration_s = setup.duration_s
    if setup.sensor.backend == "sim":  # the simulated engine must not run away or stall the run
        check_simulation(setup, setup_text, setup_path)
    rig = build_rig(setup, pace=pace)
    with RunWriter(path) as writer:
        return record(rig, setup_name=setup.name, setup_text=setup_text, setup_path=setup_path, duration_s=duration_s,
                      setpoint_c=setup.tec.setpoint_c, emit=writer, progress=progress,
                      poll_interval_s=setup.tec.poll_interval_s, profile=profile, ask_pluck=ask_pluck)
