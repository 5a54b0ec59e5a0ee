"""The layers of docs/ARCHITECTURE.md import only downward.

Every ``import`` of every module (lazy imports inside functions included, ``TYPE_CHECKING``
blocks excluded: they name types, they load nothing) is resolved to the project part it
reaches, and checked against the parts its own layer may use. A new module that reaches up
(analysis opening a run file, a driver importing the application) fails here, naming the line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]

# part -> the project parts it may import (itself always); third-party packages it must not
ALLOWED = {
    "drivers": set(),
    "errors": set(),
    "defaults": set(),
    "jsonio": set(),
    "parameters": set(),
    "model": {"parameters"},
    "analysis": {"model", "parameters", "jsonio", "version"},
    "setupfile": {"errors", "defaults", "parameters", "model", "drivers"},  # it builds EngineParams and the sensors
    "runs": {"errors", "jsonio", "analysis", "version"},
    "acquire": {"drivers", "errors", "defaults", "jsonio", "parameters", "model", "setupfile", "runs", "version"},
    # app and plots are one layer: plots draw app's result objects, app saves plots' figures
    "app": {"drivers", "errors", "jsonio", "parameters", "model", "analysis", "setupfile", "runs", "acquire", "plots",
            "version"},
    "plots": {"errors", "jsonio", "parameters", "model", "analysis", "runs", "app", "version"},
    # the command line calls app; from the layers below only the error types it reports
    "cli": {"app", "plots", "errors", "defaults", "jsonio", "drivers.errors", "version"},
}
FORBIDDEN_THIRD_PARTY = {
    "model": {"h5py", "pydantic", "yaml", "matplotlib", "serial", "pyvisa"},
    "analysis": {"h5py", "pydantic", "yaml", "matplotlib", "serial", "pyvisa"},
    "drivers": {"h5py", "matplotlib", "pydantic", "yaml"},
}


def part_of(path: Path) -> str:
    rel = path.relative_to(ROOT)
    if rel.parts[0] == "drivers":
        return "drivers"
    name = rel.parts[1]
    return name[:-3] if name.endswith(".py") else name


def module_name(path: Path) -> list[str]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports(path: Path):
    """(line, absolute dotted name, imported names) of every import in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_checking_lines(tree)
    package = module_name(path) if path.name == "__init__.py" else module_name(path)[:-1]
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            name = ".".join(base + ([node.module] if node.module else []))
            yield node.lineno, name, tuple(a.name for a in node.names)


def target(name: str, names: tuple) -> str | None:
    """The project part an import reaches, or None for the standard library and third parties."""
    parts = name.split(".")
    if parts[0] == "drivers":
        return "drivers.errors" if parts[:2] == ["drivers", "errors"] else "drivers"
    if parts[0] != "fpse_lab":
        return None
    if len(parts) == 1:  # from fpse_lab import __version__ / a submodule
        if set(names) <= {"__version__"}:
            return "version"
        return names[0] if len(names) == 1 else "fpse_lab"
    return parts[1]


SOURCES = sorted((ROOT / "fpse_lab").rglob("*.py")) + sorted((ROOT / "drivers").rglob("*.py"))
LAYERED = [p for p in SOURCES if part_of(p) in ALLOWED]


def test_every_part_has_a_layer():
    top = {part_of(p) for p in SOURCES} - {"__init__", "__main__"}
    assert top <= set(ALLOWED), f"parts without a layer rule: {sorted(top - set(ALLOWED))}"


@pytest.mark.parametrize("path", LAYERED, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_go_only_downward(path):
    own = part_of(path)
    allowed = ALLOWED[own] | {own}
    if own == "drivers":
        allowed |= {"drivers.errors"}
    bad = []
    for line, name, names in imports(path):
        reached = target(name, names)
        top = name.split(".")[0]
        if reached is not None and reached not in allowed and not (reached == "drivers.errors" and "drivers" in allowed):
            bad.append(f"{path.relative_to(ROOT)}:{line}: {own} imports {name} ({reached})")
        if top in FORBIDDEN_THIRD_PARTY.get(own, ()):
            bad.append(f"{path.relative_to(ROOT)}:{line}: {own} imports {top}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_an_upward_import():
    """The rule can fail: a relative import from analysis up to runs resolves to "runs", which
    analysis may not import; ``from fpse_lab import __version__`` resolves to the version only."""
    package = module_name(ROOT / "fpse_lab" / "analysis" / "identify.py")[:-1]
    node = ast.parse("from ..runs.reader import open_run\n").body[0]
    name = ".".join(package[: len(package) - node.level + 1] + [node.module])
    assert name == "fpse_lab.runs.reader" and target(name, ()) == "runs" and "runs" not in ALLOWED["analysis"]
    assert target("fpse_lab", ("__version__",)) == "version" and target("drivers.errors", ()) == "drivers.errors"
