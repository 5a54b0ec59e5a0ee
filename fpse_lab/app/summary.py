"""``fl.summary``: every decay of one or many runs against the hot-end temperature, grouped by
temperature step, and the measured onset of self-oscillation beside the model's prediction.

Rows: one per decay (and one per growing or sustained oscillation) of every identified channel.
Steps: a sweep run's ``sweep_point`` events (``{"index", "setpoint_c", "plucks"}``, emitted when
each temperature becomes stable) group its rows by the latest such event before them; rows of
runs without them are clustered by their hot-end temperature. Each step has the weighted means
of zeta and f_n with their errors (scaled by sqrt(chi2/dof) when the decays scatter more than
their errors). The onset is ``fpse_lab.analysis.onset.measured_onset`` of the steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import UserError
from ..jsonio import plain
from .identify import identify
from .results import IdentifyResult
from .runs import Run, expand_inputs, open_run

SWEEP_EVENT = "sweep_point"
CLUSTER_MIN_C = 2.0  # steps without events: a new step where the hot end differs by more than this


@dataclass(frozen=True, eq=False)
class SummaryResult:
    """Rows, steps, measured and predicted onset (``to_dict()`` is ``summary --json``).

    Attributes
    ----------
    rows : tuple of dict
        ``run``, ``source``, ``channel``, ``segment``, ``time_s``, ``hot_end_c``, ``zeta``,
        ``zeta_stderr``, ``fn_hz``, ``fn_stderr_hz``, ``regime``, ``step``.
    steps : tuple of dict
        ``index``, ``setpoint_c``, ``hot_end_c``, ``n_decays``, weighted ``zeta`` ± ``zeta_stderr``
        and ``fn_hz`` ± ``fn_stderr_hz``, ``self_oscillating``; ``model_zeta`` and ``model_fn_hz``:
        the linearised engine of the run's setup at the step's hot end (None without a setup).
    onset : dict
        ``hot_end_c``, ``ci_c``, ``method``, ``reached``, ``statement``.
    model_onset_c : float or None
        The engine model's onset for the (first) run's setup; None when it never self-oscillates
        or no setup is known (``model_onset_note`` says which). ``to_dict()["model_curve"]`` holds
        the linearised model's zeta and f_n over the measured range (the figure draws it).
    """

    rows: tuple
    steps: tuple
    onset: Mapping[str, Any]
    model_onset_c: float | None
    data: Mapping[str, Any] = field(repr=False)

    def to_dict(self) -> dict:
        return plain(self.data)  # a fresh copy, in strict JSON values

    def text(self) -> str:
        from .summary_text import format_summary
        return format_summary(self)


def summary(*inputs, calibration=None, sensitivity_v_per_m: float | None = None) -> SummaryResult:
    """Summarise the decays of runs and CSV exports against the hot-end temperature.

    Parameters
    ----------
    *inputs : str, path-like, Run or IdentifyResult (or lists of them)
        Run files, CSV exports, folders or glob patterns (or already identified results).
    calibration, sensitivity_v_per_m
        As for ``identify``: convert voltage channels to displacement.

    Returns
    -------
    SummaryResult

    Raises
    ------
    UserError
        No input, or none that could be read or identified (the message names each).

    Examples
    --------
    >>> import fpse_lab as fl
    >>> s = fl.summary("data/sweep.h5")                      # doctest: +SKIP
    >>> s.onset["reached"], s.onset["ci_c"], s.model_onset_c  # doctest: +SKIP
    (False, [315.0, None], None)
    """
    flat = [x for item in inputs for x in (item if isinstance(item, (list, tuple)) else (item,))]  # summary([a, b]) too
    results, errors, setups = _results(flat, calibration, sensitivity_v_per_m)
    if not results:
        raise UserError("; ".join(errors) if errors else "summary needs at least one run or CSV export")
    rows, events = [], {}
    for result, sweep in results:
        rows += _rows(result)
        events[result.source] = sweep
    _assign_steps(rows, events)
    steps = _steps(rows)
    onset = _onset(steps)
    model_onset, note = model_onset_c(setups[0] if setups else None)
    curve = model_curve(setups[0] if setups else None, [st["hot_end_c"] for st in steps])
    for st, at in zip(steps, curve.pop("at") if curve else [None] * len(steps)):
        st["model_zeta"], st["model_fn_hz"] = at or (None, None)  # the model at the step's measured hot end
    data = {"sources": [r.source for r, _ in results], "errors": errors,
            "setup_name": setups[0].name if setups else results[0][0].setup_name, "rows": rows, "steps": steps,
            "onset": onset, "model_onset_c": model_onset, "model_onset_note": note, "model_curve": curve}
    return SummaryResult(tuple(rows), tuple(steps), onset, model_onset, data=data)


def model_onset_c(setup) -> tuple[float | None, str]:
    """The model's predicted onset (°C) for ``setup``: ``fl.stability(setup).onset_c``, the one
    place the summary asks the model. (None, why) when there is no setup or no prediction."""
    if setup is None:
        return None, "no setup stored with the input (a CSV export), so no model prediction"
    import fpse_lab

    stability = getattr(fpse_lab, "stability", None)
    if stability is None:
        return None, "the engine model's stability analysis (fl.stability) is not available in this version"
    onset = stability(setup).onset_c
    if onset is None:
        return None, f"the engine model of setup {setup.name} never self-oscillates over the hot-end range"
    return float(onset), f"engine model of setup {setup.name} (fl.stability)"


def model_curve(setup, temperatures_c, points: int = 41) -> dict | None:
    """The linearised engine's piston mode over the measured hot-end range (a tenth beyond each
    end) and at each of ``temperatures_c`` (``ModeCurves`` of ``fl.stability``, the one place
    the modes are followed over the hot end): ``{"hot_end_c", "zeta", "fn_hz", "source",
    "at": [(zeta, fn_hz) or None per temperature]}``, or None without a setup or temperatures."""
    from ..model import linear
    from ..model.engine import engine_params
    from .stability import CELSIUS, ModeCurves

    temps = [t for t in temperatures_c if t is not None and math.isfinite(t)]
    if setup is None or not temps:
        return None
    p = engine_params(setup.engine)

    def piston(values) -> tuple[list, list]:
        c = ModeCurves.of("hot_temperature_c", "C", values,
                          lambda t: linear.modes(p.with_hot_temperature(float(t) + CELSIUS)))
        return c.damping_ratio["piston"].tolist(), c.natural_frequency_hz["piston"].tolist()

    lo, hi = min(temps), max(temps)
    pad = 0.1 * max(hi - lo, 10.0)
    grid = np.linspace(lo - pad, hi + pad, points)
    zeta, fn = piston(grid)
    keep = [i for i, z in enumerate(zeta) if math.isfinite(z)]
    if not keep:
        return None
    finite = [t is not None and math.isfinite(t) for t in temperatures_c]
    at_z, at_f = piston([t for t, ok in zip(temperatures_c, finite) if ok])
    found = iter(zip(at_z, at_f))
    at = [next(found) if ok else None for ok in finite]
    return {"hot_end_c": [float(grid[i]) for i in keep], "zeta": [zeta[i] for i in keep],
            "fn_hz": [fn[i] for i in keep],
            "source": f"linearised engine model of setup {setup.name} (piston mode)",
            "at": [a if a is not None and math.isfinite(a[0]) else None for a in at]}


def _results(inputs, calibration, sensitivity) -> tuple[list, list[str], list]:
    """[(IdentifyResult, sweep_point events)], errors, setups (in input order)."""
    out: list = []
    errors: list[str] = []
    setups: list = []
    paths: list[Path] = []
    for item in inputs:
        if isinstance(item, IdentifyResult):
            sweep = []
            if item.source and Path(item.source).is_file():  # its run's events and setup
                with open_run(item.source) as run:
                    sweep = _sweep(run.events)
                    _add_setup(setups, run)
            out.append((item, sweep))
        elif isinstance(item, Run):
            out.append((identify(item, calibration=calibration, sensitivity_v_per_m=sensitivity),
                        _sweep(item.events)))
            _add_setup(setups, item)
        else:
            files, problems = expand_inputs([item])
            errors += problems
            paths += files
    for path in paths:
        try:
            with open_run(path) as run:
                result = identify(run, calibration=calibration, sensitivity_v_per_m=sensitivity)
                out.append((result, _sweep(run.events)))
                _add_setup(setups, run)
        except UserError as exc:
            errors.append(str(exc))
            continue
        errors += [f"{result.source}: {result.channels[n].error}" for n in result.failed]
    return out, errors, setups


def _add_setup(setups: list, run: Run) -> None:
    if run.setup_text is not None and not setups:
        setups.append(run.setup)


def _sweep(events) -> list:
    return sorted((e for e in events if e.kind == SWEEP_EVENT), key=lambda e: e.time_s)


def _rows(result: IdentifyResult) -> list[dict]:
    """One row per decay and per growing / sustained oscillation of every identified channel."""
    rows = []
    for name, ch in result.channels.items():
        if not ch.ok:
            continue
        for seg in ch.segments:
            base = {"run": result.run_name, "source": result.source, "channel": name, "segment": seg.index,
                    "units": ch.units}
            if seg.decay is not None:
                d = seg.decay
                rows.append({**base, "time_s": d.t_start_s, "t_end_s": d.t_end_s, "hot_end_c": d.hot_end_c,
                             "hot_end_spread_c": d.hot_end_spread_c, "zeta": d.zeta, "zeta_stderr": d.zeta_stderr,
                             "fn_hz": d.fn_hz, "fn_stderr_hz": d.fn_stderr_hz, "regime": "decay",
                             "method": d.method})
            elif seg.oscillation is not None:
                rows.append({**base, "time_s": seg.start_s, "t_end_s": seg.stop_s,
                             "hot_end_c": seg.data.get("hot_end_c"),
                             "hot_end_spread_c": seg.data.get("hot_end_spread_c"),
                             **_growth_zeta(seg.oscillation), "regime": seg.regime, "method": "oscillation fit"})
    return rows


def _growth_zeta(o) -> dict:
    """A growing oscillation's damping ratio (negative): zeta = -r / w_n with w_n^2 = w_d^2 + r^2;
    a sustained one (limit cycle) has none (its amplitude is set by the nonlinearity)."""
    f, r, se_r = o.frequency_hz, o.growth_rate_per_s, o.growth_rate_stderr_per_s
    if o.regime != "growing" or f is None or r is None:
        return {"zeta": None, "zeta_stderr": None, "fn_hz": f, "fn_stderr_hz": o.frequency_stderr_hz}
    wn = math.hypot(2 * math.pi * f, r)
    return {"zeta": -r / wn, "zeta_stderr": se_r / wn if se_r is not None else None, "fn_hz": wn / (2 * math.pi),
            "fn_stderr_hz": o.frequency_stderr_hz}


def _assign_steps(rows: list[dict], events: Mapping[str, list]) -> None:
    """``step`` (and ``setpoint_c``) of every row: from the latest sweep_point event before it, or by
    clustering the hot-end temperatures of the rows of runs without such events."""
    keys: dict = {}
    free = []
    for row in rows:
        sweep = events.get(row["source"]) or []
        before = [e for e in sweep if e.time_s <= (row["time_s"] or 0.0)]
        if sweep:
            e = before[-1] if before else None
            row["setpoint_c"] = e.detail.get("setpoint_c") if e else None
            row["step_key"] = (row["source"], e.detail.get("index") if e else None)
        else:
            row["setpoint_c"] = None
            free.append(row)
    temps = sorted((r["hot_end_c"], i) for i, r in enumerate(free) if r["hot_end_c"] is not None)
    spreads = [r["hot_end_spread_c"] for r in free if r.get("hot_end_spread_c") is not None]
    tol = max(CLUSTER_MIN_C, 3 * float(np.median(spreads)) if spreads else 0.0)
    cluster, last = -1, None
    for temp, i in temps:
        if last is None or temp - last > tol:
            cluster += 1
        free[i]["step_key"] = ("cluster", cluster)
        last = temp
    for r in free:
        r.setdefault("step_key", ("unknown temperature", None))
    ordered = sorted({r["step_key"] for r in rows}, key=lambda k: _step_temperature(rows, k))
    for index, key in enumerate(ordered):
        keys[key] = index
    for r in rows:
        r["step"] = keys[r.pop("step_key")]


def _step_temperature(rows, key) -> float:
    temps = [r["hot_end_c"] for r in rows if r["step_key"] == key and r["hot_end_c"] is not None]
    return float(np.mean(temps)) if temps else math.inf


def _steps(rows: list[dict]) -> list[dict]:
    from ..analysis.identify import _weighted_mean

    steps = []
    for index in sorted({r["step"] for r in rows}):
        members = [r for r in rows if r["step"] == index]
        temps = [r["hot_end_c"] for r in members if r["hot_end_c"] is not None]
        step = {"index": index, "setpoint_c": members[0].get("setpoint_c"),
                "hot_end_c": float(np.mean(temps)) if temps else None,
                "hot_end_spread_c": float(np.std(temps)) if len(temps) > 1 else None,
                "n_decays": sum(r["regime"] == "decay" for r in members),
                "regimes": sorted({r["regime"] for r in members}),
                "self_oscillating": any(r["regime"] == "limit_cycle" for r in members),
                "runs": sorted({r["run"] or r["source"] for r in members})}
        modal = [r for r in members if r["regime"] in ("decay", "growing")]  # the mode itself; a limit
        for key, se_key in (("zeta", "zeta_stderr"), ("fn_hz", "fn_stderr_hz")):  # cycle is listed, not averaged in
            pairs = [(r[key], r[se_key]) for r in modal if r[key] is not None and r[se_key]]
            if len(pairs) == 1:
                step[key], step[se_key], step[f"{key}_chi2_dof"] = pairs[0][0], pairs[0][1], None
            elif pairs:
                mean, se, chi2_dof, _ = _weighted_mean(pairs)
                step[key], step[se_key], step[f"{key}_chi2_dof"] = mean, se, chi2_dof
            else:
                step[key], step[se_key], step[f"{key}_chi2_dof"] = None, None, None
        steps.append(step)
    return steps


def _onset(steps: list[dict]) -> dict:
    from ..analysis.onset import measured_onset

    usable = [s for s in steps if s["hot_end_c"] is not None and s["zeta"] is not None and s["zeta_stderr"]]
    lc = [s["hot_end_c"] for s in steps if s["self_oscillating"] and s["hot_end_c"] is not None]
    o = measured_onset([s["hot_end_c"] for s in usable], [s["zeta"] for s in usable],
                       [s["zeta_stderr"] for s in usable], lc)
    trend = None
    if o.trend is not None:
        tr = o.trend
        trend = {"intercept": tr.intercept, "slope_per_c": tr.slope, "cov": [list(r) for r in tr.cov],
                 "chi2_dof": tr.chi2_dof, "n_steps": tr.n_points, "errors_scaled": tr.scaled}
    return {"hot_end_c": o.hot_end_c, "ci_c": list(o.ci_c), "method": o.method, "reached": o.reached,
            "statement": o.statement, "trend": trend}
