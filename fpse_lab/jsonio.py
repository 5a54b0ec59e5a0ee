"""The one JSON serializer of the project: results, event details, metadata and ``--json``.

``plain(obj)`` turns anything the project produces into strict JSON values: NaN and
infinity become ``None`` (JSON has no NaN), numpy scalars and arrays become Python numbers
and lists, dataclasses their fields (or their own ``to_dict()`` when they have one), paths
strings, tuples and sets lists. ``dumps(obj)`` is ``json.dumps(plain(obj))`` with
``allow_nan=False``, so a stray NaN can never produce invalid JSON.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

import numpy as np


def finite_or_none(value: Any) -> float | None:
    """A float for JSON, or None for NaN, infinity and None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def plain(obj: Any) -> Any:
    """``obj`` as plain, strict JSON values (see module docstring)."""
    # the built-in types a result is mostly made of (tens of thousands of values in a long
    # run's --json), by their exact type first: the same values as the checks below
    kind = type(obj)
    if kind is float:
        return obj if math.isfinite(obj) else None
    if kind is str or kind is int or kind is bool or obj is None:
        return obj
    if kind is dict:
        return {k if type(k) is str else str(k): plain(v) for k, v in obj.items()}
    if kind is list:
        return [plain(v) for v in obj]
    if isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)) and not isinstance(obj, enum.Enum):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return finite_or_none(obj)
    if isinstance(obj, (complex, np.complexfloating)):
        return {"re": finite_or_none(obj.real), "im": finite_or_none(obj.imag)}
    if isinstance(obj, Mapping):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [plain(v) for v in obj.tolist()]
    if isinstance(obj, enum.Enum):
        return plain(obj.value)
    if isinstance(obj, PurePath):
        return str(obj)
    to_dict = getattr(obj, "to_dict", None)
    if callable(to_dict):
        return plain(to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def dumps(obj: Any, indent: int | None = None) -> str:
    """Strict JSON text of ``obj`` (NaN/inf as null, numpy and dataclasses allowed), UTF-8 kept."""
    return json.dumps(plain(obj), indent=indent, allow_nan=False, ensure_ascii=False)
