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
    """A Philtec calibration sheet: a setup file (its ``sensor.calibration``) or a two-column
    table of gap and volts (header ``gap [mm],volts [V]``; gap in m, mm, um or mil; a ``side``
    row ``side,far`` or, without it, the side on which the table is monotonic).

    Interim reader: the one CSV loader of calibration sheets lives in ``drivers.probe.philtec``
    once it exists; this function then only forwards to it.
    """
    from drivers.errors import DriverError
    from drivers.probe.philtec import PhiltecCalibration

    path = Path(path)
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            from ..setupfile import load_setup
            c = load_setup(path)[0].sensor.calibration
            return PhiltecCalibration(c.gap_m, c.volts, c.side), f"calibration in {path}"
        gap, volts, side = _table(_text(path), path)
        return PhiltecCalibration(gap, volts, side), f"calibration {path}"
    except DriverError as exc:
        raise UserError(f"{path}: {exc}") from None


def _text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise UserError(f"{path}: calibration sheet not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read the calibration sheet ({exc})") from None


_GAP_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "mil": 25.4e-6, "mils": 25.4e-6, "in": 25.4e-3}


def _table(text: str, path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    import csv
    import re

    rows = [[c.strip() for c in r] for r in csv.reader(text.splitlines()) if any(c.strip() for c in r)]
    side: str | None = None
    scale = 1.0
    gaps: list[float] = []
    volts: list[float] = []
    for i, row in enumerate(rows, start=1):
        if row[0].lower() == "side":
            side = row[1].lower() if len(row) > 1 else ""
            continue
        try:
            g, v = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            if gaps:
                raise UserError(f"{path}, row {i}: {row!r} is not a gap and a voltage") from None
            m = re.search(r"[\[(]\s*([^\])]+?)\s*[\])]", row[0])
            if m:
                unit = m.group(1)
                if unit not in _GAP_UNITS:
                    raise UserError(f"{path}, row {i}: gap unit '{unit}' is not one of {', '.join(_GAP_UNITS)}")
                scale = _GAP_UNITS[unit]
            continue
        gaps.append(g * scale)
        volts.append(v)
    if len(gaps) < 4:
        raise UserError(f"{path}: {len(gaps)} calibration points; a sheet needs at least 4 (gap, volts) rows")
    g_m, v_v = np.array(gaps), np.array(volts)
    if side is None:
        d = np.diff(v_v)
        side = "near" if (d > 0).all() else "far" if (d < 0).all() else ""
        if not side:
            raise UserError(f"{path}: the sheet has both sides of the probe's peak; add a row 'side,near' or "
                            f"'side,far' for the side the probe works on")
    if side not in ("near", "far"):
        raise UserError(f"{path}: side {side!r} must be 'near' or 'far'")
    return g_m, v_v, side
