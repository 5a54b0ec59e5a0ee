"""Finding decays, limit cycles and growth in long records, in bounded memory."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from fpse_lab.analysis.segment import find_segments, read_block_means, release_index
from fpse_lab.analysis.channel import ArrayChannel

FS = 2000.0


@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict


class CountingChannel(ArrayChannel):
    """An in-memory channel that remembers the longest read."""

    longest_read = 0

    def read(self, start=0, stop=None):
        out = super().read(start, stop)
        self.longest_read = max(self.longest_read, out.size)
        return out


def test_plucks_are_found_from_the_envelope(make, rng):
    releases = [1.0, 5.0, 9.5, 13.0]
    _, x = make.pluck_train(FS, 16.0, releases, 0.21, 5.6, 0.5, 1.5, 2e-3, rng, second=(0.02, 0.1, 3.1))
    _, segs = find_segments(ArrayChannel("x_p", "mm", FS, x))
    assert [s.regime for s in segs] == ["decay"] * 4
    for s, tr in zip(segs, releases):
        assert abs(s.start / FS - tr) < 0.5 / 5.6  # within half a period
        assert s.onset == "envelope"
        assert s.rate_per_s < 0


def test_pluck_events_split_the_decays(make, rng):
    releases = [1.0, 2.2, 3.4]  # closer than the decays last
    _, x = make.pluck_train(FS, 6.0, releases, 0.05, 3.0, 0.5, 0.0, 2e-3, rng)
    events = [Event(tr - 0.3, "pluck", {}) for tr in releases] + [Event(0.5, "note", {})]
    _, segs = find_segments(ArrayChannel("x_p", "mm", FS, x), events)
    assert len(segs) == 3
    for s, tr in zip(segs, releases):
        assert s.onset == "event"
        assert s.regime == "decay"
        assert abs(s.start / FS - tr) < 0.5 / 3.0  # the envelope places a release within half a period


def test_limit_cycle_and_growth(rng):
    t = np.arange(int(40 * FS)) / FS
    growth = 0.5  # 1/s, until the amplitude saturates at 0.4
    amp = np.where(t > 5, np.minimum(0.01 * np.exp(growth * (t - 5)), 0.4), 0.0)
    x = 1.0 + amp * np.sin(2 * math.pi * 6.2 * t) + 2e-3 * rng.standard_normal(t.size)
    _, segs = find_segments(ArrayChannel("x_p", "mm", FS, x))
    assert [s.regime for s in segs] == ["growing", "limit_cycle"]
    assert segs[0].rate_per_s == pytest.approx(growth, rel=0.1)
    assert segs[1].amplitude == pytest.approx(0.4, rel=0.05)
    assert segs[1].frequency_hz == pytest.approx(6.2, rel=0.01)


def test_noise_alone_has_no_segments(rng):
    _, segs = find_segments(ArrayChannel("x_p", "mm", FS, 0.01 * rng.standard_normal(20000)))
    assert segs == ()


def test_long_channel_is_read_in_chunks(make, rng):
    _, x = make.pluck_train(FS, 400.0, np.arange(2.0, 400.0, 20.0), 0.1, 4.0, 0.5, 0.3, 2e-3, rng)
    ch = CountingChannel("x_p", "mm", FS, x)
    env, segs = find_segments(ch, chunk=1 << 16)
    assert len(segs) == 20
    assert ch.longest_read <= 1 << 16
    assert env.amplitude.size < x.size / 10


def test_block_means_bridge_short_holes_and_keep_long_ones_nan():
    x = np.arange(40.0)
    x[7] = np.nan  # one sample: bridged by the line between its neighbours
    x[20:30] = np.nan  # ten samples: longer than BRIDGE_MAX, stays a hole
    y = read_block_means(ArrayChannel("x", "mm", 1.0, x), 2, 38, 4, chunk=8)
    assert y[0] == pytest.approx(np.mean([2, 3, 4, 5]))
    assert y[1] == pytest.approx(np.mean([6, 7, 8, 9]))
    assert y[2] == pytest.approx(np.mean([10, 11, 12, 13]))
    assert np.isnan(y[4]) and np.isnan(y[5]) and np.isnan(y[6])
    assert y[7] == pytest.approx(np.mean([30, 31, 32, 33]))


def test_release_after_a_hold_is_where_the_hold_ends(make, rng):
    t, x = make.pluck_train(FS, 3.0, [1.0], 0.02, 3.0, 0.5, 0.2, 1e-3, rng, hold_s=0.5)
    i = release_index(x, int(1.0 * FS), FS / 3.0, 1e-3)
    assert 1.0 <= t[i] < 1.0 + 0.08 / 3.0  # 0.35 rad of the swing after the release


def test_block_sums_are_numpys_sums_to_the_bit():
    from fpse_lab.analysis.segment import block_sums

    x = np.random.default_rng(3).standard_normal(20 * 1009) * 1e3 + 7.0
    for q in range(1, 21):
        assert np.array_equal(block_sums(x, q), x[: x.size // q * q].reshape(-1, q).sum(axis=1)), q


def test_log_slope_is_the_least_squares_line_of_ln_a():
    from fpse_lab.analysis.segment import _log_slope

    rng = np.random.default_rng(5)
    t = np.arange(300) / 104.0
    a = 0.4 * np.exp(-2.5 * t) * np.exp(0.01 * rng.standard_normal(t.size))
    slope, se = _log_slope(t, a)
    (b, c), cov = np.polyfit(t, np.log(a), 1, cov="unscaled")
    r = np.log(a) - (b * t + c)
    assert slope == pytest.approx(b, rel=1e-12)
    assert se == pytest.approx(math.sqrt(cov[0, 0] * (r @ r) / (t.size - 2)), rel=1e-9)
    assert _log_slope(t[:2], a[:2]) == (0.0, math.inf)
