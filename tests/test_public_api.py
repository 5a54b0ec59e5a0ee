"""The public API (`import fpse_lab as fl`): every name resolves, is documented in numpydoc
style, and type-checks with mypy as configured in pyproject.toml (its doctests run with the
suite: `--doctest-modules` in pyproject.toml)."""

import ast
import inspect
from pathlib import Path

import pytest

import fpse_lab as fl

ROOT = Path(__file__).parents[1]
NAMES = [n for n in fl.__all__ if n not in ("__version__", "plots")]


def test_every_public_name_resolves_and_the_static_view_matches():
    for name in NAMES:
        assert getattr(fl, name) is not None
    tree = ast.parse((ROOT / "fpse_lab" / "__init__.py").read_text())
    typed = {alias.asname or alias.name for node in ast.walk(tree) if isinstance(node, ast.If)
             for stmt in node.body if isinstance(stmt, ast.ImportFrom) for alias in stmt.names}
    assert typed == set(NAMES)  # what type checkers see is what __getattr__ gives
    with pytest.raises(AttributeError):
        fl.no_such_name  # noqa: B018
    assert {"identify_report", "fit_figure", "stability_figure", "summary_figure"} <= set(dir(fl.plots))


@pytest.mark.parametrize("name", NAMES)
def test_public_names_have_numpydoc_docstrings_with_examples(name):
    obj = getattr(fl, name)
    doc = inspect.getdoc(obj) or ""
    assert "Examples\n--------" in doc, f"fl.{name} has no Examples section"
    if inspect.isfunction(obj):
        params = [p for p in inspect.signature(obj).parameters]
        if params:
            assert "Parameters\n----------" in doc, f"fl.{name} documents no Parameters"
        assert "Returns\n-------" in doc, f"fl.{name} documents no Returns"
        assert "Raises\n------" in doc, f"fl.{name} documents no Raises"
    elif dataclass_fields(obj):
        assert "Attributes\n----------" in doc or "Parameters\n----------" in doc, f"fl.{name} documents no fields"


def dataclass_fields(obj) -> tuple:
    return getattr(obj, "__dataclass_fields__", ()) and tuple(obj.__dataclass_fields__)


def test_the_public_api_type_checks(mypy_run):
    out, code = mypy_run()
    assert code == 0, out
