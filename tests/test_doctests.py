"""Every docstring example in fpse_lab and drivers runs and prints what it says (the public
API's numpydoc Examples among them), from the repository root as the README's commands do."""

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _modules() -> list[str]:
    names = []
    for package in ("fpse_lab", "drivers"):
        pkg = importlib.import_module(package)
        names.append(package)
        names += [m.name for m in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}.")]
    return sorted(names)


def _with_examples(name: str) -> bool:
    source = Path(importlib.util.find_spec(name).origin)
    return ">>>" in source.read_text(encoding="utf-8")


MODULES = [m for m in _modules() if _with_examples(m)]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    out: list[str] = []
    for test in doctest.DocTestFinder().find(module, name):
        runner.run(test, out=out.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, "".join(out)


def test_the_public_api_has_examples_to_run():
    assert {"fpse_lab.app.identify", "fpse_lab.app.lab", "fpse_lab.app.stability"} <= set(MODULES)
