"""fpse-lab: record, identify and model free-piston Stirling engine experiments.

The public API (``import fpse_lab as fl``) is re-exported here from the application layer
(``fpse_lab.app``); names are imported on first use, so ``import fpse_lab`` stays fast and
the command line does not pay for what it does not run.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

# The package's version (pyproject.toml reads it from here): written out, since reading the
# installed package's metadata (importlib.metadata, email) costs every command ~15 ms of start-up.
__version__ = "0.1.0"

#: public name -> module that defines it (filled in as the application layer grows)
_PUBLIC: dict[str, str] = {
    "UserError": "fpse_lab.errors",
    # experiments
    "load_setup": "fpse_lab.app.setups",
    "Lab": "fpse_lab.app.lab",
    "RunFailed": "fpse_lab.acquire.loop",
    "NotStableError": "fpse_lab.acquire.tasks",
    # runs and their analysis
    "open_run": "fpse_lab.app.runs",
    "identify": "fpse_lab.app.identify",
    "summary": "fpse_lab.app.summary",
    "fit_engine": "fpse_lab.app.fit",
    "EngineFit": "fpse_lab.app.fit",
    # the model
    "stability": "fpse_lab.app.stability",
    "Sweep": "fpse_lab.app.stability",
    "StabilityResult": "fpse_lab.app.stability",
    # the TEC controller
    "tec_read": "fpse_lab.app.tec",
    "tec_set": "fpse_lab.app.tec",
    "tec_off": "fpse_lab.app.tec",
    "tec_list": "fpse_lab.app.tec",
    "TecReading": "fpse_lab.app.tec",
}

if TYPE_CHECKING:  # the static view of the lazy names, for type checkers and IDEs
    from fpse_lab.acquire.loop import RunFailed
    from fpse_lab.acquire.tasks import NotStableError
    from fpse_lab.app.fit import EngineFit, fit_engine
    from fpse_lab.app.identify import identify
    from fpse_lab.app.lab import Lab
    from fpse_lab.app.runs import open_run
    from fpse_lab.app.setups import load_setup
    from fpse_lab.app.stability import StabilityResult, Sweep, stability
    from fpse_lab.app.summary import summary
    from fpse_lab.app.tec import TecReading, tec_list, tec_off, tec_read, tec_set
    from fpse_lab.errors import UserError

__all__ = ["__version__", "plots", *_PUBLIC]


_SUBMODULES = {"plots"}  # public subpackages, imported on first use: fl.plots.identify_report(...)


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return import_module(f"fpse_lab.{name}")
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'fpse_lab' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
