"""``fl.identify``: damping ratio and frequencies of every free decay of a run or CSV export.

The analysis (``fpse_lab.analysis.identify``) works on channels and returns a plain-JSON dict;
this layer opens the input, converts voltage channels when asked (``probe.py``), runs the
analysis channel by channel (a channel that cannot be identified gets its own ``error`` and
never sinks the others), adds the hot-end temperature during each decay from the run's TEC
record, stores the result in the run file when asked, and returns an ``IdentifyResult``.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

from .. import __version__
from ..errors import UserError
from .results import IdentifyResult
from .runs import HotEnd, Run, open_run


def identify(data, *, events=None, calibration=None, sensitivity_v_per_m: float | None = None,
             store: bool = False, fit: bool = False, fit_setup=None, max_modes: int = 3) -> IdentifyResult:
    """Identify every free decay (and any sustained or growing oscillation) of each displacement
    channel: damping ratio, natural and damped frequency with standard errors, per decay and
    combined, with the hot-end temperature during each decay.

    Parameters
    ----------
    data : Run, str, path-like or Mapping[str, Channel]
        An open run (``fl.open_run``), the path of a run file or CSV export, or channels
        (objects with ``name``, ``units``, ``sample_rate_hz``, ``t0_s``, ``len`` and ``read``).
    events : list, optional
        Events (``time_s``, ``kind``, ``detail``) for channels given directly; a run's own
        events are used otherwise (``pluck`` events mark where decays start).
    calibration : str, path-like or PhiltecCalibration, optional
        Convert voltage channels to displacement with this Philtec calibration sheet.
    sensitivity_v_per_m : float, optional
        Convert voltage channels to displacement as x = v / sensitivity.
    store : bool
        Write the result into the run file's ``/analysis`` (a run file given by its path only).
    fit : bool
        Also fit the engine model to each decay (needs displacement channels and a setup).
    fit_setup : str or path-like, optional
        Setup for ``fit`` (default: the setup stored in the run).

    Returns
    -------
    IdentifyResult
        ``result.channels["x_p"].decays[0].zeta`` ...; ``result.to_dict()`` is the JSON.

    Raises
    ------
    UserError
        The input cannot be read, holds no data, or cannot be stored; the message names the
        file. A channel that cannot be identified is not an error: see ``ChannelResult.error``.

    Examples
    --------
    >>> import numpy as np, fpse_lab as fl
    >>> from fpse_lab.analysis.channel import ArrayChannel
    >>> t = np.arange(8000) / 1000.0
    >>> x = np.exp(-0.21 * 2 * np.pi * 5.6 * t) * np.cos(2 * np.pi * 5.6 * np.sqrt(1 - 0.21**2) * t)
    >>> x = x + 1e-4 * np.random.default_rng(1).standard_normal(t.size)
    >>> result = fl.identify({"x_p": ArrayChannel("x_p", "mm", 1000.0, x)})
    >>> d = result.channels["x_p"].decays[0]
    >>> round(d.zeta, 2), round(d.fn_hz, 1)
    (0.21, 5.6)
    """
    if sensitivity_v_per_m is not None and calibration is not None:
        raise UserError("give a calibration sheet or a sensitivity, not both")
    if isinstance(data, Run):
        if store:
            raise UserError(f"{data.path}: store=True needs the run's path (an open run is read-only); "
                            f"pass the path instead")
        return _identify_run(data, calibration, sensitivity_v_per_m, fit, fit_setup, max_modes)
    if isinstance(data, (str, os.PathLike)):
        path = Path(data)
        with open_run(path) as run:
            if store and run.is_run_file:
                _check_storable(run)
            result = _identify_run(run, calibration, sensitivity_v_per_m, fit, fit_setup, max_modes)
        if store and run.is_run_file and len(result.failed) < len(result.channels):
            from ..runs.reader import write_analysis
            where = write_analysis(path, result.to_dict(), __version__)
            result = replace(result, stored=where, data={**result.data, "stored": where})  # the fit object kept
        return result
    if isinstance(data, Mapping):
        run = Run(Path(""), format="channels", channels=data, events=events or ())
        run.name = ""
        return _identify_run(run, calibration, sensitivity_v_per_m, fit, fit_setup, max_modes, source="")
    raise UserError(f"identify needs a run, a file path or a mapping of channels, not {type(data).__name__}")


def _check_storable(run: Run) -> None:
    """Refuse, before any work, to store into a run its writer still holds."""
    if not (run.live or run.status == "running"):
        return
    state = run.writer_state()
    if state == "dead":
        raise UserError(f"{run.path}: its writer died before closing it (status {run.status!r}); "
                        f"identify it without storing (--no-store), or make it a finished file first "
                        f"(fpse-lab recover {run.path})")
    raise UserError(f"{run.path}: the run is still being recorded (status {run.status!r}"
                    + (", its writer is running" if state == "recording" else "")
                    + "); nothing is written into a live run: identify it without storing (--no-store)")


def _identify_run(run: Run, calibration, sensitivity, fit, fit_setup, max_modes, source=None) -> IdentifyResult:
    from ..analysis.identify import displacement_channels

    source = str(run.path) if source is None else source
    channels, notes = _converted(run.channels, calibration, sensitivity)
    chosen = {n: c for n, c in displacement_channels(channels).items()}
    if not chosen and run.hot_end is not None:
        raise UserError(f"{source or 'input'}: no channel to identify (only the hot-end temperature, "
                        f"{run.hot_end.source})")
    if not chosen or all(len(c) == 0 for c in chosen.values()):
        status = f" (status {run.status})" if run.status else ""
        raise UserError(f"{source or 'input'}: no data: the {'run' if run.is_run_file else 'file'} holds no samples"
                        f"{status}")
    result: dict[str, Any] = {
        "source": source,
        "software_version": __version__,
        "format": run.format,
        "run": run.name or None,
        "setup_name": run.setup_name,
        "hot_end_source": run.hot_end.source if run.hot_end else None,
        "notes": [*run.notes, *notes],
        "channels": {name: _identify_channel(name, ch, run.events, source, max_modes) for name, ch in chosen.items()},
    }
    for ch in result["channels"].values():
        _add_hot_end(ch, run.hot_end)
    identified = IdentifyResult.from_dict(result)
    if fit:
        identified = identified.with_fit(_fit(run, channels, identified, fit_setup))
    return identified


def _converted(channels: Mapping, calibration, sensitivity) -> tuple[dict, list[str]]:
    """The channels with every voltage channel converted to displacement, if asked."""
    if calibration is None and sensitivity is None:
        return dict(channels), []
    from .probe import ConvertedChannel, calibration_converter, sensitivity_converter

    convert, how = (sensitivity_converter(sensitivity) if sensitivity is not None
                    else calibration_converter(calibration))
    out, notes = {}, []
    for name, ch in channels.items():
        if ch.units == "V":
            out[name] = ConvertedChannel(ch, convert, how)
            notes.append(f"{name}: V converted to m with {how}")
        else:
            out[name] = ch
    if not notes:
        raise UserError(f"a calibration or sensitivity converts voltage channels, but no channel is in V "
                        f"(channels: {', '.join(f'{n} [{c.units}]' for n, c in channels.items())})")
    return out, notes


def _identify_channel(name: str, ch, events, source: str, max_modes: int) -> dict:
    """The analysis of one channel, or an entry with its ``error``; analysis warnings become the
    channel's ``warnings`` (no Python warning reaches the terminal)."""
    from ..analysis import identify as analysis

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = analysis.identify({name: ch}, events, source=source, max_modes=max_modes)["channels"][name]
    known = set(out.get("warnings") or [])
    for w in caught:
        text = str(w.message)
        if text not in known:
            out.setdefault("warnings", []).append(text)
            known.add(text)
    if getattr(ch, "how", None):
        out["converted_from"] = {"units": "V", "with": ch.how}
    return out


def _add_hot_end(ch: dict, hot_end: HotEnd | None) -> None:
    """``hot_end_c`` and ``hot_end_spread_c`` (standard deviation of the readings) of every decay
    while it is active (``_window``), and of every other segment."""
    windows = {}
    for seg in ch.get("segments") or ():
        d = seg.get("decay")
        if d:
            windows[seg.get("index")] = _window(d)
            d["hot_end_c"], d["hot_end_spread_c"] = hot_end.during([windows[seg.get("index")]]) if hot_end else (None, None)
        elif seg.get("start_s") is not None:  # a limit cycle or growth: over the whole segment
            span = (seg["start_s"], seg["stop_s"])
            seg["hot_end_c"], seg["hot_end_spread_c"] = hot_end.during([span]) if hot_end else (None, None)
    d = ch.get("decay")
    if d:
        if d.get("combined"):
            spans = list(windows.values())
        else:
            spans = [windows.get(d.get("segment"), _window(d))]
        d["hot_end_c"], d["hot_end_spread_c"] = hot_end.during(spans) if hot_end else (None, None)


def _window(d: dict) -> tuple[float | None, float | None]:
    """Where a decay is active: from its release to where its envelope sinks to twice the noise
    (the analysed record often runs on through the rest that follows). Stored as ``active_s``."""
    start = d.get("start_s")
    end = decay_active_end(d)
    if start is None or end is None:
        return None, None
    d["active_s"] = [start, end]
    return start, end


def decay_active_end(d: Mapping) -> float | None:
    """End (channel time, s) of a decay's active part: t_start + ln(A / 2 noise) / (zeta w_n),
    from its SNR (A^2 / 2 noise^2), never past the analysed record."""
    start, duration = d.get("start_s"), d.get("duration_s")
    if start is None or duration is None or not math.isfinite(start + duration):
        return None
    end = start + duration
    zeta, fn, snr = d.get("zeta"), d.get("fn_hz"), d.get("snr_db")
    if zeta and fn and snr is not None and zeta > 0:
        ratio = math.sqrt(2) * 10 ** (snr / 20) / 2
        if ratio > 1:
            end = min(end, start + math.log(ratio) / (zeta * 2 * math.pi * fn))
    return end


def _fit(run: Run, channels: Mapping, result: IdentifyResult, fit_setup):
    """The engine-model fit of every decay of the displacement channels (``fl.fit_engine``)."""
    from types import SimpleNamespace

    from .fit import fit_engine
    from .text import is_length

    fitted = [n for n, c in result.channels.items() if c.ok and is_length(c.units)]
    if not fitted:
        units = ", ".join(f"{n} [{c.units}]" for n, c in result.channels.items())
        raise UserError(f"{result.source or 'input'}: the engine model is fitted to displacement, and no "
                        f"identified channel is one ({units}); convert volts with a calibration or sensitivity")
    source = SimpleNamespace(path=run.path, channels=channels, events=run.events, setup_text=run.setup_text)
    return fit_engine(source, result, setup=fit_setup, channels=fitted)


def report_figures(result: IdentifyResult, per_decay: bool = False, calibration=None,
                   sensitivity_v_per_m: float | None = None) -> list:
    """The report figure of ``result`` (or one per decay, for the pages of a PDF), its samples
    read again from ``result.source`` and converted as for ``identify``."""
    from ..plots.identify import identify_report, pages

    with open_run(result.source) as run:
        channels, _ = _converted(run.channels, calibration, sensitivity_v_per_m)
        return pages(result, channels) if per_decay else [identify_report(result, channels)]
