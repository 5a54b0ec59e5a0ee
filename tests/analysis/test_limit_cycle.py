"""Limit cycles, spectra and amplitude maps of the chapter-3 gas-spring model (section 3.2),
measured with analysis's spectral peak on simulations of eq. 3.11.

Reference numbers are from shared/reference/NOTES.md (recomputed independently of this
project) and from the thesis itself; where the thesis does not reproduce, the test asserts
what the printed equations give and says so.
"""

from __future__ import annotations

import numpy as np
import pytest

from fpse_lab.analysis import limit_cycle as cycles
from fpse_lab.model import gas_spring as gs

ALL_ON = dict(fl=-0.02, fc=0.05, eps=(1, 1, 1))

# --------------------------------------------------------------------------- limit cycles

_CACHE: dict = {}


def _lc(**kw):
    key = tuple(sorted((k, str(v)) for k, v in kw.items()))
    if key not in _CACHE:
        _CACHE[key] = cycles.limit_cycle(**kw)
    return _CACHE[key]


def test_cubic_spring_limit_cycle_appendix_c_both_ics():
    # Fig. 3.7/3.8: kp = kc = 0.1, fl = 0, other nonlinear terms off
    a = _lc(kp=0.1, kc=0.1, x0=(1, 0, 1, 0))
    b = _lc(kp=0.1, kc=0.1, x0=(7, 0, 7, 0))
    for lc in (a, b):
        assert lc.converged
        assert lc.amplitude_xd == pytest.approx(2.885, abs=1e-3)  # NOTES 2.885; thesis 2.82
        assert lc.amplitude_xp == pytest.approx(3.974, abs=1e-3)  # NOTES 3.974; thesis 3.89
        assert lc.omega == pytest.approx(1.4654, abs=2e-4)
        assert lc.frequency_hz == pytest.approx(43.96, abs=0.01)
        assert abs(lc.mean_xd) < 2e-3  # cubic spring only: symmetric cycle
    # same cycle from both initial conditions
    assert a.amplitude_xd == pytest.approx(b.amplitude_xd, rel=1e-5)
    assert a.amplitude_xp == pytest.approx(b.amplitude_xp, rel=1e-5)
    assert a.omega == pytest.approx(b.omega, rel=1e-6)


def test_cubic_spring_limit_cycle_eq_3_8_and_the_thesis_gap():
    lc = _lc(kp=0.1, kc=0.1, x0=(7, 0, 7, 0), coefficients="eq_3_8")
    assert lc.amplitude_xd == pytest.approx(2.89, abs=5e-3)  # NOTES 2.89
    assert lc.amplitude_xp == pytest.approx(3.93, abs=5e-3)  # NOTES 3.93
    # The thesis prints 2.82 / 3.89: about 2.5 % (x_d) and 1 % (x_p) below what the printed
    # equations give with either coefficient set; we keep our value.
    assert lc.amplitude_xd / 2.82 - 1 > 0.02
    assert lc.amplitude_xp / 3.89 - 1 > 0.005


def test_cubic_spring_divided_by_m_p_does_not_give_the_thesis_either():
    c = gs.get_coefficients("eq_3_8")
    lc = _lc(kp=0.1, kc=0.1 / c.m_p, coefficients="eq_3_8")
    assert lc.amplitude_xd == pytest.approx(1.47, abs=0.01)  # NOTES 1.47, far from 2.82
    assert lc.amplitude_xp == pytest.approx(2.00, abs=0.01)  # NOTES 2.00, far from 3.89


@pytest.mark.parametrize(
    "kp, kc, xd, xp, hz, thesis",
    [
        # (kp, kc, our peak x_d, our peak x_p, our Hz, thesis's (x_d, x_p, Hz) where printed)
        (0.0, 0.0, 2.630, 1.667, 22.23, (1.12, 1.53, 24.2)),
        (0.0001, 0.001, 2.626, 1.664, 22.25, (1.14, 1.54, None)),
        (0.01, 0.01, 2.509, 1.603, 22.83, (1.07, 1.46, 25.5)),
    ],
)
def test_all_nonlinear_comparison_does_not_reproduce_the_thesis(kp, kc, xd, xp, hz, thesis):
    """Fig. 3.9-3.11 with eps = 1, fl = -0.02, fc = 0.05.

    OPEN DISCREPANCY (NOTES.md): the printed equations give x_d about 2.6 and x_p about 1.7 at
    22-23 Hz, against the thesis's 1.12 / 1.53 units and 24.2 / 25.5 Hz.  These asserts pin
    what eq. 3.11 as printed gives; they are not tuned to the thesis and they check that the
    gap is real (x_d more than twice the thesis's, and x_d > x_p where the thesis has x_d < x_p).
    """
    lc = _lc(kp=kp, kc=kc, **ALL_ON)
    assert lc.converged
    assert lc.amplitude_xd == pytest.approx(xd, abs=2e-3)
    assert lc.amplitude_xp == pytest.approx(xp, abs=2e-3)
    assert lc.frequency_hz == pytest.approx(hz, abs=0.02)
    # the cycle is offset (quadratic HOT2/HOT3): half peak-to-peak is much smaller than the peak
    assert 1.74 < lc.half_range_xd < 1.80 and 0.55 < lc.mean_xd < 0.65
    t_xd, t_xp, t_hz = thesis
    assert lc.amplitude_xd > 2 * t_xd
    assert lc.amplitude_xd > lc.amplitude_xp and t_xd < t_xp
    if t_hz is not None:
        assert t_hz - lc.frequency_hz > 1.0


def test_all_nonlinear_trend_with_stiffness_matches_the_thesis_qualitatively():
    # Thesis: the stiffer spring (0.01 / 0.01) lowers both amplitudes by about 5 % and raises
    # the frequency by about 5 %.  The printed equations give 4.6 % / 3.9 % and +2.7 %.
    soft = _lc(kp=0.0, kc=0.0, **ALL_ON)
    stiff = _lc(kp=0.01, kc=0.01, **ALL_ON)
    assert 1 - stiff.amplitude_xd / soft.amplitude_xd == pytest.approx(0.046, abs=0.002)
    assert 1 - stiff.amplitude_xp / soft.amplitude_xp == pytest.approx(0.039, abs=0.002)
    assert stiff.frequency_hz / soft.frequency_hz - 1 == pytest.approx(0.027, abs=0.002)


def test_spectrum_peak_agrees_with_crossing_frequency():
    lc = _lc(kp=0.1, kc=0.1, x0=(1, 0, 1, 0))
    t, X = gs.simulate(300.0, (1, 0, 1, 0), kp=0.1, kc=0.1, t_eval=np.linspace(100, 300, 4001))
    f, a = cycles.spectrum(t, X[2])
    assert f[np.argmax(a)] == pytest.approx(lc.frequency_hz, abs=0.05)
    assert a.max() == pytest.approx(lc.amplitude_xp, rel=0.05)  # fundamental of a near-sinusoid
    with pytest.raises(ValueError, match="evenly spaced"):
        cycles.spectrum(np.array([0.0, 1.0, 3.0]), np.zeros(3))


def test_limit_cycle_rejects_a_window_longer_than_the_run():
    with pytest.raises(ValueError, match="window must be"):
        cycles.limit_cycle(kp=0.1, kc=0.1, t_end=50.0, window=60.0)


# --------------------------------------------------------------------------- amplitude map


def test_amplitude_map_vectorised_matches_point_by_point():
    kp = [0.0, 0.01, 0.4]
    kc = [0.0, 0.01]
    m = cycles.amplitude_map(kp, kc)  # fl = -0.02, fc = 0.05, eps = 1 (Fig. 3.12)
    assert m.amplitude_xd.shape == m.amplitude_xp.shape == (3, 2)
    for (i, j), (kpi, kcj) in {(0, 0): (0.0, 0.0), (1, 1): (0.01, 0.01)}.items():
        lc = _lc(kp=kpi, kc=kcj, **ALL_ON)
        assert m.amplitude_xd[i, j] == pytest.approx(lc.amplitude_xd, rel=1e-5)
        assert m.amplitude_xp[i, j] == pytest.approx(lc.amplitude_xp, rel=1e-5)
        assert m.frequency_hz[i, j] == pytest.approx(lc.frequency_hz, rel=1e-5)
        assert m.converged[i, j] and not m.origin_stable[i, j]
    # kp = 0.4 is beyond the Hopf point kp = 0.2636 at fl = -0.02: the response dies out
    assert gs.hopf_point("kp", fl=-0.02).value == pytest.approx(0.2636, abs=1e-4)
    assert m.origin_stable[2].all()
    assert (m.amplitude_xd[2] < 1e-3).all() and (m.amplitude_xp[2] < 1e-3).all()
    # more cubic stiffness, smaller amplitude (Fig. 3.12)
    assert m.amplitude_xd[0, 1] < m.amplitude_xd[0, 0]
