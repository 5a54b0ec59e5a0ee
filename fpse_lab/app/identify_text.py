"""The text report of an ``IdentifyResult`` (what ``fpse-lab identify`` prints).

Numbers in the style of ``text.py``: value ± standard error, lengths in mm, °C.
"""

from __future__ import annotations

from .results import ChannelResult, Decay, IdentifyResult
from .text import display_scale, num, pm, quantity, with_unit

METHOD_WIDTH = 15


def format_result(result: IdentifyResult) -> str:
    head = [result.format]
    if result.setup_name:
        head.append(f"setup {result.setup_name}")
    lines = [f"source: {result.source} ({'; '.join(head)})" if result.source else f"input: {result.format}"]
    lines += [f"note: {n}" for n in result.notes]
    if result.hot_end_source:
        lines.append(f"hot end: from {result.hot_end_source}")
    for ch in result.channels.values():
        lines.append("")
        lines += _channel(ch)
    if result.fit is not None:
        lines += ["", result.fit.text()]
    if result.stored:
        lines += ["", f"stored: {result.stored} (in {result.source})"]
    return "\n".join(lines)


def _channel(ch: ChannelResult) -> list[str]:
    k, unit = display_scale(ch.units)
    label = f"{ch.name} [{unit}]" if unit else ch.name
    if ch.error:
        return [f"{label}: error: {ch.error}"]
    segs = len(ch.segments)
    out = [f"{label}: regime {ch.regime}, {segs} segment{'' if segs == 1 else 's'}, "
           f"{num(ch.duration_s, 4)} s at {num(ch.sample_rate_hz)} Hz, noise {quantity(ch.noise_std, None, ch.units, 3)}"]
    conv = ch.data.get("converted_from")
    if conv:
        out.append(f"  converted from {conv['units']} with {conv['with']}")
    out += [f"  warning: {w}" for w in ch.warnings]
    d = ch.decay
    if d:
        head = "combined decay" if d.n_decays > 1 else "decay"
        out.append(f"  {head}: zeta = {pm(d.zeta, d.zeta_stderr)}   fn = {pm(d.fn_hz, d.fn_stderr_hz)} Hz   "
                   f"fd = {pm(d.fd_hz, d.fd_stderr_hz)} Hz{_hot(d, '   hot end ')}   [{d.method}]")
        out.append(f"  why: {d.reason}")
        out += _methods(d)
    o = ch.oscillation
    if o:
        out.append(f"  {o.regime}: amplitude {quantity(o.amplitude, o.amplitude_stderr, ch.units)}, "
                   f"frequency {pm(o.frequency_hz, o.frequency_stderr_hz)} Hz, "
                   f"growth rate {pm(o.growth_rate_per_s, o.growth_rate_stderr_per_s)} 1/s")
    s = ch.spectrum
    if s:
        modes = ", ".join(f"{num(m.get('fn_hz'))} Hz (zeta {num(m.get('zeta'))})" for m in s.data.get("modes", []))
        out.append(f"  spectrum: peak {pm(s.peak_hz, s.peak_stderr_hz)} Hz"
                   + (f"; half-power zeta {pm(s.half_power_zeta, s.half_power_zeta_stderr)}"
                      if s.half_power_zeta is not None else "")
                   + (f"; modes {modes}" if modes else ""))
    if ch.segments:
        out.append(f"  {'#':>3} {'start [s]':>10} {'end [s]':>10}  {'regime':<12}{'hot end [°C]':>14}"
                   f"{'zeta':>26}{'fn [Hz]':>26}  method")
        for seg in ch.segments:
            sd = seg.decay
            if sd:
                out.append(f"  {seg.index:>3} {sd.t_start_s:>10.4f} {sd.t_end_s:>10.4f}  {seg.regime:<12}"
                           f"{_hot(sd):>14}{pm(sd.zeta, sd.zeta_stderr):>26}{pm(sd.fn_hz, sd.fn_stderr_hz):>26}"
                           f"  {sd.method}")
            else:
                if seg.error:
                    extra = f"error: {seg.error}"
                elif seg.oscillation:
                    so = seg.oscillation
                    extra = (f"amplitude {quantity(so.amplitude, None, ch.units, 4)}, {num(so.frequency_hz)} Hz, "
                             f"growth {num(so.growth_rate_per_s, 3)} 1/s")
                else:
                    extra = ""
                out.append(f"  {seg.index:>3} {seg.start_s:>10.4f} {seg.stop_s:>10.4f}  {seg.regime:<12}"
                           f"{'':>14}  {extra}")
    if len(ch.decays) > 1:
        out += _no_backbone(ch)
    return out


def _no_backbone(ch: ChannelResult) -> list[str]:
    """Why decays have no Hilbert backbone (panel left out of the figure), grouped by reason."""
    reasons: dict[str, list[str]] = {}
    for d in ch.decays:
        h = d.methods.get("hilbert")
        if h is None:
            continue
        if h.error:
            why = h.error
        elif not (h.data.get("backbone") or {}).get("amplitude"):
            why = "the usable envelope fills no amplitude bin of a full period"
        else:
            continue
        reasons.setdefault(why, []).append(str(d.segment))
    return [f"  no Hilbert backbone for segment{'s' if len(v) > 1 else ''} {', '.join(v)}: {why}"
            for why, v in reasons.items()]


def _hot(d: Decay, prefix: str = "") -> str:
    if d.hot_end_c is None:
        return ""
    spread = f" (sd {d.hot_end_spread_c:.2f})" if d.hot_end_spread_c is not None else ""
    return f"{prefix}{with_unit(f'{d.hot_end_c:.1f}', 'degC') if prefix else f'{d.hot_end_c:.1f}'}{spread}"


def _methods(d: Decay) -> list[str]:
    out = [f"  {'method':<{METHOD_WIDTH}}{'zeta':>24}{'fn [Hz]':>24}{'fd [Hz]':>24}"]
    for name, m in d.methods.items():
        if m.error:
            said = m.error if m.error.startswith("not run") else f"not used: {m.error}"
            out.append(f"  {name:<{METHOD_WIDTH}}  {said}")
        else:
            out.append(f"  {name:<{METHOD_WIDTH}}{pm(m.zeta, m.zeta_stderr):>24}{pm(m.fn_hz, m.fn_stderr_hz):>24}"
                       f"{pm(m.fd_hz, m.fd_stderr_hz):>24}")
            if name == "hilbert" and "backbone" in m.data and not (m.data["backbone"] or {}).get("amplitude"):
                out.append(f"  {'':<{METHOD_WIDTH}}  (no backbone against amplitude: the usable envelope, "
                           f"{num(m.data.get('usable_s'), 3)} s, fills no amplitude bin of a full period)")
    return out
