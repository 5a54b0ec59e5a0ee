"""Spectral peak, half-power damping, noise level and matrix pencil on known signals."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.spectrum import half_power, matrix_pencil, noise_std, spectral_peak

FS = 1000.0


def test_candan_peak_of_a_tone_between_bins():
    n = 1000
    t = np.arange(n) / FS
    f0 = 12.37  # 0.37 bin off the grid
    peak = spectral_peak(np.cos(2 * math.pi * f0 * t + 0.4) + 0.5, FS, 1e-9)
    assert peak.freq_hz == pytest.approx(f0, abs=2e-3 * peak.resolution_hz)


def test_peak_stderr_matches_its_spread(rng):
    n, noise = 800, 0.3
    t = np.arange(n) / FS
    clean = np.cos(2 * math.pi * 20.3 * t)
    peaks = [spectral_peak(clean + noise * rng.standard_normal(n), FS, noise) for _ in range(80)]
    spread = np.std([p.freq_hz for p in peaks])
    assert np.mean([p.stderr_hz for p in peaks]) == pytest.approx(spread, rel=0.25)


def test_half_power_damping_of_a_light_decay(make, rng):
    zeta, fn = 0.01, 8.0
    t = np.arange(30000) / FS  # the decay ends well inside the record
    x = make.synth(t, 0.3, [make.mode(zeta, fn)], 0.0, rng)
    hp = half_power(x, FS, 1e-6)
    assert hp.mode.zeta == pytest.approx(zeta, rel=0.03)
    assert hp.mode.fn_hz == pytest.approx(fn, rel=1e-3)


def test_half_power_stderr_matches_its_spread(make, rng):
    t = np.arange(6000) / FS
    m = make.mode(0.03, 10.0)
    noise = 0.05
    zetas, ses = [], []
    for _ in range(60):
        hp = half_power(make.synth(t, 0.0, [m], noise, rng), FS, noise)
        zetas.append(hp.mode.zeta)
        ses.append(hp.mode.zeta_stderr)
    assert np.mean(ses) == pytest.approx(np.std(zetas), rel=0.25)


def test_noise_level_under_a_signal(make, rng):
    t = np.arange(5000) / FS
    x = make.synth(t, 2.0, [make.mode(0.05, 15.0, amplitude=3.0)], 0.02, rng)
    assert noise_std(x, 15.0, FS) == pytest.approx(0.02, rel=0.06)


def test_matrix_pencil_separates_piston_and_displacer(make, rng):
    t = np.arange(4000) / FS
    piston = make.mode(0.05, 5.6)
    displacer = make.mode(0.02, 3.1, amplitude=0.2, phase=-0.5)
    x = make.synth(t, 1.0, [piston, displacer], 1e-3, rng)
    p = matrix_pencil(x, FS, 1e-3, 5.6)
    assert len(p.modes) >= 2
    strongest, second = p.modes[0], p.modes[1]
    assert strongest.mode.fn_hz == pytest.approx(5.6, rel=1e-3)
    assert strongest.mode.zeta == pytest.approx(0.05, rel=0.01)
    assert second.mode.fn_hz == pytest.approx(3.1, rel=1e-3)
    assert second.mode.zeta == pytest.approx(0.02, rel=0.03)
    assert second.amplitude == pytest.approx(0.2, rel=0.05)
    assert p.offset == pytest.approx(1.0, abs=0.01)


@pytest.mark.filterwarnings("error")
@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(8, 64), elements=st.floats(-1e3, 1e3)))
def test_peak_lies_within_half_a_bin_of_the_strongest(x):
    """Whatever the record (noise, 16 samples of it even), the peak is within half a bin of its
    strongest bin, so never past the Nyquist frequency, and no numpy warning escapes (a
    denominator of 1e-300 overflowed). The interpolation alone put a noise
    peak of 16 block means at 200 Hz at 654 Hz (a zeta-0.5 decay's release then searched at it)."""
    try:
        peak = spectral_peak(x, 200.0, 1.0, stderr=False)
    except NotIdentifiable:
        return
    X = np.abs(np.fft.rfft(x - x.mean()))
    k = 1 + int(np.argmax(X[1:X.size - 1]))
    assert abs(peak.freq_hz / peak.resolution_hz - k) <= 0.5 + 1e-9
    assert 0 < peak.freq_hz <= 100.0
