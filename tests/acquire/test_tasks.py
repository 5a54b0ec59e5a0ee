"""The time-taking steps of an experiment, fed numbers: no rig, no clock, no thread."""

from dataclasses import dataclass

import numpy as np
import pytest

from fpse_lab.acquire.tasks import Decay, Hold, NoiseFloor, NotStableError, Ramp, Stable


@dataclass
class R:
    temperature_c: float
    setpoint_c: float


def test_hold_ends_at_its_time_and_says_when():
    h = Hold(2.0)
    assert h.until_s() == 2.0
    h.on_block(1.9, np.zeros(10))
    assert not h.done
    h.on_block(2.0, np.zeros(10))
    assert h.done


def test_ramp_sends_setpoints_a_resolution_apart_and_the_end_exactly():
    ramp = Ramp(100.0, 103.0, 60.0, start_s=10.0, resolution_c=0.5)  # 1 C per second
    assert ramp.duration_s == pytest.approx(3.0)
    assert ramp.target_c(9.0) == 100.0 and ramp.target_c(11.5) == pytest.approx(101.5) and ramp.target_c(99) == 103.0
    sent = [(t, ramp.on_tec(t, R(0, 0))) for t in np.arange(10.0, 14.01, 0.25)]
    values = [v for _, v in sent if v is not None]
    assert values[-1] == 103.0 and ramp.done
    assert np.all(np.diff(values) >= 0.5 - 1e-12)  # never more often than the controller can resolve
    assert [t for t, v in sent if v == 103.0] == [13.0]  # the end is sent once, when reached


def test_ramp_down_and_bad_rate():
    ramp = Ramp(300.0, 290.0, 120.0, start_s=0.0, resolution_c=0.01)
    assert ramp.target_c(2.5) == pytest.approx(295.0)
    assert ramp.on_tec(5.0, R(0, 0)) == 290.0 and ramp.done
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="rate"):
            Ramp(0.0, 1.0, rate, 0.0, 0.01)


def test_stable_needs_the_whole_time_in_the_band():
    task = Stable(within_c=0.5, for_s=2.0, timeout_s=100.0, start_s=0.0)
    temps = [101.0, 100.4, 100.2, 100.6, 100.1, 100.0, 99.6, 99.9, 100.0]  # leaves the band at t=1.5
    for i, temp in enumerate(temps):
        task.on_tec(0.5 * i, R(temp, 100.0))
        assert task.done == (0.5 * i >= 2.0 + 2.0)  # in the band from t=2.0 on, for 2 s: done at t=4.0
    assert task.done and task.error is None
    edge = Stable(within_c=0.5, for_s=1.0, timeout_s=100.0, start_s=0.0)
    for t in (0.0, 0.5, 1.0):
        edge.on_tec(t, R(100.5, 100.0))  # exactly on the band's edge counts as inside
    assert edge.done


def test_stable_times_out_with_an_error_saying_so():
    task = Stable(within_c=0.1, for_s=1.0, timeout_s=3.0, start_s=10.0)
    for t in np.arange(10.0, 13.01, 0.5):
        task.on_tec(t, R(90.0, 100.0))
        assert not task.done
    task.on_tec(13.5, R(90.0, 100.0))
    assert task.done and isinstance(task.error, NotStableError)
    assert "0.1 C" in str(task.error) and "100 C" in str(task.error) and "90.00 C" in str(task.error)
    with pytest.raises(ValueError, match="within_c"):
        Stable(within_c=0.0, for_s=1.0, timeout_s=3.0, start_s=0.0)


def _blocks(x, fs, block=100):
    for i in range(0, len(x), block):
        yield (i + block) / fs, x[i:i + block]


def test_decay_ends_when_the_envelope_reaches_the_noise():
    fs, sigma = 1000.0, 1e-5
    rng = np.random.default_rng(1)
    t = np.arange(20000) / fs
    tau = 0.5  # envelope 2 mm * exp(-t / tau) reaches 1.6 sigma at tau * ln(2e-3 / 1.6e-5) = 2.4 s
    x = 2e-3 * np.exp(-t / tau) * np.cos(2 * np.pi * 5 * t) + rng.normal(0, sigma, t.size)
    decay = Decay(sigma, fs, release_s=0.0, start_s=0.0)
    for now, block in _blocks(x, fs):
        decay.on_block(now, block)
        if decay.done:
            break
    assert decay.end.reason == "noise" and decay.end.release_s == 0.0
    # the 1 s window's rms is at 1.5 sigma once the envelope at its middle is about 1.6 sigma
    assert 2.4 <= decay.end.end_s <= 3.6
    envelope_at_end = 2e-3 * np.exp(-decay.end.end_s / tau)
    assert envelope_at_end < 2 * sigma


def test_decay_that_never_dies_out_stops_at_max_s():
    fs = 1000.0
    t = np.arange(10000) / fs
    x = 1e-3 * np.cos(2 * np.pi * 5 * t)  # a limit cycle
    decay = Decay(1e-5, fs, release_s=0.0, start_s=0.0, max_s=4.0)
    for now, block in _blocks(x, fs):
        decay.on_block(now, block)
        if decay.done:
            break
    assert decay.end.reason == "max_s" and decay.end.end_s == pytest.approx(4.0)


def test_hand_pluck_waits_for_the_rise_or_gives_up():
    fs, sigma = 1000.0, 1e-5
    rng = np.random.default_rng(2)
    quiet = rng.normal(0, sigma, 3000)
    t = np.arange(4000) / fs
    ring = 1e-3 * np.exp(-t / 0.2) * np.cos(2 * np.pi * 5 * t) + rng.normal(0, sigma, t.size)
    decay = Decay(sigma, fs, release_s=None, start_s=0.0, wait_s=60.0)
    for now, block in _blocks(np.concatenate([quiet, ring]), fs):
        decay.on_block(now, block)
        if decay.done:
            break
    assert decay.end.reason == "noise" and decay.end.release_s == pytest.approx(3.1, abs=0.15)
    nothing = Decay(sigma, fs, release_s=None, start_s=0.0, wait_s=2.0)
    for now, block in _blocks(quiet, fs):
        nothing.on_block(now, block)
        if nothing.done:
            break
    assert nothing.end.reason == "no_pluck" and nothing.end.release_s is None
    with pytest.raises(ValueError, match="noise"):
        Decay(0.0, fs, release_s=0.0, start_s=0.0)


def test_noise_floor_is_the_rms_about_the_mean():
    floor = NoiseFloor(1.0)
    rng = np.random.default_rng(3)
    x = 5e-3 + rng.normal(0, 2e-5, 1000)
    x[10] = np.nan  # a sample off the calibration chart does not poison it
    for now, block in _blocks(x, 1000.0):
        floor.on_block(now, block)
    assert floor.done and floor.rms_m == pytest.approx(2e-5, rel=0.1)
