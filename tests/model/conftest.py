"""The lab setups' engines, shared by the model tests."""

from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import pytest

from fpse_lab.model import engine
from fpse_lab.setupfile import load_setup

CONFIGS = Path(__file__).parents[2] / "configs"


@lru_cache(maxsize=None)
def _base(name: str) -> engine.EngineParams:
    return engine.engine_params(load_setup(CONFIGS / f"{name}.yaml")[0].engine)


@pytest.fixture
def params():
    """``params(name="config2", **changes)``: a setup's EngineParams with fields replaced."""
    def make(name: str = "config2", **changes) -> engine.EngineParams:
        return replace(_base(name), **changes)
    return make
