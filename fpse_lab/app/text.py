"""One number style for every report the application prints.

A value with its standard error is written ``0.20952 ± 0.00022``: the error to two significant
digits and the value to the same decimal place (``PM`` is the one plus-minus sign). A value
without an error gets ``digits`` significant digits. Lengths are reported in one unit, mm
(``LENGTH_UNIT``), whatever unit a channel was recorded in; a dimensionless number has no unit
(never ``1``); temperatures are in °C.
"""

from __future__ import annotations

import math

PM = "±"
LENGTH_UNIT = "mm"
_TO_MM = {"m": 1e3, "mm": 1.0, "um": 1e-3, "µm": 1e-3, "μm": 1e-3, "in": 25.4, "mil": 25.4e-3}
_UNIT_NAMES = {"degC": "°C", "1": "", "": ""}


def is_length(units: str) -> bool:
    return (units or "").strip() in _TO_MM


def display_scale(units: str) -> tuple[float, str]:
    """(factor, unit) that show a quantity recorded in ``units``: lengths in mm, others as they are."""
    u = (units or "").strip()
    if u in _TO_MM:
        return _TO_MM[u], LENGTH_UNIT
    return 1.0, _UNIT_NAMES.get(u, u)


def num(value, digits: int = 5) -> str:
    """``value`` to ``digits`` significant digits; ``n/a`` for None or NaN."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}"


def pm(value, stderr, digits: int = 5) -> str:
    """``value ± stderr`` with the error to two significant digits and the value to its decimal."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if stderr is None or not math.isfinite(stderr) or stderr <= 0:
        return num(value, digits)
    exponent = math.floor(math.log10(stderr)) - 1  # the decimal place of the error's second digit
    if -12 <= exponent <= 0 and abs(value) < 1e9:
        decimals = -exponent
        return f"{value:.{decimals}f} {PM} {stderr:.{decimals}f}"
    if 0 < exponent <= 8 and abs(value) < 1e9:
        return f"{round(value, -exponent):.0f} {PM} {round(stderr, -exponent):.0f}"
    return f"{value:.{max(2, digits)}g} {PM} {stderr:.2g}"


def with_unit(text: str, unit: str) -> str:
    """``text unit``, or ``text`` alone for a dimensionless quantity."""
    unit = _UNIT_NAMES.get(unit, unit)
    return f"{text} {unit}" if unit else text


def quantity(value, stderr, units: str, digits: int = 5) -> str:
    """A value (and error) recorded in ``units``, shown in the report's unit (lengths in mm)."""
    k, unit = display_scale(units)
    v = None if value is None else value * k
    se = None if stderr is None else stderr * k
    return with_unit(pm(v, se, digits), unit)
