"""Chapter-3 reduced gas-spring model (eq. 3.8-3.11, Appendix C).

Reference numbers are from shared/reference/NOTES.md (recomputed independently of this
project) and from the thesis itself; where the thesis does not reproduce, the test asserts
what the printed equations give and says so.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from fpse_lab.model import gas_spring as gs

ALL_ON = dict(fl=-0.02, fc=0.05, eps=(1, 1, 1))


# --------------------------------------------------------------------------- Jacobian


def test_jacobian_appendix_c_entries():
    J = gs.jacobian(kp=0.1, fl=-0.1)
    expected = np.array(
        [
            [0, 1, 0, 0],
            [-0.389, -1.598, -1.302, 1.182],
            [0, 0, 0, 1],
            [0.614, 0, -1.056 - 0.1 / 0.257, -0.1 / 0.257],
        ]
    )
    np.testing.assert_allclose(J, expected, rtol=0, atol=1e-15)


def test_jacobian_eq_3_8_entries():
    J = gs.jacobian(kp=0.26, fl=0.26, coefficients="eq_3_8")
    np.testing.assert_allclose(J[1], [-0.38, -1.60, -1.30, 1.20], atol=1e-15)
    np.testing.assert_allclose(J[3], [0.62, 0.0, -1.06 - 1.0, 1.0], atol=1e-15)


def test_unknown_coefficient_set_is_an_error():
    with pytest.raises(ValueError, match="unknown coefficient set"):
        gs.jacobian(coefficients="ulusoy")


@pytest.mark.parametrize(
    "coefficients, fl, expected",
    [
        # NOTES table; the thesis prints 0.14 +- 1.01i, -0.94 +- 0.66i and -0.99 +- 0.76i, +-0.94i
        ("appendix_c", 0.0, [-0.937 - 0.659j, -0.937 + 0.659j, 0.138 - 1.010j, 0.138 + 1.010j]),
        ("eq_3_8", 0.0, [-0.939 - 0.660j, -0.939 + 0.660j, 0.139 - 1.005j, 0.139 + 1.005j]),
        ("appendix_c", -0.1, [-0.988 - 0.768j, -0.988 + 0.768j, -0.005 - 0.932j, -0.005 + 0.932j]),
        ("eq_3_8", -0.1, [-0.991 - 0.768j, -0.991 + 0.768j, -0.002 - 0.929j, -0.002 + 0.929j]),
    ],
)
def test_eigenvalues_at_kp_0_1(coefficients, fl, expected):
    ev = gs.eigenvalues(kp=0.1, fl=fl, coefficients=coefficients)
    expected = np.array(expected)
    # NOTES rounds to 3 decimals: each part within half a unit in the last place
    np.testing.assert_allclose(ev.real, expected.real, rtol=0, atol=5.01e-4)
    np.testing.assert_allclose(ev.imag, expected.imag, rtol=0, atol=5.01e-4)


# --------------------------------------------------------------------------- Hopf points


@pytest.mark.parametrize(
    "vary, kp, fl, coefficients, expected",
    [
        ("fl", 0.0, 0.0, "appendix_c", -0.2215),  # thesis: about -0.22 (= Ulusoy)
        ("kp", 0.0, 0.0, "appendix_c", 0.3977),  # thesis: about 0.40
        ("fl", 0.1, 0.0, "appendix_c", -0.0957),  # thesis: about -0.10
        ("fl", 0.0, 0.0, "eq_3_8", -0.2290),
        ("kp", 0.0, 0.0, "eq_3_8", 0.3948),
        ("fl", 0.1, 0.0, "eq_3_8", -0.0986),
    ],
)
def test_hopf_points(vary, kp, fl, coefficients, expected):
    h = gs.hopf_point(vary, kp=kp, fl=fl, coefficients=coefficients)
    assert h.parameter == vary
    assert h.value == pytest.approx(expected, abs=5e-5)
    assert h.equilibrium_at_origin and h.one_imaginary_pair and h.transversal and h.is_hopf
    assert abs(h.eigenvalue.real) < 1e-9
    assert h.omega == pytest.approx(h.eigenvalue.imag)
    # the other pair is a damped complex pair (condition ii of section 3.1)
    assert len(h.other_eigenvalues) == 2
    assert all(z.real < -0.5 and abs(z.imag) > 0.3 for z in h.other_eigenvalues)
    # and the Jacobian at the reported point really has +- i omega
    ev = gs.eigenvalues(h.kp, h.fl, coefficients)
    assert np.min(np.abs(ev - 1j * h.omega)) < 1e-9


def test_hopf_point_frequencies_and_crossing_directions():
    h_fl = gs.hopf_point("fl", kp=0.0)
    h_kp = gs.hopf_point("kp", fl=0.0)
    # less load damping (fl -> 0) destabilises, a stiffer spring stabilises
    assert h_fl.crossing_speed == pytest.approx(0.5631, abs=1e-4)
    assert h_kp.crossing_speed == pytest.approx(-0.1963, abs=1e-4)
    assert h_fl.omega == pytest.approx(0.7261, abs=1e-4)
    assert h_fl.frequency_hz == pytest.approx(0.7261 * 30, abs=3e-3)
    assert h_kp.omega == pytest.approx(1.4660, abs=1e-4)


@pytest.mark.parametrize("vary, kp, fl", [("fl", 0.0, 0.0), ("kp", 0.0, 0.0), ("fl", 0.1, 0.0), ("kp", 0.0, -0.05)])
def test_crossing_speed_matches_finite_difference(vary, kp, fl):
    h = gs.hopf_point(vary, kp=kp, fl=fl)
    d = 1e-6
    lo = {"kp": h.kp, "fl": h.fl}
    hi = dict(lo)
    lo[vary] -= d
    hi[vary] += d
    fd = (gs.eigenvalues(**hi).real.max() - gs.eigenvalues(**lo).real.max()) / (2 * d)
    assert h.crossing_speed == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("kp", [0.6, 0.8])
def test_no_crossing_for_stiff_springs_raises(kp):
    # Fig. 3.4 (c), (d): beyond kp = 0.3977 no pair crosses for fl in [-1, 0]
    with pytest.raises(ValueError, match=r"no crossing.*fl in \[-1.0, 0.0\].*kp=" + str(kp)):
        gs.hopf_point("fl", kp=kp)


def test_root_locus_shape_and_crossing():
    values = np.linspace(-1.0, 0.0, 101)
    ev = gs.root_locus("fl", values, kp=0.0)
    assert ev.shape == (101, 4) and np.iscomplexobj(ev)
    max_re = ev.real.max(axis=1)
    crossing = values[np.argmax(max_re > 0)]  # first fl with an unstable pair
    assert -0.2215 < crossing <= -0.2215 + 0.01
    np.testing.assert_allclose(ev[50], gs.eigenvalues(kp=0.0, fl=-0.5))
    with pytest.raises(ValueError, match="vary must be"):
        gs.root_locus("kc", values)


# --------------------------------------------------------------------------- the equations


def test_pressure_loss_enters_through_c1_c2_and_hot1():
    # Linear part of the printed Delta P times A_d/m_d is the Jacobian's velocity column:
    # the displacer equation (A.26) has no other velocity dependence.
    c = gs.get_coefficients("appendix_c")
    ratio_c1 = c.c1 / gs.PRESSURE_LOSS_COEFFS[(1, 0)]
    ratio_c2 = c.c2 / gs.PRESSURE_LOSS_COEFFS[(0, 1)]
    assert ratio_c1 == pytest.approx(57.07, abs=0.01)
    assert ratio_c2 == pytest.approx(ratio_c1, rel=0.02)  # equal within the 2-digit rounding of 0.021
    # Cubic part times about the same factor is HOT1 (51-57 with the printed rounding)
    ratios = [gs.HOT1_COEFFS[k] / gs.PRESSURE_LOSS_COEFFS[k] for k in gs.HOT1_COEFFS]
    assert all(50 < r < 58 for r in ratios)
    assert set(gs.HOT1_COEFFS) == {k for k in gs.PRESSURE_LOSS_COEFFS if sum(k) == 3}


def test_rhs_is_eq_3_11_term_by_term():
    rng = np.random.default_rng(1)
    X = rng.normal(scale=2.0, size=(4, 50))
    kp, kc, fl, fc, eps = 0.3, 0.7, -0.04, 0.05, (0.5, 2.0, 3.0)
    c = gs.get_coefficients("eq_3_8")
    got = gs.rhs(0.0, X, kp, kc, fl, fc, eps, "eq_3_8")
    x1, x2, x3, x4 = X
    lin = gs.jacobian(kp, fl, "eq_3_8") @ X
    d2 = lin[1] + eps[0] * gs.hot1(x2, x4) + eps[1] * gs.hot2(x1, x3)
    d4 = lin[3] - fc / c.m_p * x3**2 * x4 + eps[2] * gs.hot3(x1, x3) - kc * x3**3
    np.testing.assert_allclose(got, np.array([x2, d2, x4, d4]), rtol=1e-13, atol=1e-12)
    # vectorised and scalar evaluation agree
    np.testing.assert_allclose(gs.rhs(0.0, X[:, 7], kp, kc, fl, fc, eps, "eq_3_8"), got[:, 7], rtol=1e-14)
    # per-point parameter arrays broadcast
    kcs = np.linspace(0, 1, 50)
    got_b = gs.rhs(0.0, X, kp, kcs, fl, fc, eps, "eq_3_8")
    np.testing.assert_allclose(got_b[3] - got[3], -(kcs - kc) * x3**3, atol=1e-12)


def test_grid_rhs_matches_rhs():
    # the vectorised right-hand side used by amplitude_map is the same eq. 3.11
    rng = np.random.default_rng(2)
    n = 30
    X = rng.normal(scale=2.0, size=(4, n))
    kp, kc = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    for eps in [(1.0, 1.0, 1.0), (0.5, 0.0, 2.0), (0.0, 0.0, 0.0)]:
        f = gs._grid_rhs(kp, kc, -0.03, 0.07, eps, gs.get_coefficients("eq_3_8"))
        want = gs.rhs(0.0, X, kp, kc, -0.03, 0.07, eps, "eq_3_8")
        np.testing.assert_allclose(f(0.0, X.ravel()).reshape(4, n), want, rtol=1e-13, atol=1e-12)


def test_cubic_spring_is_not_divided_by_m_p():
    # eq. 3.11 prints -kc x3^3 (no /0.26), unlike kp/0.26 and fc/0.26
    x = np.array([0.0, 0.0, 2.0, 0.0])
    d = gs.rhs(0.0, x, kc=1.0) - gs.rhs(0.0, x, kc=0.0)
    assert d[3] == pytest.approx(-8.0, abs=1e-14)
    d = gs.rhs(0.0, x, kp=1.0) - gs.rhs(0.0, x, kp=0.0)
    assert d[3] == pytest.approx(-2.0 / 0.257, abs=1e-12)


def test_simulate_linear_matches_matrix_exponential():
    x0 = np.array([1.0, 0.0, 1.0, 0.0])
    t, X = gs.simulate(20.0, x0, kp=0.1, fl=-0.05, t_eval=[0.0, 7.0, 20.0])
    assert X.shape == (4, 3)
    J = gs.jacobian(0.1, -0.05)
    for k, tk in enumerate(t):
        np.testing.assert_allclose(X[:, k], expm(J * tk) @ x0, rtol=1e-7, atol=1e-9)
    t, X = gs.simulate(10.0, x0, kp=0.1, t_eval=11)
    np.testing.assert_allclose(t, np.arange(11.0))
    with pytest.raises(ValueError, match="x0 must have 4 entries"):
        gs.simulate(1.0, (1, 0, 1))


def test_to_hz_uses_the_30_hz_design_frequency():
    assert gs.to_hz(1.0) == pytest.approx(30.0)
    np.testing.assert_allclose(gs.to_hz(np.array([0.5, 2.0])), [15.0, 60.0])
