"""identify(): the JSON contract, the choice of method, several decays, regimes and bad input."""

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from fpse_lab.analysis.identify import displacement_channels, format_text, identify
from fpse_lab.analysis.methods import METHODS, analyze_decay
from fpse_lab.analysis.channel import ArrayChannel

FS = 1000.0


@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict


def _channel(x, units="mm", name="x_p", fs=FS):
    return ArrayChannel(name, units, fs, np.asarray(x, dtype=float))


@pytest.mark.parametrize("zeta, fn", [(0.31, 1.59), (0.21, 5.60)])
def test_thesis_like_decays(make, rng, zeta, fn):
    """8 s runs like the thesis's two arrangements: offset, noise, a weak displacer mode."""
    _, x = make.pluck_train(FS, 8.0, [1.0], zeta, fn, 0.5, 2.0, 5e-4, rng, second=(0.02, 0.1, 3.1))
    d = identify({"x_p": _channel(x)})["channels"]["x_p"]["decay"]
    assert d["method"] == "least_squares"
    assert d["zeta"] == pytest.approx(zeta, rel=0.01)
    assert d["fn_hz"] == pytest.approx(fn, rel=0.002)
    assert abs(d["zeta"] - zeta) < 4 * d["zeta_stderr"]
    # the decay starts after the hold, where the swing has left the top by 6 % (0.35 rad)
    assert 0.0 <= d["start_s"] - 1.0 < 0.08 / fn


def test_json_contract(make, rng):
    _, x = make.pluck_train(FS, 8.0, [1.0, 4.5], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    result = identify({"x_p": _channel(x)}, source="run.h5")
    text = json.dumps(result, allow_nan=False)  # plain JSON, no NaN
    assert json.loads(text) == result
    assert result["source"] == "run.h5"
    ch = result["channels"]["x_p"]
    assert ch["regime"] == "decay"
    for key in ("zeta", "zeta_stderr", "fn_hz", "fn_stderr_hz", "fd_hz", "method", "methods", "reason"):
        assert key in ch["decay"]
    assert set(ch["decay"]["methods"]) == set(METHODS)
    assert ch["decay"]["method"] in METHODS
    assert "peak_hz" in ch["spectrum"]
    assert [s["regime"] for s in ch["segments"]] == ["decay", "decay"]
    assert all(s["decay"]["zeta"] > 0 for s in ch["segments"])


def test_consistent_decays_are_combined(make, rng):
    _, x = make.pluck_train(FS, 16.0, [1.0, 5.0, 9.0, 13.0], 0.05, 4.0, 0.5, 1.0, 2e-3, rng)
    ch = identify({"x_p": _channel(x)})["channels"]["x_p"]
    d = ch["decay"]
    singles = [s["decay"] for s in ch["segments"]]
    assert d["combined"] and d["n_decays"] == 4
    w = np.array([1 / s["zeta_stderr"] ** 2 for s in singles])
    assert d["zeta"] == pytest.approx(np.sum(w * [s["zeta"] for s in singles]) / w.sum(), rel=1e-9)
    assert d["zeta_stderr"] < min(s["zeta_stderr"] for s in singles)
    assert d["zeta"] == pytest.approx(0.05, rel=0.01)


def test_inconsistent_decays_report_the_best(make, rng):
    _, a = make.pluck_train(FS, 5.0, [1.0], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    _, b = make.pluck_train(FS, 5.0, [1.0], 0.10, 4.0, 0.5, 1.0, 1e-3, rng)
    d = identify({"x_p": _channel(np.concatenate([a, b]))})["channels"]["x_p"]["decay"]
    assert d["combined"] is False and "disagree" in d["reason"]


def test_pluck_events_are_used(make, rng):
    _, x = make.pluck_train(FS, 8.0, [1.0, 4.5], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    events = [Event(0.7, "pluck", {}), Event(4.2, "pluck", {})]
    ch = identify({"x_p": _channel(x)}, events)["channels"]["x_p"]
    assert [s["onset"] for s in ch["segments"]] == ["event", "event"]


def test_two_mode_decay_is_separated(make, rng):
    t = np.arange(6000) / FS
    x = make.synth(t, 1.0, [make.mode(0.05, 5.6), make.mode(0.03, 3.1, amplitude=0.15, phase=1.0)],
                   make.noise_for_snr(50), rng)
    a = analyze_decay(x, FS)
    assert a.method == "least_squares"
    assert a.fit.structure.n_modes == 2
    assert a.chosen.fn_hz == pytest.approx(5.6, rel=1e-4)
    other = a.fit.mode(1 - a.primary)
    assert other.fn_hz == pytest.approx(3.1, rel=1e-3)
    assert other.zeta == pytest.approx(0.03, rel=0.02)


def test_limit_cycle_and_growth_regimes(rng):
    t = np.arange(int(40 * FS)) / FS
    lc = 0.5 + 0.3 * np.sin(2 * math.pi * 6.2 * t) + 1e-3 * rng.standard_normal(t.size)
    ch = identify({"x_p": _channel(lc)})["channels"]["x_p"]
    assert ch["regime"] == "limit_cycle" and ch["decay"] is None
    assert ch["oscillation"]["amplitude"] == pytest.approx(0.3, rel=1e-3)
    assert ch["oscillation"]["frequency_hz"] == pytest.approx(6.2, rel=1e-4)
    assert abs(ch["oscillation"]["growth_rate_per_s"]) < 4 * ch["oscillation"]["growth_rate_stderr_per_s"]
    grow = 0.5 + 1e-3 * np.exp(0.4 * t) * np.sin(2 * math.pi * 6.2 * t) + 1e-4 * rng.standard_normal(t.size)
    ch = identify({"x_p": _channel(grow)})["channels"]["x_p"]
    assert ch["regime"] == "growing"
    assert ch["oscillation"]["growth_rate_per_s"] == pytest.approx(0.4, rel=0.01)


def test_nan_holes_are_reported_and_use_the_clean_parts(make, rng):
    t = np.arange(9000) / FS
    x = make.synth(t, 0.3, [make.mode(0.02, 5.0)], 1e-3, rng)
    x[:100] = np.nan  # the recording started late
    x[3000:3100] = np.nan
    ch = identify({"x_p": _channel(x)})["channels"]["x_p"]
    assert any("200 NaN samples in 2 longer hole" in w for w in ch["warnings"])
    assert ch["decay"]["zeta"] == pytest.approx(0.02, rel=0.01)
    assert ch["decay"]["fn_hz"] == pytest.approx(5.0, rel=1e-3)
    assert ch["nan_samples"] == 200


@pytest.mark.parametrize("x, message", [
    (np.full(2000, 1.25), "flat"),
    (np.full(2000, np.nan), "all 2000 samples are NaN"),
    (np.zeros(10), "10 samples are too few"),
    (None, "too short for one period"),
])
def test_bad_signals_are_error_entries_naming_the_channel(make, rng, x, message):
    if x is None:  # a quarter of a 1.59 Hz decay
        t = np.arange(150) / FS
        x = make.synth(t, 0.0, [make.mode(0.05, 1.59, phase=0.0)], 1e-3, rng)
    _, good = make.pluck_train(FS, 5.0, [1.0], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    chans = {"x_p": _channel(x), "x_d": _channel(good, name="x_d")}
    result = identify(chans)
    bad = result["channels"]["x_p"]
    assert "\n" not in bad["error"] and bad["error"].startswith("channel 'x_p': ")
    assert message in bad["error"]
    assert bad["decay"] is None and bad["regime"] == "none"
    assert result["channels"]["x_d"]["decay"]["zeta"] == pytest.approx(0.05, rel=0.02)  # the other channel is not sunk
    json.dumps(result, allow_nan=False)


def test_displacement_channels_by_units():
    chans = {"x_p": _channel([0.0], "mm"), "v": _channel([0.0], "V"), "x_d": _channel([0.0], "µm")}
    assert set(displacement_channels(chans)) == {"x_p", "x_d"}
    assert set(displacement_channels({"a": _channel([0.0], "V"), "b": _channel([0.0], "")})) == {"a", "b"}


def test_text(make, rng):
    _, x = make.pluck_train(FS, 8.0, [1.0], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    result = identify({"x_p": _channel(x)}, source="run.csv")
    text = format_text(result)
    assert "x_p [mm]: regime decay" in text and "least_squares" in text and "why:" in text
