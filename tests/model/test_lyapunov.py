"""The first Lyapunov coefficient against textbook normal forms, and on the engine."""

import math

import numpy as np
import pytest

from fpse_lab.model import lyapunov
from fpse_lab.model.lyapunov import cycles, engine_lyapunov, first_lyapunov


def test_van_der_pol():
    # x'' - (mu - x^2) x' + x = 0 at mu = 0: supercritical, amplitude 2 sqrt(mu). With q's x
    # component 1 (x = 2 Re z) that is d rho/dt = mu/2 rho - rho^3 / 2: l1 = -1/2.
    ly = first_lyapunov(lambda y: np.array([y[1], -y[0] - y[0] ** 2 * y[1]]), np.zeros(2), q_index=(0,))
    assert ly.l1 == pytest.approx(-0.5, rel=1e-5) and ly.omega == pytest.approx(1.0)
    assert ly.onset == "supercritical"


def test_guckenheimer_holmes_with_quadratic_terms():
    # x' = -w y + f, y' = w x + g: Guckenheimer & Holmes (3.4.11) give a; with x = 2 Re z, l1 = 4 a / w.
    w = 1.7
    c = dict(fxx=0.3, fxy=-0.7, fyy=0.4, gxx=0.9, gxy=0.2, gyy=-0.5, fxxx=0.6, fxyy=-1.1, gxxy=0.8, gyyy=0.35)

    def rhs(v):
        x, y = v
        f = c["fxx"] * x * x / 2 + c["fxy"] * x * y + c["fyy"] * y * y / 2 + c["fxxx"] * x**3 / 6 + c["fxyy"] * x * y * y / 2
        g = c["gxx"] * x * x / 2 + c["gxy"] * x * y + c["gyy"] * y * y / 2 + c["gxxy"] * x * x * y / 2 + c["gyyy"] * y**3 / 6
        return np.array([-w * y + f, w * x + g])

    a = ((c["fxxx"] + c["fxyy"] + c["gxxy"] + c["gyyy"]) / 16
         + (c["fxy"] * (c["fxx"] + c["fyy"]) - c["gxy"] * (c["gxx"] + c["gyy"]) - c["fxx"] * c["gxx"] + c["fyy"] * c["gyy"]) / (16 * w))
    assert first_lyapunov(rhs, np.zeros(2), q_index=(0,)).l1 == pytest.approx(4 * a / w, rel=1e-5)


def test_nonsmooth_term_is_averaged():
    # x'' + x = -c x'|x'|: averaging gives d r/dt = -4 c r^2 / (3 pi), i.e. K = -8 c / (3 pi) for rho = r/2.
    cc = 0.3
    ly = first_lyapunov(lambda y: np.array([y[1], -y[0]]), np.zeros(2), q_index=(0,),
                        nonsmooth=lambda y: np.array([0.0, -cc * y[1] * abs(y[1])]))
    assert ly.nonsmooth_exponent == pytest.approx(2.0, abs=1e-6)
    assert ly.nonsmooth == pytest.approx(-8 * cc / (3 * math.pi), rel=1e-4)
    assert ly.onset == "supercritical"


def test_normal_form_cycles():
    # sigma - rho^2 = 0 (Van der Pol's form, w l1 = -1): one stable cycle at sqrt(sigma).
    assert cycles(0.04, 0.0, 2.0, -1.0) == [(pytest.approx(0.2), True)]
    # sigma + K rho - ... with K > 0 and sigma < 0: an unstable threshold at -sigma / K.
    (r, stable), (r2, stable2) = cycles(-0.01, 0.5, 2.0, -1.0)  # -0.01 + 0.5 rho - rho^2 = 0
    assert r == pytest.approx((0.5 - math.sqrt(0.21)) / 2, rel=1e-9) and not stable
    assert r2 == pytest.approx((0.5 + math.sqrt(0.21)) / 2, rel=1e-9) and stable2


def test_engine_coefficient_does_not_depend_on_the_difference_step(params):
    # A config2 variant with a 0.2 mm displacer rod, at its Hopf point in T_h (about 454 K).
    from fpse_lab.model import scans
    p = params("config2", a_r=math.pi * 0.0002**2 / 4)
    c = scans.hot_temperature_scan(p, n=60).first("above")
    at = p.with_hot_temperature(c.value)
    a, b = engine_lyapunov(at, 1e-3), engine_lyapunov(at, 5e-4)  # the default step and half of it
    assert a.l1 == pytest.approx(b.l1, rel=1e-4) and a.nonsmooth == pytest.approx(b.nonsmooth, rel=1e-6)
    assert lyapunov.length_scale(at) < at.z_d0
