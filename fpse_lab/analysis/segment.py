"""Finding the free decays (and sustained or growing oscillations) in a long recording.

A lab run is a probe rest offset, white noise, and an oscillation now and then: plucks every few
seconds that decay in 0.3-3 s, or a sustained (limit-cycle) or growing oscillation when the
engine runs. The channel is read in chunks, never whole (``channel.read(start, stop)``):

1. each chunk is block-averaged to about 8 times the top of the band (``decimate``) and its
   white-noise level measured (spectrum.noise_std on blocks, the median over them);
2. the band-pass (a zero-phase Butterworth magnitude: high-pass at the band's low edge to
   remove the rest offset and its drift, low-pass at its top) and the analytic signal are made
   by FFT on overlapping blocks; the envelope and the amplitude-weighted instantaneous
   frequency are averaged to ``rate_hz`` points, and the noise carried through the band-pass
   gives the envelope's noise floor;
3. once the oscillation's frequency is known, the envelope is made again from the same block
   means with the high-pass at a fifth of it (a pluck's hold is a step whose slow transient
   would beat with the oscillation);
4. regions above the floor (hysteresis 6 / 3 x floor) are split at pluck events, or without
   events at rises of the envelope by a factor 3 or more within a few periods; each piece is
   classified from its log-envelope: a rise over several periods is 'growing', an amplitude
   that changes by less than 10 % is a 'limit_cycle', one that falls is a 'decay' (a long flat
   part before the fall, longer than the fall's time constant, is a limit cycle that then stops).

Memory: one chunk, the block means (at most MAX_CACHED of them are kept for the second
envelope; a longer channel is read again) and a few floats per envelope point.
``read_block_means`` then reads one segment, averaged over blocks of raw samples; averaging
maps each damped exponential exp(s t) onto another with the same s, so it changes neither
frequency nor damping, and keeps white noise white.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Iterable

import numpy as np
from fpse_lab.analysis.channel import Channel
from fpse_lab.analysis.dsp import chi2_isf, fast_length, median, runs, window_max
from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.spectrum import noise_std

ON, OFF = 6.0, 3.0  # envelope thresholds, multiples of the band-passed noise std (noise exceeds 6 with p = e^-18)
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


@dataclass(frozen=True)
class Decimated:
    """A channel read once, chunk by chunk, into block means of ``q`` raw samples (NaN held at
    the last good value; ``bad`` marks a block that held a NaN that was not bridged), and what
    was learnt on the way: the white noise of the raw samples, NaN holes, the range, and the
    mean Hann periodogram of the block means (``spectrum_hz``, ``spectrum``, per bin: white
    noise of variance s^2 gives s^2). ``data`` is None when more than MAX_CACHED block means
    would have to be kept (the channel is then read again)."""

    q: int
    sample_rate_hz: float  # of the block means
    size: int
    data: np.ndarray | None
    bad: np.ndarray | None
    noise_std: float
    n_nan: int
    n_holes: int
    minimum: float
    maximum: float
    bridged_holes: int
    bridged_samples: int
    spectrum_hz: np.ndarray
    spectrum: np.ndarray
    blocks: int  # periodograms averaged in ``spectrum``

    MIN_BAND_BINS = 16

    def noise_spectrum(self) -> np.ndarray:
        """The noise's periodogram (per bin, like ``spectrum``), coloured or white: in bands a
        third of an octave wide, the lower quartile of ``spectrum`` over that of the noise
        alone (a decay's or a limit cycle's peak fills few of a band's bins); never below
        the white noise measured above a quarter of the rate."""
        f, P = self.spectrum_hz, self.spectrum
        white = (self.noise_std**2 / self.q) if math.isfinite(self.noise_std) else 0.0
        if f.size < 8:
            return np.full(f.size, white)
        q25 = chi2_isf(0.75, 2 * self.blocks) / (2 * self.blocks)  # quartile of the noise alone, over its mean
        # Bands of at least MIN_BAND_BINS bins: a peak fills a few bins, never most of a band.
        centres, levels = [], []
        i = 1
        while i + self.MIN_BAND_BINS <= f.size:
            j = max(i + self.MIN_BAND_BINS, int(np.searchsorted(f, f[i] * 2.0 ** (1 / 3))))
            if f.size - j < self.MIN_BAND_BINS:
                j = f.size
            centres.append(math.sqrt(f[i] * f[j - 1]))
            levels.append(np.percentile(P[i:j], 25) / q25)
            i = j
        if not centres:
            return np.full(f.size, white)
        S = np.interp(f, centres, levels)
        return np.maximum(S, white)

    def band_noise_std(self, f_lo: float, f_hi: float) -> float:
        """Std of the noise of the block means after the band-pass of ``channel_envelope``
        (from ``noise_spectrum``; inf when there is no spectrum to tell)."""
        f = self.spectrum_hz
        if f.size < 8:
            return math.inf
        return float(math.sqrt(np.mean(_band_gain(f, f_lo, f_hi) ** 2 * self.noise_spectrum())))


MAX_CACHED = 1 << 23  # block means kept in memory between the two passes; beyond, the channel is read again


def decimation(sample_rate_hz: float, f_hi: float) -> int:
    """Raw samples per block mean: about 8 block means per period of ``f_hi`` (a block mean is a
    low-pass whose nulls fall on the multiples of the new rate, where aliasing would land at DC)."""
    return max(1, int(sample_rate_hz // (8 * f_hi)))


def decimate(channel: Channel, f_hi: float, chunk: int = 1 << 18) -> Decimated:
    """Block means of ``channel`` (``decimation``) read in chunks, and their statistics. The
    white-noise level of the raw samples is the median over blocks of NOISE_BLOCK means of
    ``spectrum.noise_std`` (above a quarter of the new rate), times sqrt(q)."""
    fs = float(channel.sample_rate_hz)
    q = decimation(fs, f_hi)
    fs_d = fs / q
    st = _Stats()
    data, bads, size = [], [], 0
    for y, bq in _block_means(channel, q, chunk, st):
        size += y.size
        if size <= MAX_CACHED:
            data.append(y)
            bads.append(bq)
        clean = _longest_clean_run(y, bq)
        blocks = clean.size // NOISE_BLOCK
        if blocks:
            sig, f, P = _periodograms(clean[: blocks * NOISE_BLOCK].reshape(blocks, NOISE_BLOCK), fs_d)
            st.noise += sig
            st.add_spectrum(f, P.sum(axis=0), blocks)
        elif 16 <= clean.size and not st.noise:
            sig, f, P = _periodograms(clean[None, :], fs_d)
            st.noise += [v for v in sig if math.isfinite(v)]
            st.short = (f, P[0])
    if size == 0:
        raise NotIdentifiable("record too short for an envelope")
    sigma = median(np.asarray(st.noise)) * math.sqrt(q) if st.noise else math.nan
    f, P = st.spectrum_f, st.spectrum_sum / st.spectrum_n if st.spectrum_n else None
    if P is None:
        f, P = st.short if st.short is not None else (np.zeros(1), np.zeros(1))
    cached = size <= MAX_CACHED
    return Decimated(q, fs_d, size, np.concatenate(data) if cached else None,
                     np.concatenate(bads) if cached else None, sigma, st.n_nan, st.n_holes, st.lo, st.hi,
                     st.bridged_holes, st.bridged_samples, f, P, max(st.spectrum_n, 1))


class _Stats:
    """What ``_block_means`` and ``decimate`` learn on the way through a channel."""

    def __init__(self):
        self.noise: list[float] = []
        self.n_nan = self.n_holes = self.bridged_holes = self.bridged_samples = 0
        self.lo, self.hi = math.inf, -math.inf
        self.spectrum_f = None
        self.spectrum_sum = None
        self.spectrum_n = 0
        self.short = None

    def add_spectrum(self, f, P_sum, n):
        if self.spectrum_sum is None:
            self.spectrum_f, self.spectrum_sum = f, P_sum.copy()
        else:
            self.spectrum_sum += P_sum
        self.spectrum_n += n


def _block_means(channel: Channel, q: int, chunk: int, stats: _Stats | None):
    """(block means, bad) chunk by chunk: holes of at most BRIDGE_MAX samples bridged, longer
    ones held at the last good value and marked bad; ``stats`` (if given) counts them."""
    chunk = max(q, chunk // q * q)
    nan_tail, last = False, math.nan
    n = len(channel)
    for start in range(0, n, chunk):
        x = channel.read(start, min(start + chunk, n))
        bad = np.isnan(x)
        if bad.any():
            x, nb, ns = bridge_short_holes(x)
            bad = np.isnan(x)
            if stats is not None:
                stats.bridged_holes += nb
                stats.bridged_samples += ns
                stats.n_nan += ns + int(bad.sum())
                stats.n_holes += nb + int(np.sum(bad[1:] & ~bad[:-1]) + (bad[0] and not nan_tail))
                if not bad.all():
                    stats.lo, stats.hi = min(stats.lo, float(np.nanmin(x))), max(stats.hi, float(np.nanmax(x)))
            if bad.any():
                x = _hold_fill(x, bad, last)
        elif stats is not None:
            stats.lo, stats.hi = min(stats.lo, float(x.min())), max(stats.hi, float(x.max()))
        nan_tail = bool(bad[-1])
        last = x[-1]
        m = x.size // q * q
        if m == 0:
            continue
        y = block_means(x, q) if q > 1 else x
        if q == 1:
            bq = bad
        else:  # (a clean chunk, the usual one, needs no search for its bad blocks)
            bq = bad[:m].reshape(-1, q).any(axis=1) if bad.any() else np.zeros(m // q, dtype=bool)
        yield y, bq


def _periodograms(blocks: np.ndarray, fs: float) -> tuple[list[float], np.ndarray, np.ndarray]:
    """Hann periodogram of every row of ``blocks`` (per bin, white noise of variance s^2 gives s^2)
    and ``spectrum.noise_std`` of each (the median above fs/4)."""
    n = blocks.shape[1]
    w = np.hanning(n)
    P = np.abs(np.fft.rfft((blocks - blocks.mean(axis=1, keepdims=True)) * w, axis=1)) ** 2 / np.sum(w**2)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f >= fs / 4) & (f < 0.49 * fs)
    if band.sum() < 4:
        return [math.nan] * blocks.shape[0], f, P
    return list(np.sqrt(median(P[:, band], axis=1) / math.log(2))), f, P


def channel_envelope(channel: Channel, *, band_hz: tuple[float, float] = (0.3, 150.0),
                     rate_hz: float = 100.0, chunk: int = 1 << 18, decimated: Decimated | None = None) -> Envelope:
    """Analytic envelope of ``channel`` in the band ``band_hz``, averaged to about ``rate_hz``
    points per second, with the amplitude-weighted instantaneous frequency of each point.

    The channel is block-averaged (``decimate``; pass ``decimated`` to reuse one). The band-pass
    is the magnitude response of a Butterworth high-pass of order 2 at the band's low edge times
    a low-pass of order 6 at its top, applied without phase in the frequency domain on
    overlapping blocks (a margin of 3 / f_lo on both sides), where the analytic signal is also
    made; that signal has no negative frequencies, so it is evaluated at about twice the top of
    the band only (its spectrum folded, which aliases less than the low-pass leaves there)."""
    fs = float(channel.sample_rate_hz)
    f_lo = band_hz[0]
    f_hi = min(band_hz[1], 0.4 * fs)
    dec = decimated if decimated is not None else decimate(channel, f_hi, chunk)
    fs_d = dec.sample_rate_hz
    D = max(1, int(fs_d // (2 * f_hi)))  # complex samples of the analytic signal: fs_d / D
    r = max(1, int(round(fs_d / D / rate_hz)))  # of those per envelope point
    unit = D * r
    margin = -(-int(min(3.0 / f_lo, 60.0) * fs_d) // unit) * unit
    block = max(4 * margin, 1 << 15) // unit * unit
    stream = [(dec.data, dec.bad)] if dec.data is not None else _block_means(channel, dec.q, chunk, None)
    amp, freq, valid = [], [], []
    for z, b in _analytic_blocks(stream, margin, block, fs_d, f_lo, f_hi, D):
        m = (z.size // r) * r
        if m == 0:
            continue
        a2 = z.real**2 + z.imag**2
        dphi = np.angle(z[1:] * np.conj(z[:-1])) * (fs_d / D) / (2 * np.pi)
        dphi = np.append(dphi, dphi[-1:]) if dphi.size else np.zeros(1)
        amp.append(block_means(np.sqrt(a2[:m]), r))
        ws = block_sums(a2[:m], r)
        freq.append(block_sums(a2[:m] * dphi[:m], r) / np.where(ws > 0, ws, 1.0))
        b = np.concatenate([b[: m * D], np.zeros(max(0, m * D - b.size), dtype=bool)])
        valid.append(~b.reshape(-1, unit).any(axis=1))
    if not amp:
        raise NotIdentifiable("record too short for an envelope")
    amplitude, valid = np.concatenate(amp), np.concatenate(valid)
    return Envelope(
        rate_hz=fs_d / unit,
        samples_per_point=dec.q * unit,
        amplitude=amplitude,
        frequency_hz=np.concatenate(freq),
        valid=valid,
        noise_std=dec.noise_std,
        floor=_floor(dec, f_lo, f_hi, amplitude[valid]),
        n_nan=dec.n_nan,
        n_holes=dec.n_holes,
        minimum=dec.minimum,
        maximum=dec.maximum,
        bridged_holes=dec.bridged_holes,
        bridged_samples=dec.bridged_samples,
    )


ENVELOPE_P10 = 0.66  # the 10th percentile of the envelope of noise alone, in its std (white 0.68, AR(1) 0.64)


def _floor(dec: Decimated, f_lo: float, f_hi: float, amplitude: np.ndarray) -> float:
    """The envelope's noise scale: the std of the band-passed noise. The white noise measured
    above a quarter of the rate underestimates coloured noise; the noise's own spectrum
    (``Decimated.noise_spectrum``) is right unless the signal fills the band (a hold's step is
    broadband), and the envelope's 10th percentile is right unless the oscillation never
    stops: the smaller of those two, and never below the white noise."""
    grid = np.linspace(0, dec.sample_rate_hz / 2, 4096)
    frac = float(np.trapezoid(_band_gain(grid, f_lo, f_hi) ** 2, grid) / (dec.sample_rate_hz / 2))
    white = (dec.noise_std / math.sqrt(dec.q)) * math.sqrt(frac)
    quiet = float(np.percentile(amplitude, 10)) / ENVELOPE_P10 if amplitude.size >= 20 else math.inf
    return max(white, min(dec.band_noise_std(f_lo, f_hi), quiet))


def _analytic_blocks(stream, margin: int, block: int, fs: float, f_lo: float, f_hi: float, D: int):
    """(band-passed analytic signal at every D-th sample, bad) of a stream of (samples, bad)
    chunks, in blocks of ``block`` samples, each transformed with ``margin`` samples of context
    on both sides (at the ends of the stream, the stream mirrored: no step to ring)."""
    buf = np.empty(0)
    bad = np.empty(0, dtype=bool)
    offset = 0  # stream index of buf[0]
    done = 0  # stream index up to which output was emitted
    for y, b in stream:
        buf = np.concatenate([buf, y]) if buf.size else y
        bad = np.concatenate([bad, b]) if bad.size else b
        while offset + buf.size >= done + block + margin:
            lo = max(done - margin, offset)
            x = buf[lo - offset: done + block + margin - offset]
            x, left = _mirrored(x, margin - (done - lo), 0)
            yield _analytic_band(x, left + done - lo, block, fs, f_lo, f_hi, D), bad[done - offset: done - offset + block]
            done += block
            cut = done - margin - offset
            if cut > 0:
                buf, bad = buf[cut:], bad[cut:]
                offset += cut
    if offset + buf.size > done:
        lo = max(done - margin, offset)
        x, left = _mirrored(buf[lo - offset:], margin - (done - lo), margin)
        yield _analytic_band(x, left + done - lo, offset + buf.size - done, fs, f_lo, f_hi, D), bad[done - offset:]


def _mirrored(x: np.ndarray, left: int, right: int) -> tuple[np.ndarray, int]:
    """``x`` extended by its mirror image (about its end samples) by up to ``left`` and ``right``
    samples; and how many were put in front."""
    left, right = int(min(max(left, 0), x.size - 1)), int(min(max(right, 0), x.size - 1))
    if left == right == 0:
        return x, 0
    return np.concatenate([x[left:0:-1], x, x[-2:-right - 2:-1] if right else x[:0]]), left


def _band_gain(f: np.ndarray, f_lo: float, f_hi: float) -> np.ndarray:
    """|H(f)| of the envelope's band-pass: the magnitudes of a Butterworth high-pass of order 2
    at f_lo and of a low-pass of order 6 at f_hi (applied without phase)."""
    return f**2 / np.sqrt(f**4 + f_lo**4) / np.sqrt(1.0 + (f / f_hi) ** 12)


@lru_cache(maxsize=8)
def _band_gain_of_rfft(n: int, fs: float, f_lo: float, f_hi: float) -> np.ndarray:
    """``_band_gain`` at the bins of an rfft of length n: the same for every block of a channel,
    made once (read-only)."""
    gain = _band_gain(np.fft.rfftfreq(n, 1.0 / fs), f_lo, f_hi)
    gain.flags.writeable = False
    return gain


def _analytic_band(x: np.ndarray, keep_from: int, keep: int, fs: float, f_lo: float, f_hi: float,
                   D: int) -> np.ndarray:
    """The band-passed analytic signal of ``x`` at every D-th sample, for x[keep_from:keep_from + keep]."""
    x = x - median(x)  # what is left of the rest offset is a small step at the padded ends
    n = D * fast_length(-(-2 * x.size // D))
    X = np.fft.rfft(x, n) * _band_gain_of_rfft(n, fs, f_lo, f_hi)
    z = np.fft.ifft(_folded_analytic_spectrum(X, n, D)) / D
    a = keep_from // D
    return z[a: a + -(-keep // D)]


def _folded_analytic_spectrum(X: np.ndarray, n: int, D: int) -> np.ndarray:
    """The spectrum of every D-th sample of the analytic signal whose real part has the rfft
    ``X`` (length n): the analytic spectrum (no DC, 2 X at the positive frequencies, X at n // 2,
    zero at the negative ones) folded, the sum of its D rows of n / D bins in order. Only the
    rows that hold the positive frequencies are made and added: the rest are zeros (adding
    them changes no sum)."""
    half = n // 2
    width = n // D
    rows = -(-(half + 1) // width)
    Z = np.zeros(rows * width, dtype=complex)
    Z[1:half] = 2 * X[1:half]
    Z[half] = X[half]
    return Z.reshape(rows, width).sum(axis=0) if rows > 1 else Z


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


def find_segments(channel: Channel, events: Iterable = (), **envelope_options) -> tuple[Envelope, tuple[Segment, ...]]:
    """Envelope of ``channel`` and the segments found in it.

    ``events`` are objects with ``time_s`` and ``kind``; those of kind "pluck" split the active
    regions (a pluck's decay runs to the next pluck or to the noise floor). Without them,
    regions split where the envelope rises by a factor 3 or more.
    """
    band = envelope_options.pop("band_hz", (0.3, 150.0))
    f_hi = min(band[1], 0.4 * float(channel.sample_rate_hz))
    dec = decimate(channel, f_hi, envelope_options.get("chunk", 1 << 18))
    env = channel_envelope(channel, band_hz=(band[0], f_hi), decimated=dec, **envelope_options)
    # The high-pass that removes the rest offset answers a pluck's hold (a step) with a slow
    # transient that beats with the oscillation for 1 / f_lo; once the oscillation's frequency
    # is known (the amplitude-weighted median of the loud points), the envelope is made again
    # from the same block means with the high-pass at a fifth of it and the low-pass at eight
    # times it (less noise in the band).
    # A long hold outweighs a short decay at its own (slow) frequency: only points well above
    # the high-pass vote.
    loud = env.valid & (env.amplitude > ON * env.floor) & (env.frequency_hz > 4 * band[0])
    if loud.sum() >= 3:
        f_dom = _weighted_median(env.frequency_hz[loud], env.amplitude[loud] ** 2)
        if f_dom > 8 * band[0]:
            env = channel_envelope(channel, band_hz=(f_dom / 5, min(f_hi, 8 * f_dom)), decimated=dec,
                                   **envelope_options)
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
            f = _weighted_median(env.frequency_hz[a:b], env.amplitude[a:b] ** 2)
            cuts, onset = _rises(env.amplitude[a:b], a, env.rate_hz / f if f > 0 else 1.0, env.rate_hz), "envelope"
        bounds = [a, *cuts, b]
        pieces += [(pa, pb, onset) for pa, pb in zip(bounds[:-1], bounds[1:]) if pb - pa >= 3]
    n = len(channel)
    out = []
    for k, (pa, pb, onset) in enumerate(pieces):
        limit = pieces[k + 1][0] if k + 1 < len(pieces) else env.amplitude.size
        for s in _classify(env, pa, pb, onset):
            stop = s.stop
            if s.regime == "decay" and s.stop == pb:  # the rest after a decay pins the offset and drift
                stop = limit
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
    gap = max(1, int(gap_s * env.rate_hz))
    above_off = (a > OFF * env.floor).copy()
    r = runs(above_off)
    for (_, stop), (start, _) in zip(r[:-1], r[1:]):  # close dips of at most ``gap`` points
        if start - stop <= gap:
            above_off[stop:start] = True
    above_off &= env.valid
    above_on = a > ON * env.floor
    return [(a0, b0) for a0, b0 in runs(above_off) if b0 - a0 >= 3 and above_on[a0:b0].any()]


def _rises(a: np.ndarray, offset: int, period_points: float, rate_hz: float) -> list[int]:
    """Envelope indices where a new pluck starts without an event: the lowest point of a run of
    points after each of which the envelope rises by a factor of 3 or more within a rise window
    (three periods and 0.3 s: a hand, not self-excitation) to at least half the largest
    amplitude of the window before it (smaller rises are modes beating, or a step's transient
    beating with the first swings), and the window after the run's dip 1.2 times as loud on
    average as the window before it."""
    w = _rise_window(period_points, rate_hz)
    if a.size < 3:
        return []
    ahead = window_max(np.concatenate([a[1:], np.zeros(w)]), w)
    behind = window_max(np.concatenate([np.zeros(w), a[:-1]]), w)
    rising = (ahead >= 3 * a) & (ahead >= 0.5 * behind)
    spans: list[list[int]] = []
    for i, j in runs(rising):  # runs less than a rise window apart are one rise
        if spans and i - spans[-1][1] <= w:
            spans[-1][1] = j
        else:
            spans.append([i, j])
    # the dip: the run's lowest point of the envelope averaged over a period
    k = max(1, int(round(period_points)))
    smooth = np.convolve(a, np.ones(k) / k, mode="same") if k > 1 else a
    return [offset + i + int(np.argmin(a[i:j])) for i, j in spans
            if i > 0 and _louder_after(a, i + int(np.argmin(smooth[i:j])), w)]


def _rise_window(period_points: float, rate_hz: float) -> int:
    """Envelope points within which a pluck's rise is complete: three periods and 0.3 s."""
    return int(max(3, 3 * period_points + 0.3 * rate_hz))


def _louder_after(a: np.ndarray, c: int, w: int) -> bool:
    """Whether the envelope's ``w`` points after the dip at ``c`` are on average 1.2 times as loud
    as the ``w`` before it: a pluck. A decay cancelling a limit cycle of its frequency dips to
    the noise too, but recovers more slowly than it fell (|u e^(-s t) + c| is below its mirror
    image about its minimum, so the window after has the lower mean, even for light damping);
    after a pluck it is the louder, by e^(s (T - w)) for plucks T apart."""
    return bool(a[c + 1:c + 1 + w].sum() >= 1.2 * a[max(0, c - w):c].sum())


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

    def seg(i, j, regime, amplitude, points=3):
        # a heavily damped decay stands above the noise for less than a period (zeta 0.5: its
        # amplitude falls 36-fold in one); the fit then uses the record up to the next piece
        shortest = max(0.25 * period, points / env.rate_hz) if regime == "decay" else period
        if (j - i) / env.rate_hz < shortest or amplitude < ON * env.floor:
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
    # a decay that settles into a limit cycle falls fast and then stays: the envelope's later
    # half well below the peak is a decay too (its model holds the limit cycle)
    settles = a.size - reach >= 6 and median(a[(reach + a.size) // 2:]) < a[reach:last + 1].max() / 1.5
    if change < -math.log(1.1) or settles:
        # the release is the envelope's peak (a hold before it is a lower plateau)
        peak = reach + int(np.argmax(a[reach:last + 1]))
        # alone in its piece, two points from its peak on (zeta 0.31 at 24 Hz and 20 dB: above
        # the noise for 40 ms, 4 points of the envelope, its peak the third)
        seg(peak, a.size, "decay", a[peak], points=3 if out else 2)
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
    dt = t - t.mean()
    stt = float(dt @ dt)
    dy = y - y.mean()
    slope = float(dt @ dy) / stt
    r = dy - slope * dt
    return slope, math.sqrt(float(r @ r) / (t.size - 2) / stt)


def block_means(x: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of ``q`` samples (a partial last block is dropped); block j
    belongs to the time of sample j q + (q - 1) / 2."""
    return block_sums(x, q) / q


def block_sums(x: np.ndarray, q: int) -> np.ndarray:
    """Sums of consecutive blocks of ``q`` samples (a partial last block is dropped)."""
    n = x.size // q * q
    blocks = x[:n].reshape(-1, q)
    if q >= 16:  # numpy's (pairwise) sum along the axis
        return blocks.sum(axis=1)
    # a short block: added up column by column, in numpy's order, at a fraction of the time of
    # numpy's sum along a short axis: fewer than 8 terms one after the other; 8 to 15 as 8
    # partial sums added pairwise, then the rest one after the other
    if q < 8:
        out = blocks[:, 0].astype(float)  # a copy
        first = 1
    else:
        c = [blocks[:, j] for j in range(8)]
        out = ((c[0] + c[1]) + (c[2] + c[3])) + ((c[4] + c[5]) + (c[6] + c[7]))
        first = 8
    for j in range(first, q):
        out += blocks[:, j]
    return out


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
    eps of the maximum (eps = 2 %, or 5 noise std if larger, at most 25 %) and lasts while the samples stay
    within 3 eps (hysteresis, so that noise on a hold does not end it early), which is 0.35 rad
    of the swing after the release.
    """
    lo = max(0, int(around - period))
    hi = min(y.size, int(around + period) + 1)
    dev = np.abs(y[lo:hi] - median(y))
    top = dev.max()
    eps = min(max(0.02, 5 * noise / top), 0.25)  # at low SNR at most a quarter: the swing leaves it
    first = int(np.argmax(dev >= top * (1 - eps)))
    below = np.flatnonzero(dev[first:] < top * (1 - 3 * eps))
    return lo + first + (int(below[0]) if below.size else dev.size - first)


def release_changepoint(y: np.ndarray, lo: int, hi: int, free: np.ndarray, noise: float,
                        free_var: np.ndarray | None = None) -> int:
    """The release in ``y[lo:hi]``: ``free`` is a free-decay model of ``y[lo:hi]`` fitted after
    the release and extrapolated back. Every sample from the release r on is explained by it;
    every sample before is explained by the hold, the constant free[r] where the piston was let
    go (its position is continuous), or by nothing (a hand moving it, the rest before a tap), at
    a cost of (2 noise)^2: each costs min((y - free[r])^2, (2 noise)^2). The release is the r
    that minimises that cost plus the squared residuals after it (a change point). A release
    from rest has zero velocity, so the hold's last samples are within the noise of the decay
    and are kept with it: the first swing belongs to the decay. ``free_var`` is the variance of
    the model's prediction (its parameters' errors, extrapolated back): a sample after the
    release then costs its -2 log-likelihood under N(free, noise^2 + free_var) (times noise^2),
    so that a residual within the prediction's error is not taken for the hold, nor a hold the
    far extrapolation cannot tell from the decay for the decay; the cost of a sample explained
    by nothing grows by the same log term (as broad as the prediction there)."""
    seg = y[lo:hi]
    m = seg.size
    if m < 2:
        return lo
    f = free[:m]
    cap = np.full(m, 4 * noise**2)
    r2 = (seg - f) ** 2
    if free_var is not None:  # -2 log-likelihood of N(free, noise^2 + var), in units of noise^2
        ratio = 1.0 + free_var[:m] / noise**2
        r2 = noise**2 * (r2 / (noise**2 * ratio) + np.log(ratio))
        # where the model is that uncertain, "explained by nothing" is as broad: the decay there
        # is the model's if within two of its prediction errors, not the hold's by default
        cap += noise**2 * np.log(ratio)
    tail = np.concatenate([np.cumsum(r2[::-1])[::-1], [0.0]])  # tail[k] = sum of r2[k:]
    idx = np.arange(m)

    def cost(cands):  # ascending candidates: only the samples before the last of them are held
        first, n = int(cands[0]), int(cands[-1])
        held = np.subtract(seg[:n], f[cands, None])  # in place from here: one array, not five
        np.square(held, out=held)
        np.minimum(held, cap[:n], out=held)
        held[:, first:] *= idx[first:n] < cands[:, None]  # every candidate holds the samples before the first
        return held.sum(axis=1) + tail[cands]

    # every candidate, 64 at a time (a coarse grid refined around its best missed the narrow
    # minimum of a slow decay released near its extreme: 34 samples early at 1.59 Hz)
    costs = np.concatenate([cost(c) for c in np.array_split(np.arange(m), max(1, m // 64))])
    return lo + int(np.argmin(costs))
