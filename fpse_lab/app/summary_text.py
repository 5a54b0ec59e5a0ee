"""The text of a ``SummaryResult`` (what ``fpse-lab summary`` prints)."""

from __future__ import annotations

from .text import num, pm


def format_summary(s) -> str:
    d = s.data
    lines = [f"summary of {len(d['sources'])} input(s): {', '.join(d['sources'])}", ""]
    lines.append(f"{'run':<28}{'time [s]':>10}{'hot end [°C]':>14}{'zeta':>22}{'fn [Hz]':>22}  {'regime':<12}step")
    for r in s.rows:
        lines.append(f"{(r['run'] or r['source'])[:27]:<28}{num(r['time_s'], 5):>10}{_t(r['hot_end_c']):>14}"
                     f"{pm(r['zeta'], r['zeta_stderr']):>22}{pm(r['fn_hz'], r['fn_stderr_hz']):>22}  "
                     f"{r['regime']:<12}{r['step']}")
    lines += ["", "steps (weighted means; errors scaled by sqrt(chi2/dof) when the decays scatter more):",
              f"{'step':>4}{'setpoint [°C]':>15}{'hot end [°C]':>14}{'decays':>8}{'zeta':>22}{'model':>9}"
              f"{'fn [Hz]':>22}{'model':>9}  regimes"]
    for st in s.steps:
        lines.append(f"{st['index']:>4}{_t(st['setpoint_c']):>15}{_t(st['hot_end_c']):>14}{st['n_decays']:>8}"
                     f"{pm(st['zeta'], st['zeta_stderr']):>22}{_m(st.get('model_zeta'), '.5f'):>9}"
                     f"{pm(st['fn_hz'], st['fn_stderr_hz']):>22}{_m(st.get('model_fn_hz'), '.4f'):>9}  "
                     f"{', '.join(st['regimes'])}")
    if d.get("model_curve"):
        lines.append(f"  model: {d['model_curve']['source']} at each step's hot end")
    o = s.onset
    lines += ["", f"measured onset: {o['statement']}", f"  method: {o['method']}"]
    model = f"{s.model_onset_c:.1f} °C" if s.model_onset_c is not None else "none"
    lines.append(f"model onset: {model} ({d['model_onset_note']})")
    return "\n".join(lines)


def _m(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def _t(v) -> str:
    return "n/a" if v is None else f"{v:.1f}"
