"""Probe voltage to displacement: a Philtec calibration sheet or a linear sensitivity.

Damping ratio and frequencies do not need metres, so a voltage channel is identified in volts.
To get amplitudes in metres (and to fit the engine model, which needs them), a voltage channel
is converted: with a sensitivity S in V/m, x = v / S; with a Philtec calibration sheet, x is the
gap at which the probe's calibration curve gives v, on the sheet's side
(``PhiltecCalibration.gap_from_volts``; voltages outside the calibrated range become NaN
holes, counted in the channel's notes). The converted channel reads lazily from the original.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import UserError


@dataclass
class ConvertedChannel:
    """A channel whose samples are ``convert(source.read(...))``, in metres."""

    source: Any  # the voltage channel
    convert: Callable[[np.ndarray], np.ndarray]
    how: str  # said in the output: "sensitivity 2000 V/m", "Philtec calibration cal.csv (far side)"
    units: str = "m"

    @property
    def name(self) -> str:
        return self.source.name

    @property
    def sample_rate_hz(self) -> float:
        return self.source.sample_rate_hz

    @property
    def t0_s(self) -> float:
        return self.source.t0_s

    def __len__(self) -> int:
        return len(self.source)

    def read(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        return np.asarray(self.convert(self.source.read(start, stop)), dtype=np.float64)


def sensitivity_converter(v_per_m: float) -> tuple[Callable, str]:
    if not (isinstance(v_per_m, (int, float)) and math.isfinite(v_per_m) and v_per_m != 0):
        raise UserError(f"sensitivity {v_per_m!r} V/m must be a finite, non-zero number")
    return (lambda v: v / v_per_m), f"sensitivity {v_per_m:g} V/m"


def calibration_converter(calibration) -> tuple[Callable, str]:
    """From a ``PhiltecCalibration`` or the path of a calibration sheet (see ``load_calibration``)."""
    cal: Any
    if isinstance(calibration, (str, Path)):
        cal, where = load_calibration(calibration)
    else:
        cal, where = calibration, "calibration"
    return cal.gap_from_volts, f"Philtec {where} ({cal.side} side)"


def load_calibration(path) -> tuple[object, str]:
    """A Philtec calibration sheet: a setup file (its ``sensor.calibration``) or a CSV sheet
    (``drivers.probe.philtec.PhiltecCalibration.from_csv``: header ``gap [mm],volts [V]`` or
    ``gap_mm,volts``, an optional ``side,far`` row, else the side on which it is monotonic)."""
    from drivers.errors import DriverError
    from drivers.probe.philtec import PhiltecCalibration

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: calibration sheet not found")
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            from ..acquire.rig import calibration
            from ..setupfile import load_setup
            return calibration(load_setup(path)[0], base_dir=path.parent), f"calibration in {path}"
        return PhiltecCalibration.from_csv(path), f"calibration {path}"
    except DriverError as exc:
        raise UserError(str(exc) if str(exc).startswith(str(path)) else f"{path}: {exc}") from None
