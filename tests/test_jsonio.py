"""The one JSON serializer (fpse_lab.jsonio): strict JSON for everything the project produces."""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fpse_lab.jsonio import dumps, finite_or_none, plain


@dataclass(frozen=True)
class Point:
    x: float
    tags: tuple


class WithToDict:
    def to_dict(self):
        return {"a": np.float32(1.5), "b": [math.nan]}


def test_every_kind_of_value_becomes_plain_json():
    value = {
        "nan": math.nan, "inf": -math.inf, "np_nan": np.float64("nan"), "int": np.int16(-3), "bool": np.bool_(True),
        "float": np.float32(0.25), "array": np.array([[1.0, np.inf], [2.0, 3.0]]), "path": Path("/tmp/x.h5"),
        "tuple": (1, "a"), "set": {2}, "complex": 1 + 2j, "dataclass": Point(np.float64(2.0), (math.inf,)),
        "object": WithToDict(), 7: None,
    }
    out = plain(value)
    assert out == {
        "nan": None, "inf": None, "np_nan": None, "int": -3, "bool": True, "float": 0.25,
        "array": [[1.0, None], [2.0, 3.0]], "path": "/tmp/x.h5", "tuple": [1, "a"], "set": [2],
        "complex": {"re": 1.0, "im": 2.0}, "dataclass": {"x": 2.0, "tags": [None]},
        "object": {"a": 1.5, "b": [None]}, "7": None,
    }
    assert type(out["int"]) is int and type(out["bool"]) is bool and type(out["float"]) is float
    assert json.loads(dumps(value)) == out  # strict: dumps never writes NaN or Infinity


def test_unknown_types_are_an_error_not_silence():
    with pytest.raises(TypeError, match="object is not JSON serialisable"):
        plain(object())


@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(), inner, max_size=4),
                    max_leaves=20))
def test_any_nested_value_dumps_as_strict_json(value):
    def no_constants(name):
        raise AssertionError(f"{name} in strict JSON")

    back = json.loads(dumps(value), parse_constant=no_constants)  # no NaN / Infinity anywhere
    assert json.loads(dumps(back)) == back  # a fixed point: plain of plain JSON is itself


@pytest.mark.parametrize("value, expected", [(None, None), (1, 1.0), (np.float32(2.5), 2.5), (math.nan, None),
                                             (math.inf, None), (-math.inf, None), ("3", 3.0)])
def test_finite_or_none(value, expected):
    assert finite_or_none(value) == expected
