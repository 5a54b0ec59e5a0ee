"""The two-DOF engine: every form of its equations against the one source and against the
thesis's equations written out independently here; then against linear theory and NOTES.md."""

import math

import numpy as np
import pytest

from fpse_lab.model import engine, integrate, magnetic, schmidt

ROD = {"a_r": math.pi * 0.003**2 / 4, "c_d": 0.02, "f_c": 5e3, "k_x": -5.0}


def reference_rhs(p, y, force=0.0):
    """Eq. 4.2-4.3 (with the rod of eq. 2.30) from the docstring, term by term, with the
    schmidt and magnetic modules' own functions: independent of engine._rhs_source."""
    x_d, v_d, x_p, v_p = y
    a, b = p.schmidt_ab()
    pr = p.p_m / (1.0 - a * x_p + b * x_d)
    u = (p.a_p * v_p - 2.0 * p.a_d * v_d) / p.a_k
    dp = schmidt.pressure_drop(u, p.rho, p.viscosity, p.d_h, p.length, p.k_h, p.cf, p.n, p.friction_model)
    p_s = p.p_m * (1.0 + p.a_r / p.v_sm * x_d) ** -p.gamma if p.a_r else pr
    f_d = (p.a_d * dp - p.a_r * (pr - p_s) + magnetic.pair_force(p.z_d0 + x_d, p.c_mag_d, p.t_mag_d)
           - p.m_d * p.g - p.c_d * v_d)
    f_p = (p.phi * p.a_p * (p.p_m - pr) - (p.f_l + p.f_c * x_p**2) * v_p
           + magnetic.pair_force(p.z_p0 + x_p, p.c_mag_p, p.t_mag_p) - p.m_p * p.g - p.k_x * x_p + force)
    return np.array([v_d, f_d / p.m_d, v_p, f_p / p.m_p])


def states(n, seed=0):
    """Random states: displacements up to 5 mm, velocities from 1 mm/s to 3 m/s (laminar and turbulent flow)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-5e-3, 5e-3, (n, 2))
    v = rng.choice([-1, 1], (n, 2)) * 10.0 ** rng.uniform(-3, 0.5, (n, 2))
    return np.column_stack([x[:, 0], v[:, 0], x[:, 1], v[:, 1]])


@pytest.mark.parametrize("name, changes", [("config2", {}), ("config1", ROD), ("config2", {"friction_model": "turbulent"})])
def test_every_form_is_the_source_and_the_thesis(params, name, changes):
    p = params(name, **changes)
    ys = states(40)
    fast = engine.make_fast_rhs(p)
    ref = np.array([reference_rhs(p, y) for y in ys])
    src = np.array([fast(0.0, *y) for y in ys])
    assert np.allclose(src, ref, rtol=1e-11, atol=1e-11)  # the source is eq. 4.2-4.3
    assert np.allclose(np.array([engine.make_rhs(p)(0.0, y) for y in ys]), src, rtol=0, atol=0)
    vec = engine.make_vector_rhs(p)(0.0, ys.T)  # numpy form, states (4, m)
    assert np.allclose(vec.T, src, rtol=1e-12, atol=1e-12)
    u = (p.a_p * ys[:, 3] - 2 * p.a_d * ys[:, 1]) / p.a_k
    u_cross = engine._pressure_drop_coefficients(p)[3]
    if p.friction_model == "reynolds":  # both regimes of dP: laminar below the crossover, turbulent above
        assert np.sum(np.abs(u) > u_cross) >= 5 and np.sum(np.abs(u) < u_cross) >= 5
    # The batch form: N engines, states (4, N, m), engine i in row i.
    ps = [p, params(name, **{**changes, "f_l": 0.3, "phi": 0.7})]
    batch = engine.make_vector_rhs(ps)(0.0, np.stack([ys.T, ys.T], axis=1))
    for i, q in enumerate(ps):
        f = engine.make_fast_rhs(q)
        assert np.allclose(batch[:, i].T, np.array([f(0.0, *y) for y in ys]), rtol=1e-12, atol=1e-12)


def test_smooth_deviation_form_is_the_source_without_head_loss(params):
    # In laminar flow (|u| below the crossover) the smooth part is the whole of the loss but k_h.
    p = params("config1", **ROD)
    f = engine.smooth_deviation_rhs(p)
    g = engine.make_fast_rhs(params("config1", **ROD, k_h=0.0))
    for y in states(30, seed=1) * [1.0, 0.3, 1.0, 0.3]:
        assert np.allclose(f(y), g(0.0, *y), rtol=1e-9, atol=1e-11)


def test_linear_stiffness_is_the_derivative_of_the_source(params):
    for p in (params("config2"), params("config1", **ROD, t_h=900.0)):
        rhs, h = engine.make_rhs(p), 1e-8
        jac = np.zeros((4, 4))
        for i in range(4):
            e = np.zeros(4)
            e[i] = h
            jac[:, i] = (rhs(0.0, e) - rhs(0.0, -e)) / (2 * h)
        m = np.diag([p.m_d, p.m_p])
        assert np.allclose(-m @ jac[[1, 3]][:, [0, 2]], engine.linear_stiffness(p), rtol=1e-5, atol=1e-6)


def test_force_and_hot_temperature_enter_the_inlined_form(params):
    p = params("config2")
    force = lambda t, y: 0.3 * math.sin(20 * t) - 50.0 * y[2]  # noqa: E731
    hot = lambda t: 400.0 + 100.0 * t  # noqa: E731
    t = np.linspace(0.0, 0.5, 51)
    y = engine.simulate(p, t, (0.0, 0.0, 1e-3, 0.0), hot_temperature=hot, force=force)
    ref = engine.simulate(p, t, (0.0, 0.0, 1e-3, 0.0), hot_temperature=hot, force=force, method="scipy")
    assert np.max(np.abs(y - ref)[[0, 2]]) < 1e-10
    f = engine.make_fast_rhs(p, hot, force)
    yy = (1e-4, 0.01, 1e-3, -0.02)
    want = reference_rhs(p.with_hot_temperature(hot(0.2)), yy, force(0.2, yy))
    assert np.allclose(f(0.2, *yy), want, rtol=1e-11, atol=1e-11)


def test_fast_integration_takes_scipys_steps(params):
    p = params("config2")
    t = np.linspace(0.0, 2.0, 201)
    fast = engine.simulate(p, t, (1e-3, 0.0, 2e-3, 0.0))
    scipy_ = engine.simulate(p, t, (1e-3, 0.0, 2e-3, 0.0), method="scipy")
    assert np.max(np.abs(fast - scipy_)[[0, 2]]) < 1e-11


def test_batch_is_each_engine_alone(params):
    ps = [params("config2"), params("config2", f_l=0.5, phi=0.6)]
    t = np.linspace(0.0, 1.0, 101)
    y = engine.simulate_batch(ps, t, (0.0, 0.0, 1e-3, 0.0))
    for i, q in enumerate(ps):
        assert np.max(np.abs(y[:, i] - engine.simulate(q, t, (0.0, 0.0, 1e-3, 0.0)))[[0, 2]]) < 1e-10


def test_a_hostile_engine_stops_with_the_time_reached(params):
    # A piston far too stiff for the budget: the integration stops, naming the time it reached.
    p = params("config2", k_x=1e9)
    with pytest.raises(integrate.IntegrationError, match="step budget of 200 steps") as err:
        engine.simulate(p, np.linspace(0.0, 1.0, 11), (0.0, 0.0, 1e-3, 0.0), max_steps=200)
    assert 0.0 < err.value.t < 1.0 and err.value.t_end == 1.0


def test_sealed_gas_spring_matches_notes(params):
    # NOTES.md: A_p^2 P_m / (T_k S) about 293 N/m with Appendix B's numbers; magnet 38.7 N/m.
    k = engine.linear_stiffness(params(phi=1.0))
    a_p = math.pi * 0.0175**2
    s = 2.359e-4 / 588 + 2.007e-4 / 298
    assert k[1, 1] - 38.655 == pytest.approx(a_p**2 * 101500 / (298 * s), rel=2e-3)
    assert k[1, 1] - 38.655 == pytest.approx(293, abs=1.5)


def test_rest_is_equilibrium(params):
    assert np.allclose(engine.make_rhs(params())(0.0, np.zeros(4)), 0.0, atol=1e-9)


def test_free_decay_matches_linear_theory_at_small_amplitude(params):
    # A 10 um release decays as the linear single-mode prediction (the displacer barely couples back).
    p = params()
    k = engine.linear_stiffness(p)
    wn = math.sqrt(k[1, 1] / p.m_p)
    zeta = p.f_l / (2 * p.m_p * wn)
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0, 1.0, 2001)
    x = engine.simulate(p, t, (0.0, 0.0, 1e-5, 0.0))[2]
    expected = 1e-5 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    assert np.max(np.abs(x - expected)) < 1e-5 * 0.01


def test_energy_is_conserved_without_losses(params):
    # No load, no friction, no head loss, turbulent friction off: conservative at constant T_h.
    p = params(f_l=0.0, k_h=0.0, friction_model="turbulent", cf=1e-30)
    y = engine.simulate(p, np.linspace(0, 5.0, 5001), (0.0, 0.0, 1e-3, 0.0))
    k = engine.linear_stiffness(p)[1, 1]
    e_end = 0.5 * p.m_p * y[3, -1] ** 2 + 0.5 * k * y[2, -1] ** 2
    assert e_end == pytest.approx(0.5 * k * 1e-6, rel=0.02)  # 2 %: the springs are nonlinear at 1 mm


@pytest.mark.parametrize("name, fn, zeta", [("config1", 1.59, 0.31), ("config2", 5.60, 0.21)])
def test_configs_are_fitted_to_the_measured_decays(params, name, fn, zeta):
    # The configs' effective parameters are a fit to these two numbers (docs/engine-model.md).
    from fpse_lab.model import linear
    piston = next(m for m in linear.modes(params(name)) if m.name == "piston")
    assert piston.natural_frequency_hz == pytest.approx(fn, rel=0.005)
    assert piston.damping_ratio == pytest.approx(zeta, rel=0.01)
