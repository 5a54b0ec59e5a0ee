"""The numpy-only helpers of identification against independent computations (closed forms,
brute force, the definitions), and identify's import staying free of scipy."""

import math
import subprocess
import sys

import numpy as np
import pytest

from fpse_lab.analysis import dsp
from fpse_lab.analysis.decay import Structure, fit_structure


@pytest.mark.parametrize("x, dof", [(0.3, 1), (4.0, 1), (40.0, 1), (0.5, 2), (13.8, 2), (3.0, 5), (25.0, 7), (900.0, 3)])
def test_chi_square_survival_against_closed_forms(x, dof):
    # dof 1: erfc(sqrt(x/2)); odd dof by the recurrence Q(a+1, h) = Q(a, h) + h^a e^-h / Gamma(a+1)
    # (Abramowitz & Stegun 6.5.21); even dof: the Poisson sum e^-h sum_k h^k / k!
    h = x / 2
    if dof % 2:
        q, a = math.erfc(math.sqrt(h)), 0.5
        while a < dof / 2:
            q += math.exp(a * math.log(h) - h - math.lgamma(a + 1))
            a += 1
    else:
        q = math.exp(-h) * sum(h**k / math.factorial(k) for k in range(dof // 2))
    assert dsp.chi2_sf(x, dof) == pytest.approx(q, rel=1e-10, abs=1e-300)
    if q > 1e-300:
        assert dsp.chi2_logsf(x, dof) == pytest.approx(math.log(q), rel=1e-9)
        assert dsp.chi2_isf(q, dof) == pytest.approx(x, rel=1e-2)  # its inverse, p to 3 digits


def test_log_survival_does_not_underflow():
    assert dsp.chi2_logsf(3000.0, 2) == pytest.approx(-1500.0)


def test_savitzky_golay_is_the_local_polynomial_fit():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(200))
    window, order, delta = 15, 3, 0.01
    m = window // 2
    for deriv in (0, 1, 2):
        y = dsp.savgol(x, window, order, deriv, delta)
        for n in (0, 3, 50, 120, 199):  # the ends from the first and last window's polynomial
            lo = min(max(n - m, 0), x.size - window)
            u = (np.arange(lo, lo + window) - n) * delta
            p = np.polynomial.Polynomial.fit(u, x[lo:lo + window], order, domain=[-1, 1], window=[-1, 1])
            assert y[n] == pytest.approx(p.deriv(deriv)(0.0), rel=1e-8, abs=1e-8)


def test_peaks_by_brute_force():
    rng = np.random.default_rng(4)
    x = np.round(rng.standard_normal(400) * 3) / 3  # ties and flat tops
    for distance in (1, 4, 25):
        got = dsp.peaks(x, distance)
        # every kept index is a local maximum (middle of a flat top), none within distance of a higher one
        top = dsp.local_maxima(x)
        assert set(got) <= set(top)
        assert np.all(np.diff(got) >= distance)
        for i in top:  # every dropped maximum has a kept one at least as high within distance
            if i not in got:
                near = got[np.abs(got - i) < distance]
                assert near.size and x[near].max() >= x[i]


def test_analytic_signal_of_a_tone_and_the_lowpass_magnitude():
    t = np.arange(4000) / 1000.0
    x = np.cos(2 * math.pi * 7.0 * t + 0.3)
    z = dsp.analytic_signal(x)[500:-500]  # half a second from the abrupt ends: their ripple is small
    assert np.abs(z) == pytest.approx(1.0, abs=5e-3)
    assert np.angle(z * np.exp(-1j * (2 * math.pi * 7.0 * t[500:-500] + 0.3))) == pytest.approx(0.0, abs=5e-3)
    y = dsp.zero_phase_lowpass(x + np.cos(2 * math.pi * 80.0 * t), 20.0, 1000.0, order=4, pad=200)
    # |H|^2 of a Butterworth of order 4: 1 / (1 + (f / fc)^8): 7 Hz passes, 80 Hz is gone
    gain7, gain80 = 1 / (1 + (7 / 20) ** 8), 1 / (1 + (80 / 20) ** 8)
    assert y[500:-500] == pytest.approx(gain7 * x[500:-500] + gain80 * np.cos(2 * math.pi * 80 * t[500:-500]), abs=3e-3)


def test_one_step_fit_keeps_theta_and_solves_the_rest():
    t = np.arange(300) / 100.0
    y = 0.5 + np.exp(-0.7 * t) * np.cos(9.0 * t)
    f = fit_structure(t, y, [0.7, 9.0], Structure(0, 1, False), iterate=False)
    assert f.theta == pytest.approx([0.7, 9.0])
    assert f.beta[0] == pytest.approx(0.5, abs=1e-9) and f.amplitude(0)[0] == pytest.approx(1.0, rel=1e-9)


def test_identify_imports_no_scipy():
    """scipy.signal alone costs about a second to import on this machine: identify uses numpy only."""
    code = ("import sys, fpse_lab.analysis.identify, fpse_lab.runs.reader; "
            "print(sorted(m for m in sys.modules if m.startswith('scipy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1000, 75001])
def test_median_is_numpys(n):
    rng = np.random.default_rng(n)
    for x in (rng.standard_normal(n) * 1e-3 + 1.5, np.round(rng.standard_normal(n), 1)):  # ties too
        assert dsp.median(x) == np.median(x)
    assert math.isnan(dsp.median(np.append(rng.standard_normal(n), np.nan)))
    assert math.isnan(dsp.median(np.empty(0)))


@pytest.mark.parametrize("w", [1, 2, 3, 7, 8, 9, 64, 75, 200])
def test_window_max_is_the_maximum_of_every_window(w):
    x = np.random.default_rng(w).standard_normal(200)
    expected = [x[i:i + w].max() for i in range(x.size - w + 1)]
    assert np.array_equal(dsp.window_max(x, w), expected)


def test_robust_std_is_the_noise_std_beside_a_few_loud_samples():
    """1.4826 MAD: the std of Gaussian noise within its sampling error, whatever 2 % of loud
    samples (a decay's first swing) sit among it; the plain std is far off."""
    from fpse_lab.analysis.dsp import robust_std

    x = np.random.default_rng(4).standard_normal(20000)
    x[:400] = 50.0
    assert abs(robust_std(x) - 1.0) < 0.05
    assert np.std(x) > 5


def test_runs_of_all_true_and_with_holes():
    from fpse_lab.analysis.dsp import runs

    assert runs(np.ones(5, bool)) == [(0, 5)]
    assert runs(np.ones(0, bool)) == []
    assert runs(np.array([1, 1, 0, 1, 0, 0, 1], bool)) == [(0, 2), (3, 4), (6, 7)]


@pytest.mark.parametrize("x0", [[-1.2, 1.0], [0.0, 0.0], [2.0, -1.5]])
def test_nelder_mead_is_scipys(x0):
    """The same simplex steps as scipy's Nelder-Mead: the same minimiser of Rosenbrock's
    function from each start, and of a shifted quadratic in three dimensions."""
    from scipy.optimize import minimize

    def rosen(x):
        return float((1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2)

    ours = dsp.nelder_mead(rosen, x0, xatol=1e-8, fatol=1e-12)
    theirs = minimize(rosen, x0, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-12}).x
    np.testing.assert_allclose(ours, theirs, atol=1e-6)
    np.testing.assert_allclose(ours, [1.0, 1.0], atol=1e-5)
    c = np.array([0.3, -2.0, 5.0])
    q = dsp.nelder_mead(lambda v: float(np.sum((v - c) ** 2 * [1.0, 4.0, 9.0])), [*x0, 1.0], xatol=1e-9, fatol=1e-14)
    np.testing.assert_allclose(q, c, atol=1e-7)
