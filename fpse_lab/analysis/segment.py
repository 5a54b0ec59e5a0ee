"""Finding the free decays (and sustained or growing oscillations) in a long recording.

A lab run is a probe rest offset, white noise, and an oscillation now and then: plucks every few
seconds that decay in 0.3-3 s, or a sustained (limit-cycle) or growing oscillation when the
engine runs. The channel is read in chunks, never whole (``channel.read(start, stop)``):

1. each chunk is low-passed (Butterworth, state carried between chunks) and decimated, then
   high-passed to remove the rest offset and its drift;
2. the analytic-signal envelope (Hilbert transform, computed on overlapping blocks) and the
   amplitude-weighted instantaneous frequency are averaged to ``rate_hz`` points;
3. the white-noise level is measured on every raw chunk (spectrum.noise_std) and carried
   through the filters, which gives the envelope's noise floor;
4. regions above the floor (hysteresis 8 / 3 x floor) are split at pluck events, or without
   events at rises of the envelope by a factor 3 or more; each piece is classified from its
   log-envelope: a rise over several periods is 'growing', an amplitude that changes by less
   than 10 % is a 'limit_cycle', one that falls is a 'decay' (a long flat part before the fall,
   longer than the fall's time constant, is a limit cycle that then stops).

Memory is one chunk plus a few floats per envelope point. ``read_block_means`` then reads one
segment, averaged over blocks of raw samples; averaging maps each damped exponential exp(s t)
onto another with the same s, so it changes neither frequency nor damping, and keeps white
noise white.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, Iterator

import numpy as np
from scipy.ndimage import binary_closing, label
from scipy.signal import butter, find_peaks, sosfilt, sosfilt_zi, sosfreqz

from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.spectrum import analytic_signal, noise_std
from fpse_lab.analysis.channel import Channel

ON, OFF = 8.0, 3.0  # envelope thresholds, multiples of the band-passed noise std
NOISE_BLOCK = 4096  # raw samples per noise estimate
BRIDGE_MAX = 8  # NaN holes of at most this many samples are bridged by linear interpolation


@dataclass(frozen=True)
class Envelope:
    rate_hz: float
    samples_per_point: int  # raw samples per envelope point
    amplitude: np.ndarray
    frequency_hz: np.ndarray  # amplitude^2-weighted instantaneous frequency per point
    valid: np.ndarray  # False where the raw data had NaN
    noise_std: float  # white noise of the raw samples
    floor: float  # std of that noise after the band-pass: the envelope's noise scale
    n_nan: int
    n_holes: int
    minimum: float  # of the raw samples, NaN ignored
    maximum: float
    bridged_holes: int = 0  # holes of <= BRIDGE_MAX samples, bridged by interpolation
    bridged_samples: int = 0


@dataclass(frozen=True)
class Segment:
    start: int  # raw sample index, inclusive
    stop: int  # exclusive
    regime: str  # "decay", "limit_cycle" or "growing"
    amplitude: float  # envelope at the start of a decay, mean of a limit cycle, end of a growth
    rate_per_s: float  # slope of ln(envelope): negative for a decay
    rate_stderr_per_s: float
    frequency_hz: float
    onset: str  # "event" or "envelope"


def channel_envelope(channel: Channel, *, band_hz: tuple[float, float] = (0.3, 150.0),
                     rate_hz: float = 100.0, chunk: int = 1 << 18) -> Envelope:
    """Decimated analytic envelope of ``channel`` in the band ``band_hz``, read chunk by chunk."""
    fs = float(channel.sample_rate_hz)
    f_lo, f_hi = band_hz[0], min(band_hz[1], 0.4 * fs)
    q = max(1, int(fs // (5 * f_hi)))  # decimation after the low-pass
    fs_d = fs / q
    r = max(1, int(round(fs_d / rate_hz)))
    lowpass = butter(6, f_hi, fs=fs, output="sos") if q > 1 else None
    highpass = butter(2, f_lo, btype="highpass", fs=fs_d, output="sos")
    noise, n_nan, n_holes, bridged = [], 0, 0, [0, 0]
    nan_tail = False
    lo, hi = math.inf, -math.inf

    def decimated() -> Iterator[tuple[np.ndarray, np.ndarray]]:
        nonlocal n_nan, n_holes, nan_tail, lo, hi
        zi_lp = zi_hp = None
        last = math.nan
        phase = 0  # index within the raw chunk of the next kept sample
        for start in range(0, len(channel), chunk):
            x = channel.read(start, min(start + chunk, len(channel)))
            bad = np.isnan(x)
            if bad.any():
                x, nb, ns = bridge_short_holes(x)
                bridged[0] += nb
                bridged[1] += ns
                n_nan += ns
                n_holes += nb
                bad = np.isnan(x)
            if not bad.all():
                lo, hi = min(lo, float(np.nanmin(x))), max(hi, float(np.nanmax(x)))
            clean = _longest_clean_run(x, bad)
            # on short blocks, so that the median over blocks ignores a few sharp events
            for k in range(0, clean.size - NOISE_BLOCK + 1, NOISE_BLOCK):
                noise.append(noise_std(clean[k:k + NOISE_BLOCK], 0.0, fs))
            if 16 <= clean.size < NOISE_BLOCK and not noise:
                noise.append(noise_std(clean, 0.0, fs))
            if bad.any():
                n_nan += int(bad.sum())
                n_holes += int(np.sum(bad[1:] & ~bad[:-1]) + (bad[0] and not nan_tail))
                x = _hold_fill(x, bad, last)
            nan_tail = bool(bad[-1])
            last = x[-1]
            if lowpass is not None:
                if zi_lp is None:
                    zi_lp = sosfilt_zi(lowpass) * x[0]
                x, zi_lp = sosfilt(lowpass, x, zi=zi_lp)
            keep = slice(phase, None, q)
            y, b = x[keep], bad[keep]
            phase = (phase - x.size) % q
            if zi_hp is None:  # start at the rest offset, not at the first sample (mid-swing)
                zi_hp = sosfilt_zi(highpass) * np.median(y)
            y, zi_hp = sosfilt(highpass, y, zi=zi_hp)
            yield y, b

    margin = int(min(3.0 / f_lo, 60.0) * fs_d)
    block = max(4 * margin, 1 << 15) // r * r
    amp, freq, valid = [], [], []
    for z, b in _analytic_blocks(decimated(), margin, block):
        m = (z.size // r) * r
        if m == 0:
            continue
        a = np.abs(z)
        dphi = np.angle(z[1:] * np.conj(z[:-1])) * fs_d / (2 * np.pi)
        dphi = np.append(dphi, dphi[-1:]) if dphi.size else np.zeros(1)
        w = a**2
        amp.append(a[:m].reshape(-1, r).mean(axis=1))
        ws = w[:m].reshape(-1, r).sum(axis=1)
        freq.append((w[:m] * dphi[:m]).reshape(-1, r).sum(axis=1) / np.where(ws > 0, ws, 1.0))
        valid.append(~b[:m].reshape(-1, r).any(axis=1))
    if not amp:
        raise NotIdentifiable("record too short for an envelope")
    sigma = float(np.median(noise)) if noise else math.nan
    f, h_lp = sosfreqz(lowpass, worN=4096, fs=fs) if lowpass is not None else (None, None)
    grid = np.linspace(0, fs_d / 2, 4096)
    _, h_hp = sosfreqz(highpass, worN=grid, fs=fs_d)
    gain = np.abs(h_hp) ** 2 * (np.interp(grid, f, np.abs(h_lp) ** 2) if lowpass is not None else 1.0)
    band_fraction = float(np.trapezoid(gain, grid) / (fs / 2))
    return Envelope(
        rate_hz=fs_d / r,
        samples_per_point=q * r,
        amplitude=np.concatenate(amp),
        frequency_hz=np.concatenate(freq),
        valid=np.concatenate(valid),
        noise_std=sigma,
        floor=sigma * math.sqrt(band_fraction),
        n_nan=n_nan,
        n_holes=n_holes,
        minimum=lo,
        maximum=hi,
        bridged_holes=bridged[0],
        bridged_samples=bridged[1],
    )


def bridge_short_holes(x: np.ndarray, longest: int = BRIDGE_MAX) -> tuple[np.ndarray, int, int]:
    """``x`` with every NaN run of at most ``longest`` samples that has finite samples on both
    sides replaced by the straight line between them; and how many holes and samples that was."""
    bad = np.isnan(x)
    if not bad.any():
        return x, 0, 0
    d = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    short = (stops - starts <= longest) & (starts > 0) & (stops < x.size)
    if not short.any():
        return x, 0, 0
    x = x.copy()
    for a, b in zip(starts[short], stops[short]):
        x[a:b] = np.interp(np.arange(a, b), [a - 1, b], [x[a - 1], x[b]])
    return x, int(short.sum()), int(np.sum(stops[short] - starts[short]))


def _longest_clean_run(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    if not bad.any():
        return x
    edges = np.flatnonzero(np.diff(np.concatenate([[1], bad.astype(np.int8), [1]])))
    starts, stops = edges[::2], edges[1::2]
    if starts.size == 0:
        return x[:0]
    k = int(np.argmax(stops - starts))
    return x[starts[k]:stops[k]]


def _hold_fill(x: np.ndarray, bad: np.ndarray, last: float) -> np.ndarray:
    """NaN samples replaced by the last good value, ``last`` from the previous chunk before the
    first one (or, at the start of the record, the first good value; 0 if there is none), so
    that the filters stay finite."""
    if math.isnan(last):
        last = float(x[np.argmax(~bad)]) if not bad.all() else 0.0
    idx = np.where(~bad, np.arange(x.size), -1)
    np.maximum.accumulate(idx, out=idx)
    return np.where(idx >= 0, x[np.maximum(idx, 0)], last)


def _analytic_blocks(stream: Iterable[tuple[np.ndarray, np.ndarray]], margin: int, block: int):
    """Analytic signal of a stream in blocks of ``block`` samples, each transformed with
    ``margin`` samples of context on both sides (fewer at the ends of the stream)."""
    buf = np.empty(0)
    bad = np.empty(0, dtype=bool)
    offset = 0  # stream index of buf[0]
    done = 0  # stream index up to which output was emitted
    for y, b in stream:
        buf = np.concatenate([buf, y])
        bad = np.concatenate([bad, b])
        while offset + buf.size >= done + block + margin:
            lo = max(done - margin, offset)
            z = analytic_signal(buf[lo - offset: done + block + margin - offset])
            yield z[done - lo: done - lo + block], bad[done - offset: done - offset + block]
            done += block
            cut = done - margin - offset
            if cut > 0:
                buf, bad = buf[cut:], bad[cut:]
                offset += cut
    if offset + buf.size > done:
        lo = max(done - margin, offset)
        z = analytic_signal(buf[lo - offset:])
        yield z[done - lo:], bad[done - offset:]




def find_segments(channel: Channel, events: Iterable = (), **envelope_options) -> tuple[Envelope, tuple[Segment, ...]]:
    """Envelope of ``channel`` and the segments found in it.

    ``events`` are objects with ``time_s`` and ``kind``; those of kind "pluck" split the active
    regions (a pluck's decay runs to the next pluck or to the noise floor). Without them,
    regions split where the envelope rises by a factor 3 or more.
    """
    env = channel_envelope(channel, **envelope_options)
    # The high-pass that removes the rest offset answers a pluck's hold (a step) with a slow
    # transient that beats with the oscillation for 1 / f_lo; once the oscillation's frequency
    # is known, the envelope is made again with the high-pass a fifth of it.
    band = envelope_options.get("band_hz", (0.3, 150.0))
    loud = env.valid & (env.amplitude > ON * env.floor)
    if loud.sum() >= 3:
        f_dom = _weighted_median(env.frequency_hz[loud], env.amplitude[loud] ** 2)
        if f_dom > 8 * band[0]:
            env = channel_envelope(channel, **{**envelope_options, "band_hz": (f_dom / 5, band[1])})
    spp = env.samples_per_point
    plucks = sorted(
        int((e.time_s - channel.t0_s) * channel.sample_rate_hz) // spp
        for e in events if getattr(e, "kind", None) == "pluck"
    )
    pieces = []  # (start, stop, onset) in envelope points
    for a, b in _active_regions(env):
        if plucks:
            cuts, onset = _event_cuts(env.amplitude, a, b, plucks), "event"
        else:
            cuts, onset = _rises(env.amplitude[a:b], a), "envelope"
        bounds = [a, *cuts, b]
        pieces += [(pa, pb, onset) for pa, pb in zip(bounds[:-1], bounds[1:]) if pb - pa >= 3]
    n = len(channel)
    out = []
    for k, (pa, pb, onset) in enumerate(pieces):
        limit = pieces[k + 1][0] if k + 1 < len(pieces) else env.amplitude.size
        for s in _classify(env, pa, pb, onset):
            stop = s.stop
            if s.regime == "decay" and s.stop == pb:  # the rest after a decay pins the offset
                stop = min(limit, pb + 2 * (pb - s.start))
            out.append(replace(s, start=min(s.start * spp, n), stop=min(stop * spp, n)))
    return env, tuple(out)


def _event_cuts(a: np.ndarray, start: int, stop: int, plucks: list[int]) -> list[int]:
    """Where to cut before each pluck event inside (start, stop): the envelope's lowest point in
    the second half of the time since the previous event, which is where the hand took hold of
    the piston (the event may mark the grab or the release)."""
    cuts, previous = [], start
    for p in plucks:
        if start < p < stop:
            lo = (previous + p) // 2
            cuts.append(lo + int(np.argmin(a[lo:p + 1])))
            previous = p
    return cuts


def _active_regions(env: Envelope, gap_s: float = 0.5) -> list[tuple[int, int]]:
    """Runs above OFF x floor that reach ON x floor; dips shorter than ``gap_s`` (where two modes
    beat) do not end a region, NaN holes do."""
    a = env.amplitude
    above_off = a > OFF * env.floor
    gap = max(1, int(gap_s * env.rate_hz))
    above_off = binary_closing(np.pad(above_off, gap), np.ones(gap + 1, dtype=bool))[gap:-gap]
    above_off &= env.valid
    above_on = a > ON * env.floor
    labels, n = label(above_off)
    regions = []
    for k in np.unique(labels[above_on & above_off]):
        if k == 0:
            continue
        idx = np.flatnonzero(labels == k)
        if idx.size >= 3:
            regions.append((int(idx[0]), int(idx[-1]) + 1))
    return regions


def _rises(a: np.ndarray, offset: int) -> list[int]:
    """Envelope indices where a new pluck starts: the trough before a peak that rises by a
    factor of 3 or more above it, to at least a quarter of the largest amplitude before it
    (smaller rises are modes beating)."""
    peaks, _ = find_peaks(np.log(a), prominence=math.log(3.0))
    cuts, previous = [], 0
    for p in peaks:
        trough = previous + int(np.argmin(a[previous:p])) if p > previous else p
        if trough > 0 and a[p] >= 3 * a[trough] and a[p] >= 0.25 * a[:trough].max():
            cuts.append(offset + trough)
        previous = p
    return cuts


def _classify(env: Envelope, pa: int, pb: int, onset: str) -> list[Segment]:
    """Split one piece of envelope into growing / limit-cycle / decay parts."""
    a = env.amplitude[pa:pb]
    t = np.arange(a.size) / env.rate_hz
    top = a.max()
    reach = int(np.argmax(a >= 0.8 * top))
    last = a.size - 1 - int(np.argmax(a[::-1] >= 0.8 * top))
    f = _weighted_median(env.frequency_hz[pa + reach:pb], a[reach:] ** 2)
    period = 1.0 / f if f > 0 else math.inf
    out = []

    def seg(i, j, regime, amplitude):
        if (j - i) / env.rate_hz < period or amplitude < ON * env.floor:
            return  # a precursor of the next pluck or a dip between modes, not an oscillation
        slope, se = _log_slope(t[i:j], a[i:j])
        out.append(Segment(pa + i, pa + j, regime, float(amplitude), slope, se, f, onset))

    # a pluck rises within about a period; growth slower than doubling per period is self-excited
    one_period_before = max(0, reach - int(min(period, t[-1]) * env.rate_hz))
    rise_f = _weighted_median(env.frequency_hz[pa:pa + reach + 1], a[:reach + 1] ** 2) if reach > 0 else 0.0
    if (t[reach] >= 3 * period and a[reach] >= 3 * a[0] and a[one_period_before] >= 0.5 * a[reach]
            and abs(rise_f - f) < 0.3 * f):  # a step's transient (a hold) does not oscillate at f
        seg(0, reach + 1, "growing", a[reach])
    fall_slope, _ = _log_slope(t[last:], a[last:]) if a.size - last >= 3 else (0.0, 0.0)
    tau = -1.0 / fall_slope if fall_slope < 0 else math.inf
    flat = t[last] - t[reach]
    fall_change = fall_slope * (t[-1] - t[last])
    if flat >= max(tau, 3 * period) and fall_change < -math.log(3.0):
        seg(reach, last + 1, "limit_cycle", np.mean(a[reach:last + 1]))
        seg(last, a.size, "decay", a[last])
        return out
    slope, _ = _log_slope(t[reach:], a[reach:]) if a.size - reach >= 3 else (0.0, 0.0)
    change = slope * (t[-1] - t[reach])
    if change < -math.log(1.1):
        # the release is the envelope's peak (a hold before it is a lower plateau)
        peak = reach + int(np.argmax(a[reach:last + 1]))
        seg(peak, a.size, "decay", a[peak])
    elif change > math.log(1.1) and not out:
        seg(reach, a.size, "growing", a[-1])
    elif t[-1] - t[reach] >= 3 * period:
        seg(reach, a.size, "limit_cycle", np.mean(a[reach:]))
    return out


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cw = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cw, cw[-1] / 2)])


def _log_slope(t: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of ln a on t and its standard error (residual scatter)."""
    if t.size < 3:
        return 0.0, math.inf
    y = np.log(a)
    A = np.column_stack([np.ones_like(t), t])
    coef, res, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    var = float(r @ r) / (t.size - 2) / float(np.sum((t - t.mean()) ** 2))
    return float(coef[1]), math.sqrt(var)


def block_means(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of ``q`` samples (a partial last block is dropped); block j
    belongs to the time of sample j q + (q - 1) / 2."""
    n = x.size // q * q
    return x[:n].reshape(-1, q).mean(axis=1)


def block_gain(s: complex, q: int, dt: float) -> complex:
    """The factor by which ``block_means`` of blocks of q samples dt apart multiply exp(s t),
    each block taken at its centre time: mean_j exp(s (j - (q - 1) / 2) dt)."""
    if q <= 1:
        return 1.0 + 0j
    j = np.arange(q) - (q - 1) / 2
    return complex(np.mean(np.exp(s * j * dt)))


def read_block_means(channel: Channel, start: int, stop: int, q: int, chunk: int = 1 << 18) -> np.ndarray:
    """``block_means`` of the raw samples [start, stop), read chunk by chunk, holes of at most
    BRIDGE_MAX samples bridged (``bridge_short_holes``); a block holding a longer hole is NaN."""
    chunk = max(q, chunk // q * q)
    stop = start + (stop - start) // q * q
    n, m = len(channel), BRIDGE_MAX + 1
    out = []
    for s in range(start, stop, chunk):
        e = min(s + chunk, stop)
        lo, hi = max(0, s - m), min(n, e + m)  # context so that holes at the edges are bridged too
        x = channel.read(lo, hi)
        if np.isnan(x).any():
            x = bridge_short_holes(x)[0]
        out.append(block_means(x[s - lo:s - lo + e - s], q))
    return np.concatenate(out) if out else np.empty(0)


def release_index(y: np.ndarray, around: int, period: float, noise: float) -> int:
    """Start of a free decay near index ``around`` of ``y`` (samples, ``period`` samples long).

    The largest excursion from the median within one period either side is the release (or the
    first swing after an impulse); a hold before the release is one long excursion at that
    level. The decay starts where the first excursion ends: it begins at the first sample within
    eps of the maximum (eps = 2 %, or 5 noise std if larger) and lasts while the samples stay
    within 3 eps (hysteresis, so that noise on a hold does not end it early), which is 0.35 rad
    of the swing after the release.
    """
    lo = max(0, int(around - period))
    hi = min(y.size, int(around + period) + 1)
    dev = np.abs(y[lo:hi] - np.median(y))
    top = dev.max()
    eps = max(0.02, 5 * noise / top)
    first = int(np.argmax(dev >= top * (1 - eps)))
    below = np.flatnonzero(dev[first:] < top * (1 - 3 * eps))
    return lo + first + (int(below[0]) if below.size else dev.size - first)


def release_changepoint(y: np.ndarray, lo: int, hi: int, free: np.ndarray, noise: float) -> int:
    """The release in ``y[lo:hi]``: ``free`` is a free-decay model of ``y[lo:hi]`` fitted after
    the release and extrapolated back; every sample from the release on is explained by it,
    every sample before (a hold, a hand, the rest before a tap) is not and costs (2 noise)^2.
    The release is the index that minimises that cost plus the squared residuals after it (a
    change point, by cumulative sums). A hold-release has zero velocity there, so the hold's
    last samples are within the noise of the decay, and are kept with it: the first swing
    belongs to the decay."""
    seg = y[lo:hi]
    m = seg.size
    if m < 2:
        return lo
    r2 = (seg - free[:m]) ** 2
    tail = np.concatenate([np.cumsum(r2[::-1])[::-1], [0.0]])  # tail[k] = sum of r2[k:]
    cost = 4 * noise**2 * np.arange(m + 1) + tail
    return lo + int(np.argmin(cost[:m]))
