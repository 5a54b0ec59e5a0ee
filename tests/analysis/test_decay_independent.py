"""decay.py against computations written out here: scipy's least_squares on the same residual,
the covariance s^2 (J^T J)^-1 of an analytic Jacobian, the Newey-West sandwich and the Legendre
polynomials of numpy, the quadratic vertex of np.polyfit with its variance from finite
differences, and the logarithmic decrement's regressions done by hand (issue 11)."""

import math
import warnings

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.stats import chi2

from fpse_lab.analysis.decay import (
    MAX_NFEV, Structure, fit_structure, legendre_basis, log_decrement, model, pack,
)
from fpse_lab.analysis.decay import _refine_extrema  # private: log_decrement's refinement, its docstring's contract
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable

FS = 1000.0
SIGMA, OMEGA = 0.05 * 2 * math.pi * 5.0, 2 * math.pi * 5.0 * math.sqrt(1 - 0.05**2)


def record(n=1200, t0=0.0, noise=1e-3, seed=7, drift=0.0):
    """One damped mode, an offset (and a linear drift) in white noise: the times and the samples."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / FS
    tt = t - t0
    x = 0.3 + drift * tt + np.exp(-SIGMA * tt) * (0.8 * np.cos(OMEGA * tt) + 0.3 * np.sin(OMEGA * tt))
    return t, x + noise * rng.standard_normal(n)


def one_mode(t, p, order):
    """The model of Structure(order, 1) written out, p = [baseline (Legendre in u), a, b, sigma, omega], and its
    analytic Jacobian in the same order."""
    u = 2 * (t - t[0]) / (t[-1] - t[0]) - 1
    base = np.polynomial.legendre.legvander(u, order)
    a, b, s, w = p[order + 1:]
    e = np.exp(-s * t)
    c, sn = e * np.cos(w * t), e * np.sin(w * t)
    x = base @ p[:order + 1] + a * c + b * sn
    J = np.column_stack([base, c, sn, -t * (a * c + b * sn), t * (b * c - a * sn)])
    return x, J


def scipy_minimum(t, x, order, p0):
    fun = lambda p: one_mode(t, p, order)[0] - x  # noqa: E731
    jac = lambda p: one_mode(t, p, order)[1]  # noqa: E731
    return least_squares(fun, p0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15).x


# -- the Levenberg-Marquardt fit -----------------------------------------------------------

@pytest.mark.parametrize("order, t0, drift", [(0, 0.0, 0.0), (1, 3.0, 0.04)])
def test_the_minimum_is_scipys_and_the_covariance_is_s2_inverse_JtJ(order, t0, drift):
    t, x = record(t0=t0, drift=drift)
    st = Structure(order, 1, False)
    fit = fit_structure(t, x, [2 * SIGMA, 1.05 * OMEGA], st)
    p = np.concatenate([fit.beta, fit.theta])
    best = scipy_minimum(t, x, order, np.r_[0.3, np.zeros(order), 0.8, 0.3, SIGMA, OMEGA])  # from the truth
    r, J = one_mode(t, best, order)
    r -= x
    dof = t.size - p.size
    cov = (r @ r) / dof * np.linalg.inv(J.T @ J)
    # stopped when a step moves theta by less than a thousandth of its standard error: the minimum
    # to well within that, every parameter
    assert np.all(np.abs(p - best) <= 1e-3 * np.sqrt(np.diag(cov)))
    np.testing.assert_allclose(fit.cov, cov, rtol=1e-5, atol=1e-6 * np.sqrt(np.outer(np.diag(cov), np.diag(cov))).max())
    assert fit.whitened_rss == pytest.approx(r @ r, rel=1e-9)
    assert fit.n_samples == t.size and 1 <= fit.nfev <= MAX_NFEV
    # the Jacobian it keeps is the model's at its own parameters; white noise: nothing to whiten
    np.testing.assert_allclose(fit.jacobian, one_mode(t, p, order)[1], rtol=1e-9, atol=1e-12 * np.abs(J).max())
    np.testing.assert_allclose(fit.whitened_jacobian, fit.jacobian, rtol=1e-9, atol=1e-12 * np.abs(J).max())
    np.testing.assert_allclose(fit.residual, x - one_mode(t, p, order)[0], atol=1e-12)
    np.testing.assert_allclose(fit.whitened_residual, fit.residual, rtol=0, atol=1e-12)
    # Ljung-Box over 20 lags of the residual's biased autocovariance (Ljung & Box 1978)
    e = fit.residual - fit.residual.mean()
    n = e.size
    rho = np.array([e[k:] @ e[:-k] for k in range(1, 21)]) / (e @ e)
    q = n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, 21)))
    assert fit.whitened_ljung_box_p == pytest.approx(chi2.sf(q, 20), rel=1e-6)


def test_without_iterating_the_fit_is_the_linear_solution_at_the_start_from_one_evaluation():
    t, x = record()
    start = np.array([2 * SIGMA, 1.05 * OMEGA])
    fit = fit_structure(t, x, start, Structure(), iterate=False)
    np.testing.assert_array_equal(fit.theta, start)
    basis = one_mode(t, np.r_[1.0, 0.0, 0.0, start], 0)[1][:, :3]  # columns 1, e cos, e sin
    np.testing.assert_allclose(fit.beta, np.linalg.lstsq(basis, x, rcond=None)[0], rtol=1e-9)
    assert fit.nfev == 1


def test_max_steps_takes_that_many_accepted_steps_each_lowering_the_cost():
    t, x = record()
    start = [2 * SIGMA, 1.05 * OMEGA]
    rss = [fit_structure(t, x, start, Structure(), iterate=False).whitened_rss]
    thetas = []
    for steps in (1, 2, 3):  # from 2x sigma and 5 % in omega, three steps are not yet the minimum
        f = fit_structure(t, x, start, Structure(), max_steps=steps)
        rss.append(f.whitened_rss)
        thetas.append(f.theta)
    converged = fit_structure(t, x, start, Structure())
    assert rss[0] > rss[1] > rss[2] > rss[3] > converged.whitened_rss
    assert not np.allclose(thetas[0], thetas[1]) and not np.allclose(thetas[1], thetas[2])


def test_two_single_steps_are_one_double_step():
    # max_steps counts accepted steps: one step, then one more from there, is where two steps go (but for
    # the damping the second run starts afresh with, a thousandth of the step)
    t, x = record()
    start = [2 * SIGMA, 1.05 * OMEGA]
    one = fit_structure(t, x, start, Structure(), max_steps=1).theta
    one_more = fit_structure(t, x, one, Structure(), max_steps=1).theta
    two = fit_structure(t, x, start, Structure(), max_steps=2).theta
    assert np.all(np.abs(one_more - two) <= 0.01 * np.abs(two - one))


def test_the_evaluation_budget_is_a_bound_the_fit_keeps():
    t, x = record()
    start = [2 * SIGMA, 1.05 * OMEGA]  # positive omega: no fold, so nfev counts only the iteration
    full = fit_structure(t, x, start, Structure())
    refused = returned = 0
    for budget in range(2, full.nfev + 1):
        try:
            fit = fit_structure(t, x, start, Structure(), max_nfev=budget)
        except NotIdentifiable as err:
            assert str(err) == f"least squares did not converge in {budget} evaluations"
            refused += 1
        else:
            assert fit.nfev <= budget
            np.testing.assert_allclose(fit.theta, full.theta, rtol=1e-9)
            returned += 1
    assert refused and returned  # from 2x sigma, two evaluations are too few; the full fit's are enough


def test_a_start_whose_step_is_refused_is_not_converged_but_the_minimum_is():
    t, x = record()
    # 10x the decay rate: no step lowers the cost within two evaluations, and it is far from the minimum
    with pytest.raises(NotIdentifiable, match="converge"):
        fit_structure(t, x, [10 * SIGMA, OMEGA], Structure(), max_nfev=2)
    best = fit_structure(t, x, [SIGMA, OMEGA], Structure())
    again = fit_structure(t, x, best.theta, Structure(), max_nfev=2)  # at the minimum: converged at once
    np.testing.assert_allclose(again.theta, best.theta, rtol=1e-9)


def test_a_start_whose_model_overflows_is_refused_in_words_without_floating_point_warnings():
    t, x = record()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the overflow is decay.py's to handle, not to let out
        with pytest.raises(NotIdentifiable, match="^least squares: the start is not finite$"):
            fit_structure(t, x, [-1e5, OMEGA], Structure())


def test_omega_outside_zero_to_nyquist_is_folded_to_the_same_signal():
    # records that do not start at t = 0: the fold needs the sample spacing, not the last time
    t, x = record(t0=10.0)
    best = scipy_minimum(t - 10.0, x, 0, [0.3, 0.8, 0.3, SIGMA, OMEGA])
    band = math.pi * FS
    for w0 in (-1.02 * OMEGA, 2 * band - 1.02 * OMEGA):  # its mirror image, and its alias above Nyquist
        fit = fit_structure(t, x, [SIGMA, w0], Structure())
        assert 0 < fit.theta[1] < band and fit.theta[1] == pytest.approx(best[4], rel=1e-7)
        assert fit.theta[0] == pytest.approx(best[3], rel=1e-5)
        np.testing.assert_allclose(fit.residual, x - fit.predict(t), atol=1e-12)
        # scipy's a - i b at t = 10 s, carried back to t = 0 (the fit's amplitude and phase are at t = 0)
        z = (best[1] - 1j * best[2]) * np.exp((best[3] - 1j * best[4]) * 10.0)
        a, _, phase = fit.amplitude(0)
        assert a == pytest.approx(abs(z), rel=1e-6) and phase == pytest.approx(-np.angle(z), abs=1e-6)


def test_every_mode_and_the_limit_cycle_are_folded_each_on_its_own():
    rng = np.random.default_rng(2)
    t = np.arange(3000) / FS
    w2, wl = 2 * math.pi * 11.0, 2 * math.pi * 7.3
    x = (0.1 + np.exp(-SIGMA * t) * np.cos(OMEGA * t) + 0.5 * np.exp(-2.0 * t) * np.cos(w2 * t - 0.4)
         + 1e-3 * rng.standard_normal(t.size))
    fit = fit_structure(t, x, [SIGMA, OMEGA * 1.01, 2.0, -w2 * 1.01], Structure(0, 2, False))  # only the second flipped
    np.testing.assert_allclose(fit.theta[[1, 3]], [OMEGA, w2], rtol=1e-3)
    np.testing.assert_allclose(fit.residual, x - fit.predict(t), atol=1e-12)
    w3 = 2 * math.pi * 17.0
    z = x + 0.3 * np.exp(-3.0 * t) * np.cos(w3 * t + 1.0)
    fit = fit_structure(t, z, [SIGMA, OMEGA * 1.01, 2.0, w2 * 1.01, 3.0, -w3 * 1.01], Structure(0, 3, False))
    np.testing.assert_allclose(fit.theta[[1, 3, 5]], [OMEGA, w2, w3], rtol=1e-3)
    np.testing.assert_allclose(fit.residual, z - fit.predict(t), atol=1e-12)
    y = x + 0.05 * np.cos(wl * t + 0.2)
    fit = fit_structure(t, y, [SIGMA, OMEGA * 1.01, 2.0, w2 * 1.01, -wl * 1.001], Structure(0, 2, True))
    np.testing.assert_allclose(fit.theta[[1, 3, 4]], [OMEGA, w2, wl], rtol=1e-3)
    np.testing.assert_allclose(fit.residual, y - fit.predict(t), atol=1e-12)


def test_a_negative_omega_is_flipped_also_where_samples_are_missing():
    t, x = record()
    keep = np.ones(t.size, dtype=bool)
    keep[300:320] = False  # twenty samples dropped (NaN in the record): not evenly spaced, no Nyquist band
    t, x = t[keep], x[keep]
    best = scipy_minimum(t, x, 0, [0.3, 0.8, 0.3, SIGMA, OMEGA])
    fit = fit_structure(t, x, [SIGMA, -1.02 * OMEGA], Structure())  # omega -> -omega, b -> -b: the same signal
    assert fit.theta[1] > 0 and fit.theta[1] == pytest.approx(best[4], rel=1e-7)
    np.testing.assert_allclose(fit.beta, best[:3], rtol=1e-5)
    np.testing.assert_allclose(fit.residual, x - fit.predict(t), atol=1e-12)
    assert fit.mode(0).fd_hz == pytest.approx(best[4] / (2 * math.pi), rel=1e-7)


def test_with_missing_samples_no_nyquist_band_folds_a_fast_mode():
    # 400 Hz sampled at 1 kHz with the middle third missing: above pi over the mean spacing, below pi / dt
    rng = np.random.default_rng(6)
    t = np.r_[np.arange(400), np.arange(800, 1200)] / FS
    s, w = 5.0, 2 * math.pi * 400.0
    x = 0.1 + np.exp(-s * t) * np.cos(w * t + 0.5) + 1e-3 * rng.standard_normal(t.size)
    assert math.pi / ((t[-1] - t[0]) / (t.size - 1)) < w < math.pi * FS
    best = scipy_minimum(t, x, 0, [0.1, math.cos(0.5), -math.sin(0.5), s, w])
    fit = fit_structure(t, x, [1.1 * s, 1.0002 * w], Structure())
    assert fit.theta[1] == pytest.approx(best[4], rel=1e-9) and fit.theta[0] == pytest.approx(best[3], rel=1e-6)


def overdamped(seed=9):
    """0.3 + 0.8 exp(-3 t) in white noise: nothing oscillates, so at omega = 0 the mode's sine column is zero."""
    rng = np.random.default_rng(seed)
    t = np.arange(1000) / FS
    E = np.exp(-3.0 * t)
    return t, E, 0.3 + 0.8 * E + 1e-3 * rng.standard_normal(t.size)


def test_at_omega_zero_the_sine_column_vanishes_and_the_solve_is_least_squares():
    # a singular basis (and Jacobian): at omega = 0 the sine and its omega derivative are zero columns
    t, E, x = overdamped()
    fit = fit_structure(t, x, [3.0, 0.0], Structure(), iterate=False)
    c, a = np.linalg.lstsq(np.column_stack([np.ones(t.size), E]), x, rcond=None)[0]
    np.testing.assert_allclose(fit.beta, [c, a, 0.0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fit.residual, x - c - a * E, atol=1e-12)
    assert np.all(np.isfinite(fit.cov))


def test_at_omega_zero_the_whitened_residual_is_the_residual():
    """With a zero column (omega 0: the mode's sine), QR's column for it is an arbitrary unit
    vector, and the residual lost that direction (its sum of squares about 1/N low): the
    column space's basis comes from the SVD there."""
    t, E, x = overdamped()
    fit = fit_structure(t, x, [3.0, 0.0], Structure(), iterate=False)
    assert fit.whitened_rss == pytest.approx(fit.residual @ fit.residual, rel=1e-9)


def newey_west_written_out(J, e, bread):
    n, p = J.shape
    L = math.floor(4 * (n / 100) ** (2 / 9))
    g = J * e[:, None]
    S = sum((1 - lag / (L + 1)) * (g[lag:].T @ g[:-lag] + g[:-lag].T @ g[lag:]) for lag in range(1, L + 1)) + g.T @ g
    return bread @ S @ bread * n / (n - p)


@pytest.mark.parametrize("phi", [0.3, 0.95])  # variance ratios 1.5-1.7 (below 2), and 4-6 (an offset's the largest)
def test_correlated_residuals_widen_the_covariance_by_the_largest_newey_west_ratio_of_theta(phi):
    rng = np.random.default_rng(3)
    t = np.arange(1500) / FS
    e = rng.standard_normal(t.size) * 2e-3
    colored = np.empty_like(e)
    colored[0] = e[0]
    for i in range(1, e.size):
        colored[i] = phi * colored[i - 1] + e[i]
    x = 0.3 + np.exp(-SIGMA * t) * np.cos(OMEGA * t) + colored
    fit = fit_structure(t, x, [SIGMA, OMEGA], Structure())
    J = one_mode(t, np.concatenate([fit.beta, fit.theta]), 0)[1]
    bread = np.linalg.inv(J.T @ J)
    gls = fit.whitened_rss / (t.size - 5) * bread
    nw = newey_west_written_out(J, fit.residual, bread)
    ratios = np.diag(nw) / np.diag(gls)
    assert fit.covariance_kind == "newey_west" and fit.whitened_ljung_box_p < 1e-3
    assert ratios[3:].max() > 1
    np.testing.assert_allclose(fit.cov, gls * ratios[3:].max(), rtol=1e-6)
    # a baseline alone has no nonlinear parameter to widen: its covariance stays s^2 (B^T B)^-1
    base = fit_structure(t, x, [], Structure(1, 0, False))
    B = legendre_basis(t, 1, (t[0], t[-1]))
    np.testing.assert_allclose(base.beta, np.linalg.lstsq(B, x, rcond=None)[0], rtol=1e-9)
    assert base.covariance_kind == "gls" and base.whitened_ljung_box_p < 1e-3
    want = base.whitened_rss / (t.size - 2) * np.linalg.inv(B.T @ B)
    np.testing.assert_allclose(base.cov, want, rtol=1e-9, atol=1e-9 * want.max())


def test_one_degree_of_freedom_sets_the_noise_scale_from_the_residual():
    t = np.arange(6) * 0.02  # six samples 20 ms apart (a tenth of a period) for five parameters
    x = 0.3 + np.exp(-SIGMA * t) * (0.8 * np.cos(OMEGA * t) + 0.3 * np.sin(OMEGA * t)) + 1e-3 * np.array(
        [0.3, -1.1, 0.4, 0.9, -0.2, -0.7])
    fit = fit_structure(t, x, [SIGMA * 1.1, OMEGA * 1.02], Structure())
    best = scipy_minimum(t, x, 0, np.concatenate([fit.beta, fit.theta]))
    r = one_mode(t, best, 0)[0] - x
    assert fit.whitened_rss == pytest.approx(r @ r, rel=1e-6)
    assert fit.noise.innovation_std == pytest.approx(math.sqrt(fit.whitened_rss / 1), rel=1e-12)


# -- the model's pieces --------------------------------------------------------------------

def test_the_baseline_is_numpys_legendre_series_and_a_one_point_range_stays_finite():
    t = np.linspace(2.0, 5.0, 41)
    u = 2 * (t - 2.0) / 3.0 - 1
    for order in range(5):
        np.testing.assert_allclose(legendre_basis(t, order, (2.0, 5.0)), np.polynomial.legendre.legvander(u, order),
                                   rtol=1e-12, atol=1e-14)
    assert np.all(np.isfinite(legendre_basis(np.array([2.0]), 2, (2.0, 2.0))))


def test_the_model_at_no_times_is_empty():
    p = pack(0.3, [])
    assert model(np.array([]), np.r_[p, 0.8, 0.3, SIGMA, OMEGA]).shape == (0,)


# -- the extrema's refinement --------------------------------------------------------------

def vertex_by_polyfit(w):
    """Time (samples from the centre, kept inside the window) and value of the vertex of a quadratic
    fitted to the window ``w``."""
    h = (w.size - 1) // 2
    u = np.arange(-h, h + 1.0)
    c2, c1, c0 = np.polyfit(u, w, 2)
    v = float(np.clip(-c1 / (2 * c2), -h, h))
    return v, c0 + c1 * v + c2 * v**2


def variances_by_finite_differences(w, noise):
    """First-order variances of the vertex's time and value: noise^2 |gradient|^2, the gradient by central
    differences over each sample of the window."""
    eps = 1e-6 * max(np.ptp(w), 1e-12)
    grads = []
    for i in range(w.size):
        up, down = w.copy(), w.copy()
        up[i] += eps
        down[i] -= eps
        grads.append((np.array(vertex_by_polyfit(up)) - np.array(vertex_by_polyfit(down))) / (2 * eps))
    g = np.array(grads)
    return noise**2 * np.sum(g[:, 0] ** 2), noise**2 * np.sum(g[:, 1] ** 2)


def test_refined_extrema_are_the_polyfit_vertices_with_their_first_order_variances():
    rng = np.random.default_rng(8)
    n, half, noise = 400, 6, 0.02
    k = np.arange(n)
    x = np.exp(-k / 300) * np.cos(2 * math.pi * k / 80 + 0.4) + noise * rng.standard_normal(n)
    idx = np.array([half - 1, half, 37, 75, 118, 160, n - 1 - half, n - half])
    t, v, var_t, var_v = _refine_extrema(x, idx, half, noise)
    kept = idx[1:-1]  # only the windows inside the record: from half to n - 1 - half
    assert t.size == kept.size
    for j, i in enumerate(kept):
        w = x[i - half:i + half + 1]
        dv, value = vertex_by_polyfit(w)
        assert t[j] == pytest.approx(i + dv, abs=1e-9) and v[j] == pytest.approx(value, rel=1e-9, abs=1e-12)
        if abs(dv) < half:  # the vertex inside the window: its time moves with the data
            vt, vv = variances_by_finite_differences(w, noise)
            assert var_t[j] == pytest.approx(vt, rel=1e-4) and var_v[j] == pytest.approx(vv, rel=1e-4)
        assert abs(t[j] - i) <= half


def test_a_vertex_beyond_the_window_is_kept_at_its_edge_and_a_flat_window_at_its_centre():
    x = np.r_[np.zeros(5), (np.arange(-6, 7.0) - 30.0) ** 2 / 100, np.zeros(5)]  # a vertex far to the right
    y = x[::-1].copy()  # and far to the left
    z = np.r_[np.full(5, 9.0), np.zeros(13), np.full(5, 9.0)]  # a minimum clipped at 0 counts: all the window alike
    t_x, _, _, _ = _refine_extrema(x, np.array([11]), 6, 0.01)
    t_y, _, _, _ = _refine_extrema(y, np.array([11]), 6, 0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # its time's variance is undefined (0 / 0), and numpy says so
        t_z, v_z, _, var_z = _refine_extrema(z, np.array([11]), 6, 0.01)
    u = np.arange(-6, 7.0)
    U = np.column_stack([np.ones_like(u), u, u**2])
    assert t_x[0] == 17 and t_y[0] == 5  # the quadratic falls (rises) through the window: its edge
    assert t_z[0] == 11 and v_z[0] == 0.0  # no vertex to find: the window's centre, where any point is as low
    assert var_z[0] == pytest.approx(0.01**2 * np.linalg.inv(U.T @ U)[0, 0], rel=1e-9)


# -- the logarithmic decrement written out ---------------------------------------------------

def decrement_by_hand(x, fs, noise, fd_hint, true_times, min_snr=10.0):
    """log_decrement's documented method from the true extremum times: each extremum the sample that is
    most extreme within a quarter period of it, refined by a quadratic over +-round(period / 12) samples;
    pairs from the first above min_snr x their noise to the first below; the GLS line through ln(height)
    with the shared extremum's covariance; the GLS line through the extremum times; both scaled by
    chi2/dof above 1."""
    period = fs / fd_hint
    half = max(1, round(period / 12))
    ts, vs, vts, vvs = [], [], [], []
    for te in true_times:
        c = round(te * fs)
        region = np.arange(max(c - int(period / 4), 0), min(c + int(period / 4), x.size - 1) + 1)
        sign = 1 if x[c] > np.median(x) else -1
        i = region[np.argmax(sign * x[region])]
        if i < period / 4 or i > x.size - 1 - period / 4:
            continue
        w = x[i - half:i + half + 1]
        dv, value = vertex_by_polyfit(w)
        vt, vv = variances_by_finite_differences(w, noise)
        ts.append((i + dv) / fs)
        vs.append(value)
        vts.append(vt / fs**2)
        vvs.append(vv)
    ts, vs, vts, vvs = map(np.array, (ts, vs, vts, vvs))
    h = np.abs(np.diff(vs))
    hv = vvs[:-1] + vvs[1:]
    ok = h >= min_snr * np.sqrt(hv)
    first = int(np.argmax(ok))
    stop = first + 1
    while stop < h.size and ok[stop]:
        stop += 1
    k = np.arange(first, stop)

    def gls(X, y, C):
        Ci = np.linalg.inv(C)
        cov = np.linalg.inv(X.T @ Ci @ X)
        beta = cov @ X.T @ Ci @ y
        r = y - X @ beta
        dof = y.size - 2
        chi2_dof = r @ Ci @ r / dof if dof > 0 else math.nan
        return beta, cov * (chi2_dof if chi2_dof > 1 else 1.0), chi2_dof

    C = np.diag(hv[k] / h[k] ** 2)
    for a in range(k.size - 1):
        C[a, a + 1] = C[a + 1, a] = vvs[k[a + 1]] / (h[k[a]] * h[k[a + 1]])
    (_, slope), cov_h, chi2_dof = gls(np.column_stack([np.ones(k.size), k - k[0]]), np.log(h[k]), C)
    lam = -slope
    e = np.arange(first, stop + 1)
    (_, half_period), cov_t, _ = gls(np.column_stack([np.ones(e.size), e - e[0]]), ts[e], np.diag(vts[e]))
    fd = 1 / (2 * half_period)
    var_fd = cov_t[1, 1] / (2 * half_period**2) ** 2  # d fd / d half_period = -1 / (2 half_period^2)
    G = np.array([[2 * fd, 2 * lam], [0.0, 2 * math.pi]])  # sigma = 2 lam fd, omega = 2 pi fd
    cov_so = G @ np.diag([cov_h[1, 1], var_fd]) @ G.T
    return dict(times=ts, values=vs, used=k, decrement=2 * lam, decrement_stderr=2 * math.sqrt(cov_h[1, 1]),
                chi2_dof=chi2_dof, fd=fd, mode=ModeEstimate.from_sigma_omega(2 * lam * fd, 2 * math.pi * fd, cov_so))


def extremum_times(sigma, omega, phase, t_end):
    """Where d/dt [exp(-sigma t) cos(omega t - phase)] = 0."""
    first = (phase - math.atan2(sigma, omega)) / omega
    n = np.arange(math.ceil(-first * omega / math.pi), 100_000)
    times = first + n * math.pi / omega
    return times[times <= t_end]


@pytest.mark.parametrize("seconds, fn, zeta, amplitude, noise, stated, seed, case", [
    (4.0, 5.0, 0.02, 1.0, 2e-3, 3.0, 1, "overstated"),  # stated 3x too high: chi2/dof below 1, no scaling
    (0.5, 5.0, 0.02, 1.0, 2e-3, 0.3, 2, "three pairs"),  # one degree of freedom, understated: chi2/dof above 1
    (0.5, 100.0, 0.02, 1.0, 2e-4, 1.0, 3, "fast"),  # ten samples a period: a refinement window of +-1 sample
    (4.0, 5.0, -0.03, 1e-4, 1e-4, 1.0, 4, "growing"),  # out of the noise: the first used pair is not the first
])
def test_log_decrement_is_its_documented_method_written_out(seconds, fn, zeta, amplitude, noise, stated, seed, case):
    rng = np.random.default_rng(seed)
    wn = 2 * math.pi * fn
    s, w = zeta * wn, wn * math.sqrt(1 - zeta**2)
    t = np.arange(int(seconds * FS)) / FS
    x = 0.2 + amplitude * np.exp(-s * t) * np.cos(w * t - 0.3) + noise * rng.standard_normal(t.size)
    ld = log_decrement(x, FS, stated * noise, fn)
    want = decrement_by_hand(x, FS, stated * noise, fn, extremum_times(s, w, 0.3, t[-1]))
    np.testing.assert_allclose(ld.extrema_t_s, want["times"], rtol=1e-9)
    np.testing.assert_allclose(ld.extrema_value, want["values"], rtol=1e-9)
    np.testing.assert_array_equal(np.flatnonzero(ld.used), want["used"])
    assert ld.decrement == pytest.approx(want["decrement"], rel=1e-6)
    assert ld.decrement_stderr == pytest.approx(want["decrement_stderr"], rel=1e-4)
    assert ld.chi2_dof == pytest.approx(want["chi2_dof"], rel=1e-4)
    assert ld.mode.fd_hz == pytest.approx(want["fd"], rel=1e-9)
    for name in ("zeta", "zeta_stderr", "fn_hz", "fn_stderr_hz", "fd_stderr_hz"):
        assert getattr(ld.mode, name) == pytest.approx(getattr(want["mode"], name), rel=1e-4), name
    # what each case is there for
    if case == "overstated":
        assert ld.chi2_dof < 1
    elif case == "three pairs":
        assert want["used"].size == 3 and ld.chi2_dof > 1
    elif case == "growing":
        assert want["used"][0] > 0


def test_log_decrement_of_unsigned_adc_counts_is_that_of_the_same_numbers_as_floats():
    rng = np.random.default_rng(5)
    t = np.arange(4000) / FS
    counts = np.round(2000 + 1500 * np.exp(-SIGMA * t) * np.cos(OMEGA * t) + 2 * rng.standard_normal(t.size))
    a = log_decrement(counts.astype(np.uint16), FS, 2.0, 5.0)
    b = log_decrement(counts, FS, 2.0, 5.0)
    np.testing.assert_array_equal(a.extrema_t_s, b.extrema_t_s)
    assert a.decrement == b.decrement and a.mode == b.mode



@pytest.mark.parametrize("seed", [0, 1, 3, 4])
def test_beside_a_mode_near_omega_zero_the_fit_reaches_scipys_minimum(seed):
    """A decay beside a real exponential, the second mode started at omega 0.02 (as a config2
    sweep's decays at 186 C were, from the last decay's model): the cost is flat in that omega,
    scaling by the curvature of the moment damps it by nothing, its steps are rejected until the
    damping stops every parameter, and the small damped step was taken for convergence (three
    decays gave one zeta to 6 digits; here the cost stopped up to 75 times above the minimum).
    Moré's scaling, the largest curvature so far with a floor, reaches the minimum."""
    rng = np.random.default_rng(seed)
    t = np.arange(161) * 0.007
    x = 0.3 + np.exp(-7.38 * t) * np.cos(33.2 * t) + 0.05 * np.exp(-11.9 * t) + 2e-6 * rng.standard_normal(t.size)
    start = [7.36, 33.23, 3.89, 0.0207]

    def projected(theta):
        cols = [np.ones_like(t)]
        for s, w in zip(theta[0::2], theta[1::2]):
            cols += [np.exp(-s * t) * np.cos(w * t), np.exp(-s * t) * np.sin(w * t)]
        X = np.column_stack(cols)
        return x - X @ np.linalg.lstsq(X, x, rcond=None)[0]

    best = least_squares(projected, start, x_scale="jac", xtol=1e-12, ftol=1e-14, gtol=1e-14)
    fit = fit_structure(t, x, start, Structure(0, 2, False))
    assert fit.whitened_rss <= 2 * best.cost * (1 + 1e-3)
