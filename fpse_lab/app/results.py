"""Frozen result objects of ``fl.identify``, built from the analysis's plain-JSON dict.

Every object keeps the dict it was built from (with what the application added to it:
``hot_end_c`` of each decay, the input's ``format`` and ``notes``, where it was ``stored``) and
``to_dict()`` returns a copy of exactly that: what ``fpse-lab identify --json`` prints. Keys the
analysis adds later survive untouched; the attributes are typed views of the keys every
version has.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any, Mapping

from ..jsonio import plain


class _FromDict:
    """``to_dict()``: a fresh copy of the dict the object was built from (strict JSON values); ``from_dict`` of a plain
    record: each field from the key of its name."""

    data: Mapping[str, Any]

    def to_dict(self) -> dict:
        return plain(self.data)  # a fresh copy, in strict JSON values

    @classmethod
    def _build(cls, d: Mapping, **given: Any) -> Any:
        names = [f.name for f in fields(cls) if f.name != "data" and f.name not in given]  # type: ignore[arg-type]
        return cls(**given, **{n: d.get(n) for n in names}, data=d)  # type: ignore[call-arg]


@dataclass(frozen=True, eq=False)
class _Estimate(_FromDict):
    """Damping ratio, natural and damped frequency, each with its standard error."""

    zeta: float | None
    zeta_stderr: float | None
    fn_hz: float | None
    fn_stderr_hz: float | None
    fd_hz: float | None
    fd_stderr_hz: float | None


@dataclass(frozen=True, eq=False)
class MethodEstimate(_Estimate):
    """One method's estimate of a decay, or why it gave none (``error``)."""

    name: str
    error: str | None
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_dict(cls, d: Mapping, name: str) -> MethodEstimate:
        return cls._build(d, name=name)


@dataclass(frozen=True, eq=False)
class Decay(_Estimate):
    """One free decay: damping ratio, natural and damped frequency with standard errors, when it
    happened (channel time, s) and the hot-end temperature during it (°C; None without a
    temperature record), the method chosen and why, and every method's estimate."""

    t_start_s: float | None
    t_end_s: float | None
    hot_end_c: float | None
    hot_end_spread_c: float | None
    regime: str
    method: str | None
    reason: str | None
    methods: Mapping[str, MethodEstimate]
    segment: int | None
    n_decays: int
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_dict(cls, d: Mapping, regime: str = "decay") -> Decay:
        start, duration = d.get("start_s"), d.get("duration_s")
        t_end = start + duration if start is not None and duration is not None else None
        methods = MappingProxyType({k: MethodEstimate.from_dict(v, name=k) for k, v in (d.get("methods") or {}).items()})
        return cls._build(d, t_start_s=start, t_end_s=t_end, regime=regime, methods=methods,
                          n_decays=int(d.get("n_decays") or 1))


@dataclass(frozen=True, eq=False)
class Oscillation(_FromDict):
    """A sustained (``limit_cycle``) or growing oscillation: amplitude (channel units),
    frequency and growth rate (1/s) with standard errors."""

    regime: str
    amplitude: float | None
    amplitude_stderr: float | None
    frequency_hz: float | None
    frequency_stderr_hz: float | None
    growth_rate_per_s: float | None
    growth_rate_stderr_per_s: float | None
    segment: int | None
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_dict(cls, d: Mapping) -> Oscillation:
        return cls._build(d)



@dataclass(frozen=True, eq=False)
class Spectrum(_FromDict):
    peak_hz: float | None
    peak_stderr_hz: float | None
    resolution_hz: float | None
    half_power_zeta: float | None
    half_power_zeta_stderr: float | None
    segment: int | None
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_dict(cls, d: Mapping) -> Spectrum:
        return cls._build(d)


@dataclass(frozen=True, eq=False)
class Segment(_FromDict):
    """A stretch of one regime (``decay``, ``limit_cycle``, ``growing``) in a channel."""

    index: int | None
    regime: str | None
    start_s: float | None
    stop_s: float | None
    onset: str | None
    decay: Decay | None
    oscillation: Oscillation | None
    error: str | None
    data: Mapping[str, Any] = field(repr=False)

    @classmethod
    def from_dict(cls, d: Mapping) -> Segment:
        decay = Decay.from_dict(d["decay"]) if d.get("decay") else None
        osc = Oscillation.from_dict(d) if d.get("regime") != "decay" and d.get("frequency_hz") is not None else None
        return cls(d.get("index"), d.get("regime"), d.get("start_s"), d.get("stop_s"), d.get("onset"), decay, osc,
                   d.get("error"), data=d)


@dataclass(frozen=True, eq=False)
class ChannelResult(_FromDict):
    """Everything identified in one channel. ``decays`` holds one ``Decay`` per identified decay
    segment, in time order; ``decay`` is the channel's combined decay (their weighted mean when
    they agree). ``error`` says why a channel could not be identified (then the rest is empty)."""

    name: str
    units: str
    sample_rate_hz: float | None
    n_samples: int | None
    duration_s: float | None
    noise_std: float | None
    regime: str | None
    decay: Decay | None
    decays: tuple[Decay, ...]
    oscillation: Oscillation | None
    spectrum: Spectrum | None
    segments: tuple[Segment, ...]
    warnings: tuple[str, ...]
    error: str | None
    data: Mapping[str, Any] = field(repr=False)

    @property
    def ok(self) -> bool:
        return self.error is None

    @classmethod
    def from_dict(cls, name: str, d: Mapping) -> ChannelResult:
        segments = tuple(Segment.from_dict(s) for s in d.get("segments") or ())
        return cls(
            name, d.get("units", ""), d.get("sample_rate_hz"), d.get("n_samples"), d.get("duration_s"),
            d.get("noise_std"), d.get("regime"), Decay.from_dict(d["decay"]) if d.get("decay") else None,
            tuple(s.decay for s in segments if s.decay is not None),
            Oscillation.from_dict(d["oscillation"]) if d.get("oscillation") else None,
            Spectrum.from_dict(d["spectrum"]) if d.get("spectrum") else None,
            segments, tuple(d.get("warnings") or ()), d.get("error"), data=d,
        )


@dataclass(frozen=True, eq=False)
class IdentifyResult(_FromDict):
    """The identification of one run file or CSV export (``fl.identify``).

    Attributes
    ----------
    source : str
        The file identified ("" for channels given directly).
    format : str
        What the input was: ``"fpse-lab run file"``, ``"Keysight/Agilent InfiniiVision CSV ..."``.
    run_name, setup_name : str or None
    channels : Mapping[str, ChannelResult]
    stored : str or None
        Where the result was stored in the run file (``/analysis/<time>``), if it was.
    fit : EngineFit or None
        The engine-model fit (``identify --fit``, ``fl.fit_engine``), if one was made.
    notes : tuple of str
        Conversions made while reading (units, holes, probe calibration).
    """

    source: str
    format: str
    software_version: str
    run_name: str | None
    setup_name: str | None
    hot_end_source: str | None
    channels: Mapping[str, ChannelResult]
    stored: str | None
    fit: Any  # EngineFit | None (fpse_lab.app.fit; not imported here: the fit needs the model)
    notes: tuple[str, ...]
    data: Mapping[str, Any] = field(repr=False)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the channels that could not be identified."""
        return tuple(n for n, c in self.channels.items() if not c.ok)

    @classmethod
    def from_dict(cls, d: Mapping) -> IdentifyResult:
        channels = MappingProxyType({k: ChannelResult.from_dict(k, v) for k, v in (d.get("channels") or {}).items()})
        return cls(d.get("source", ""), d.get("format", ""), d.get("software_version", ""), d.get("run"),
                   d.get("setup_name"), d.get("hot_end_source"), channels, d.get("stored"), None,
                   tuple(d.get("notes") or ()), data=d)

    def with_fit(self, fit: Any) -> IdentifyResult:
        """This result with the engine-model fit ``fit`` (an ``EngineFit``) attached; its
        ``to_dict()`` is under the key ``"fit"``."""
        return replace(self, fit=fit, data={**self.data, "fit": fit.to_dict()})

    def text(self) -> str:
        """The human-readable report (what ``fpse-lab identify`` prints)."""
        from .identify_text import format_result
        return format_result(self)
