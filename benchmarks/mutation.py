"""Mutation testing of the modules issue 11 names, each against its own tests (mutmut 3).

    python benchmarks/mutation.py [controller writer decay setupfile] [--max-children N] [--fresh] [--survivors]

For every module of ``[tool.mutmut] only_mutate`` in pyproject.toml (or those named), runs
``mutmut run`` with only that module mutated and only its own tests selected
(``[tool.fpse_lab.mutation]``), in ``mutants/<module>/``. mutmut keeps its results there: a second
run tests only the functions (or tests) that changed since; ``--fresh`` starts over. Then prints per
module the mutants, killed (timeouts included), survived, without a test, and the kill rate,
mutmut's own score (killed + timeout) / (mutants - skipped). Goal: >= 90 % on each.
``--survivors`` prints the diff of every surviving mutant.

mutmut 3 deletes no statements and leaves decorated functions (pydantic validators, properties)
alone, so the survivors issue 11 names that are of that kind are written out below as
``NAMED`` edits: each is applied to a copy of the tree and the module's tests are run against it;
each must make them fail. An edit whose text is no longer in the module is reported, not run.
Mutants left alive on purpose (equivalent ones) are listed in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "benchmarks" / "out"

# Run in a child process: mutmut's configuration for one module, then `mutmut run`.
RUN_ONE = """
import dataclasses, sys
from pathlib import Path
import mutmut.configuration as mc
module, folder, n, *tests = sys.argv[1:]
mc._config = dataclasses.replace(
    mc._load_config(), only_mutate=[module], pytest_add_cli_args_test_selection=tests,
    mutants_dir=Path(folder), log_file_path=str(Path(folder) / "mutmut-debug.log"),
    resolved_mutated_source_paths=[(Path.cwd() / folder / p).resolve() for p in mc._load_config().source_paths])
from mutmut.__main__ import cli
cli(["run", "--max-children", n])
"""

# (module, what the issue names, text in the module, what it becomes)
NAMED = [
    ("drivers/tec/controller.py", "__exit__ does not call make_safe()",
     "        try:\n            self.make_safe()\n        finally:\n            self.close()",
     "        try:\n            pass\n        finally:\n            self.close()"),
    ("drivers/tec/controller.py", "__exit__ does not call close()",
     "        try:\n            self.make_safe()\n        finally:\n            self.close()",
     "        try:\n            self.make_safe()\n        finally:\n            pass"),
    ("drivers/tec/controller.py", "no finite-bound check (a NaN max_c switches the bound off)",
     "if bound is not None and not math.isfinite(bound):", "if False:"),
    ("fpse_lab/runs/writer.py", "to_json returns None",
     "    return dumps(obj)", "    return None"),
    ("fpse_lab/runs/writer.py", "the flush clock is not restarted (a flush on every document after the first interval)",
     "        self._last_flush = self._clock()\n        self._pending_bytes = 0", "        self._pending_bytes = 0"),
    ("fpse_lab/analysis/decay.py", "a fit that did not converge is returned as a result",
     "if not converged or not np.all(np.isfinite(theta)):", "if not np.all(np.isfinite(theta)):"),
    ("fpse_lab/analysis/decay.py", "the decrement's covariance without the shared extremum",
     "    C += np.diag(shared, 1) + np.diag(shared, -1)\n", ""),
    ("fpse_lab/analysis/decay.py", "no chi2/dof scaling of the decrement's covariance",
     "if dof > 0 and chi2_dof > 1.0:", "if False:"),
    ("fpse_lab/analysis/decay.py", "chi2/dof scaling also below 1 (stderr shrinks)",
     "if dof > 0 and chi2_dof > 1.0:", "if dof > 0:"),
    ("fpse_lab/setupfile.py", "no annulus validator",
     "if self.inner_diameter_m >= self.outer_diameter_m:", "if False:"),
    ("fpse_lab/setupfile.py", "annulus validator lets inner = outer through",
     "if self.inner_diameter_m >= self.outer_diameter_m:", "if self.inner_diameter_m > self.outer_diameter_m:"),
    ("fpse_lab/setupfile.py", "no min_c < max_c validator", "if self.min_c >= self.max_c:", "if False:"),
    ("fpse_lab/setupfile.py", "min_c = max_c accepted", "if self.min_c >= self.max_c:", "if self.min_c > self.max_c:"),
    ("fpse_lab/setupfile.py", "setpoint at min_c refused",
     "if not self.limits.min_c <= self.setpoint_c <= self.limits.max_c:",
     "if not self.limits.min_c < self.setpoint_c <= self.limits.max_c:"),
    ("fpse_lab/setupfile.py", "no setpoint-within-limits validator",
     "if not self.limits.min_c <= self.setpoint_c <= self.limits.max_c:", "if False:"),
    ("fpse_lab/setupfile.py", "setpoint at the margin's edge refused",
     "if self.setpoint_c > self.limits.max_c - self.setpoint_margin_c:",
     "if self.setpoint_c >= self.limits.max_c - self.setpoint_margin_c:"),
    ("fpse_lab/setupfile.py", "no setpoint-margin validator",
     "if self.setpoint_c > self.limits.max_c - self.setpoint_margin_c:", "if False:"),
    ("fpse_lab/setupfile.py", "profile targets not checked against the limits",
     "            if not lo <= t <= hi:", "            if False:"),
    ("fpse_lab/setupfile.py", "a ramp to max_c - margin refused",
     "            if not lo <= t <= hi:", "            if not lo <= t < hi:"),
    ("fpse_lab/setupfile.py", "the setpoint margin not applied to profiles",
     "    lo, hi = tec.limits.min_c, tec.limits.max_c - tec.setpoint_margin_c", "    lo, hi = tec.limits.min_c, tec.limits.max_c"),
    ("fpse_lab/setupfile.py", "a ramp at exactly 0.75 x max_rise refused",
     "step.rate_c_per_min > RAMP_RATE_MARGIN * rise:", "step.rate_c_per_min >= RAMP_RATE_MARGIN * rise:"),
    ("fpse_lab/setupfile.py", "calibration lengths not compared",
     "        if len(self.gap_m) != len(self.volts):", "        if False:"),
    ("fpse_lab/setupfile.py", "calibration file and points both accepted",
     "if self.file is not None and (self.gap_m or self.volts):", "if False:"),
    ("fpse_lab/setupfile.py", "positive fields accept 0", "Positive = Annotated[float, Field(gt=0)]",
     "Positive = Annotated[float, Field(ge=0)]"),
    ("fpse_lab/setupfile.py", "non-negative fields accept negatives", "NonNegative = Annotated[float, Field(ge=0)]",
     "NonNegative = float"),
]


def default_ctrl_c() -> None:
    """In the child: Ctrl-C as Python sets it up (a background job starts with SIGINT ignored,
    and the writer's tests of held signals need it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def settings() -> tuple[list[str], dict[str, list[str]]]:
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]
    modules = tool["mutmut"]["only_mutate"]
    tests = tool["fpse_lab"]["mutation"]
    missing = [m for m in modules if m not in tests]
    if missing:
        sys.exit(f"error: pyproject.toml [tool.fpse_lab.mutation] names no tests for {', '.join(missing)}")
    return modules, tests


def short(module: str) -> str:
    return Path(module).stem


def existing_tests(module: str, tests: dict[str, list[str]]) -> list[str]:
    present = [t for t in tests[module] if (ROOT / t).exists()]
    for t in tests[module]:
        if t not in present:
            print(f"note: {t} is not in this tree; {module} runs without it")
    return present


def sync_unmutated(folder: Path, module: str, source_paths: list[str]) -> None:
    """mutmut copies the source tree once; bring every module it does not mutate up to date."""
    for top in source_paths:
        for src in (ROOT / top).rglob("*.py"):
            rel = src.relative_to(ROOT)
            dst = folder / rel
            if str(rel) != module and dst.exists() and not filecmp.cmp(src, dst, shallow=False):
                shutil.copy2(src, dst)


def run_module(module: str, tests: list[str], max_children: int, fresh: bool) -> dict:
    folder = Path("mutants") / short(module)
    if fresh and (ROOT / folder).exists():
        shutil.rmtree(ROOT / folder)
    source_paths = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]["source_paths"]
    sync_unmutated(ROOT / folder, module, source_paths)
    LOGS.mkdir(parents=True, exist_ok=True)
    log = LOGS / f"mutation-{short(module)}.log"
    start = time.monotonic()
    with open(log, "w") as out:
        code = subprocess.call([sys.executable, "-c", RUN_ONE, module, str(folder), str(max_children), *tests],
                               cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, preexec_fn=default_ctrl_c)
    elapsed = time.monotonic() - start
    if code != 0:
        sys.exit(f"error: mutmut run for {module} ended with exit code {code}; see {log}")
    from mutmut.stats import status_by_exit_code

    meta = json.loads((ROOT / folder / (module + ".meta")).read_text())
    status = {key: status_by_exit_code[code] for key, code in meta["exit_code_by_key"].items()}
    counts = {s: sum(1 for v in status.values() if v == s) for s in set(status.values())}
    tested = len(status) - counts.get("skipped", 0)
    killed = counts.get("killed", 0) + counts.get("timeout", 0)
    return {"module": module, "folder": folder, "status": status, "counts": counts, "elapsed_s": elapsed,
            "rate": killed / tested if tested else float("nan"), "killed": killed, "tested": tested}


def print_survivors(result: dict) -> None:
    import dataclasses

    import mutmut.configuration as mc
    from mutmut.mutation.diff_apply import get_diff_for_mutant

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        folder = result["folder"]
        mc._config = dataclasses.replace(mc._load_config(), only_mutate=[result["module"]], mutants_dir=folder)
        for key, status in result["status"].items():
            if status in ("survived", "no tests"):
                diff = get_diff_for_mutant(key, path=Path(result["module"]))
                changed = [line for line in diff.splitlines()
                           if line[:1] in "+-" and not line.startswith(("+++", "---"))]
                print(f"  {key} [{status}]")
                print("\n".join("      " + line for line in changed))
    finally:
        os.chdir(cwd)
        mc._config = None


def run_named(modules: list[str], tests: dict[str, list[str]]) -> list[tuple[str, str, str]]:
    """Each NAMED edit on a copy of the tree, against the module's tests: 'killed', 'SURVIVED' or 'n/a'."""
    results = []
    with tempfile.TemporaryDirectory(prefix="fpse-mutant-") as tmp:
        copy = Path(tmp)
        for name in ("fpse_lab", "drivers", "tests", "configs"):
            shutil.copytree(ROOT / name, copy / name, ignore=shutil.ignore_patterns("__pycache__", ".hypothesis"))
        shutil.copy2(ROOT / "pyproject.toml", copy / "pyproject.toml")
        env = {**os.environ, "PYTHONPATH": str(copy)}
        own = {module: [t for t in tests[module] if (ROOT / t).exists()] for module in modules}

        def pytest(module: str) -> int:
            return subprocess.call([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *own[module]],
                                   cwd=copy, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   timeout=600, preexec_fn=default_ctrl_c)

        clean = {module: pytest(module) == 0 for module in modules if own.get(module)}
        for module, what, old, new in NAMED:
            if not own.get(module):
                continue
            source = (ROOT / module).read_text()
            if not clean[module]:
                results.append((module, what, "n/a (its tests fail without a mutant)"))
                continue
            if source.count(old) != 1:
                results.append((module, what, "n/a (text not in the module)"))
                continue
            (copy / module).write_text(source.replace(old, new))
            try:
                code = pytest(module)
                verdict = {0: "SURVIVED", 1: "killed"}.get(code, f"error (pytest exit code {code})")
            except subprocess.TimeoutExpired:
                verdict = "killed (timeout)"
            finally:
                (copy / module).write_text(source)
            results.append((module, what, verdict))
    return results


def main() -> None:
    modules, tests = settings()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("only", nargs="*", metavar="MODULE", help=f"of {', '.join(short(m) for m in modules)}")
    parser.add_argument("--max-children", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--fresh", action="store_true", help="forget mutmut's cached results")
    parser.add_argument("--survivors", action="store_true", help="print every surviving mutant")
    parser.add_argument("--no-named", action="store_true", help="skip the named (hand-written) mutants")
    args = parser.parse_args()
    unknown = set(args.only) - {short(m) for m in modules}
    if unknown:
        parser.error(f"unknown module(s) {', '.join(sorted(unknown))}")
    chosen = [m for m in modules if not args.only or short(m) in args.only]

    results = []
    for module in chosen:
        present = existing_tests(module, tests)
        if not present:
            print(f"{module}: none of its tests is in this tree; skipped")
            continue
        print(f"{module}: mutmut against {' '.join(present)} ...", flush=True)
        result = run_module(module, present, args.max_children, args.fresh)
        results.append(result)
        if args.survivors:
            print_survivors(result)

    print(f"\n{'module':30s} {'mutants':>8s} {'killed':>7s} {'survived':>9s} {'no test':>8s} {'kill rate':>10s} {'time':>7s}")
    for r in results:
        c = r["counts"]
        print(f"{r['module']:30s} {r['tested']:8d} {r['killed']:7d} {c.get('survived', 0):9d} "
              f"{c.get('no tests', 0):8d} {100 * r['rate']:9.1f}% {r['elapsed_s']:6.0f}s")
    if not args.no_named:
        print("\nnamed mutants (issue 11) that mutmut 3 does not generate:")
        for module, what, verdict in run_named(chosen, tests):
            print(f"  {verdict:10s} {short(module)}: {what}")


if __name__ == "__main__":
    main()
