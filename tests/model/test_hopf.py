"""The one crossing finder on families whose Hopf points are known in closed form."""

import math

import numpy as np
import pytest

from fpse_lab.model.hopf import critical_pair, eigenvalue_speed, find_crossings


def oscillator(mu, w=2.0):
    """x'' - mu x' + w^2 x = 0: eigenvalues mu/2 +- i sqrt(w^2 - mu^2/4), a Hopf point at mu = 0."""
    return np.array([[0.0, 1.0], [-w * w, mu]])


def test_crossing_of_a_damped_oscillator():
    (c,) = find_crossings(oscillator, np.linspace(-1.0, 0.7, 12))
    assert c.value == pytest.approx(0.0, abs=1e-12)
    assert c.onset == "above" and c.omega == pytest.approx(2.0) and c.speed == pytest.approx(0.5)
    (c,) = find_crossings(lambda m: oscillator(-m), np.linspace(-1.0, 0.7, 12))
    assert c.onset == "below" and c.speed == pytest.approx(-0.5)


def test_two_oscillators_exchanging_the_lead_are_not_a_crossing():
    # Block-diagonal: one pair always at Re = -1, the other crossing at mu = 0.3; the maximum of
    # the real parts jumps where the two cross each other at -1, which is not a Hopf point.
    def j(mu):
        out = np.zeros((4, 4))
        out[:2, :2] = oscillator(-2.0, 3.0)
        out[2:, 2:] = oscillator(2 * (mu - 0.3), 1.0)
        return out

    cs = find_crossings(j, np.linspace(-2.0, 1.0, 31))
    assert [round(c.value, 9) for c in cs] == [0.3]
    assert len(cs[0].others) == 2 and all(z.real == pytest.approx(-1.0) for z in cs[0].others)


def test_a_pair_turning_real_is_not_a_crossing():
    # x'' + 2 x' + k x: complex for k > 1, real (overdamped) below: no sign change of an oscillatory pair.
    assert find_crossings(lambda k: np.array([[0.0, 1.0], [-k, -2.0]]), np.linspace(0.1, 5.0, 20)) == []


def test_eigenvalue_speed_is_the_derivative_of_the_real_part():
    def j(a):
        return np.array([[a, -3.0, 0.2], [3.0, 0.5 * a, 0.1], [0.0, 0.3, -2.0]])

    lam, _, _ = critical_pair(j(0.4))
    h = 1e-6
    fd = (critical_pair(j(0.4 + h))[0].real - critical_pair(j(0.4 - h))[0].real) / (2 * h)
    assert eigenvalue_speed(j, 0.4) == pytest.approx(fd, rel=1e-6)
    assert math.isfinite(lam.imag) and lam.imag > 0
