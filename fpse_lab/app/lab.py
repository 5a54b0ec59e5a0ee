"""``fpse_lab.Lab``: script an experiment on the rig a setup describes, recorded into one run file.

::

    import fpse_lab as fl
    setup = fl.load_setup("configs/config2.yaml")
    with fl.Lab.open(setup, output="data/sweep.h5", pace=False) as lab:
        lab.tec.set(60.0)                                  # verified setpoint, degC; output on
        lab.tec.ramp(to_c=120.0, rate_c_per_min=30.0)
        lab.tec.wait_stable(within_c=0.5, for_s=30.0, timeout_s=1800.0)
        lab.pluck(amplitude_m=0.002)                       # simulated finger; on the lab rig the user is prompted
        lab.record(seconds=8.0)
        lab.mark("note", text="moved the probe")           # an event in the run
        lab.temperature_c                                  # latest hot-end reading

Acquisition runs for the whole ``with`` block (the calls are in ``fpse_lab.acquire.session``);
leaving it switches the heater off (read back) and ends the run 'complete', an exception
'failed' with its reason, Ctrl-C or SIGTERM 'aborted'. ``lab.outcome`` says how it ended.
"""

from __future__ import annotations

import os
import re
import secrets
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from ..acquire.loop import Progress
from ..acquire.session import Session
from ..errors import UserError
from ..setupfile import Setup
from .setups import setup_text

RUN_SUFFIXES = (".h5", ".hdf5")


class Lab(Session):
    """A recording session on the rig of a setup; open it with ``Lab.open``.

    The calls (``tec.set``, ``tec.ramp``, ``tec.wait_stable``, ``tec.off``, ``pluck``,
    ``record``, ``mark``, ``sweep``, ``run_profile``) are documented on
    ``fpse_lab.acquire.session.Session``, ``fpse_lab.acquire.tec.TEC`` and
    ``fpse_lab.acquire.sweep.run_sweep``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import fpse_lab as fl
    >>> setup = fl.load_setup("configs/config2.yaml")
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "doc.h5"
    >>> with fl.Lab.open(setup, output=out, pace=False) as lab:
    ...     lab.tec.set(315.0)
    ...     lab.record(seconds=0.5)
    ...     lab.mark("note", text="a doctest")
    315.0
    >>> lab.outcome.status, lab.outcome.samples, lab.outcome.heater_off
    ('complete', 500, True)
    """

    @classmethod
    def open(cls, setup: Setup, output: str | os.PathLike | None = None, *, pace: bool = True, seed: int | None = None,
             progress: Callable[[Progress], None] | None = None, ask_pluck: Callable[[], None] | None = None,
             scheduled_plucks: bool = False) -> Lab:
        """Build the setup's rig, create the run file and start acquiring.

        Parameters
        ----------
        setup : Setup
            From ``fl.load_setup``; the run file stores its text.
        output : str or path-like, optional
            The new run file (``.h5``; never overwritten). Default: ``data/<name>-<UTC time>.h5``.
        pace : bool
            True: real time, acquisition in a background thread (always so on lab hardware).
            False (simulated rig only): simulated time passes only inside calls that take time.
        seed : int, optional
            Noise seed of the simulated instruments, instead of the setup's ``sim.seed``
            (``null`` there: a fresh one). The seed used is in the run's metadata.
        progress : callable, optional
            Called with a ``Progress`` while calls wait.
        ask_pluck : callable, optional
            Called when the lab rig needs a pluck by hand (default: nothing is printed).
        scheduled_plucks : bool
            Let the simulated finger also pluck at the setup's ``sim.plucks`` times (what a plain
            ``fpse-lab record`` does). Default False: a script plucks with ``lab.pluck``.

        Returns
        -------
        Lab
            Use it as a context manager, or call ``close()``.

        Raises
        ------
        UserError
            A bad output path (exists, not ``.h5``, folder missing or not writable, no room),
            or ``pace=False`` with lab instruments.
        drivers.errors.DriverError
            The instruments could not be set up (they are left safe).
        """
        if not isinstance(setup, Setup):
            raise UserError(f"Lab.open: expected a Setup (from fl.load_setup), got {type(setup).__name__}")
        sim = setup.sensor.backend == "sim" and setup.tec.backend == "sim"
        if not pace and not sim:
            raise UserError("pace=False runs simulated time, so it needs the simulated rig (sensor and tec backend: sim)")
        path = default_output(setup.name) if output is None else check_output(Path(output))
        used = setup.sim.seed if seed is None else _seed(seed)
        if used is None:
            used = secrets.randbits(32)
        sim_update: dict[str, Any] = {} if used == setup.sim.seed else {"seed": used}
        if not scheduled_plucks and setup.sim.plucks:
            sim_update["plucks"] = []
        rig_setup = setup.model_copy(update={"sim": setup.sim.model_copy(update=sim_update)}) if sim_update else setup
        text, source = setup_text(setup)
        return cls._begin(setup, setup_text=text, setup_path=source, path=path, pace=pace, progress=progress,
                          ask_pluck=ask_pluck, metadata={"seed": used}, rig_setup=rig_setup)


def _seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise UserError(f"seed must be a whole number >= 0, got {seed!r}")
    return seed


def check_output(path: Path) -> Path:
    """``path`` as a new run file: ``.h5``, not existing, in a folder that exists and is writable."""
    if path.suffix.lower() not in RUN_SUFFIXES:
        raise UserError(f"{path}: a run file is HDF5 and its name must end in .h5")
    if path.exists() or path.is_symlink():
        raise UserError(f"{path}: already exists; a run file is never overwritten (choose another --output)")
    folder = path.parent
    if not folder.is_dir():
        raise UserError(f"{folder}: output folder does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{folder}: cannot write there (permission denied); choose another --output")
    return path


def default_output(name: str, folder: Path = Path("data")) -> Path:
    """A fresh run path ``<folder>/<name>-<UTC time>.h5`` (the folder is created), never an existing file."""
    try:
        folder.mkdir(exist_ok=True)
    except OSError as e:
        raise UserError(f"{folder}: cannot create the default output folder ({e.strerror}); give --output") from None
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path, k = folder / f"{safe}-{stamp}.h5", 1
    while path.exists():
        path, k = folder / f"{safe}-{stamp}-{k}.h5", k + 1
    return check_output(path)
