"""decay.py checked against independent computations: the written formula of the model, finite-
difference Jacobians, explicit inverses, the true extremum times of a damped sinusoid, and the
uncertainties against Monte-Carlo scatter in both directions (a stderr too small and one too
large both fail), the chi2/dof scaling exactly, refusals instead of unconverged results (issue 11)."""

import math

import numpy as np
import pytest

from fpse_lab.analysis.crb import cramer_rao_bound
from fpse_lab.analysis.decay import (
    DampedSinusoid, Structure, Terms, fit_damped_sinusoids, fit_structure, jacobian, linear_amplitudes, log_decrement,
    model, pack, parameter_covariance, unpack,
)
from fpse_lab.analysis.decay import _alternating_extrema  # private, but its contract is log_decrement's first step
from fpse_lab.analysis.modal import NotIdentifiable
from fpse_lab.analysis.noise import ar1_with_corner, whiten

FS = 1000.0


def damped(t, modes):
    """sum A exp(-sigma t) cos(omega t - phase), written out."""
    return sum(m.amplitude * np.exp(-m.sigma_per_s * t) * np.cos(m.omega_rad_s * t - m.phase_rad) for m in modes)


def extremum_times(m, t_end):
    """Where d/dt [A exp(-sigma t) cos(omega t - phase)] = 0: tan(omega t - phase) = -sigma / omega."""
    first = (m.phase_rad - math.atan2(m.sigma_per_s, m.omega_rad_s)) / m.omega_rad_s
    n0 = math.ceil(-first * m.omega_rad_s / math.pi)
    return np.array([first + n * math.pi / m.omega_rad_s for n in range(n0, 10_000)
                     if first + n * math.pi / m.omega_rad_s <= t_end])


def ratio(estimates, stderrs):
    """Monte-Carlo scatter of the estimates over the mean stated standard error (1 if honest)."""
    return np.std(estimates, ddof=1) / np.mean(stderrs)


# -- the model and its derivatives --------------------------------------------------------

def test_the_model_is_the_written_formula_and_packing_round_trips(make):
    t = np.linspace(0.0, 2.0, 501)
    modes = (make.mode(0.2, 5.6, amplitude=0.8, phase=2.5), make.mode(0.05, 3.1, amplitude=0.1, phase=-1.0))
    p = pack(0.7, modes)
    np.testing.assert_allclose(model(t, p), 0.7 + damped(t, modes), rtol=1e-12, atol=1e-14)
    offset, back = unpack(p)
    assert offset == 0.7
    for got, want in zip(back, modes):
        np.testing.assert_allclose([got.amplitude, got.phase_rad, got.sigma_per_s, got.omega_rad_s],
                                   [want.amplitude, want.phase_rad, want.sigma_per_s, want.omega_rad_s], rtol=1e-12)


def central_difference(f, x, j, h):
    up, down = x.copy(), x.copy()
    up[j] += h
    down[j] -= h
    return (f(up) - f(down)) / (2 * h)


def test_jacobians_are_the_models_derivatives(make):
    t = np.linspace(0.0, 3.0, 601)
    p = pack(0.3, (make.mode(0.1, 4.0, amplitude=1.0, phase=0.4), make.mode(0.03, 9.0, amplitude=0.3, phase=-2.0)))
    J = jacobian(t, p)
    for j in range(p.size):
        fd = central_difference(lambda q: model(t, q), p, j, 1e-6 * max(1.0, abs(p[j])))
        np.testing.assert_allclose(J[:, j], fd, atol=1e-6 * np.abs(fd).max() + 1e-9)
    # the structured model: a quadratic drift, two modes and a limit cycle
    st = Structure(baseline_order=2, n_modes=2, sustained=True)
    theta = np.array([0.6, 25.0, 0.2, 57.0, 43.0])
    beta = np.array([0.5, 0.02, -0.01, 1.0, 0.4, 0.3, -0.2, 0.05, 0.03])
    terms = Terms(t, theta, st)
    u = 2 * t / 3.0 - 1  # the baseline's variable: -1 at the first sample, 1 at the last
    written = (0.5 + 0.02 * u - 0.01 * (3 * u**2 - 1) / 2
               + np.exp(-0.6 * t) * (1.0 * np.cos(25 * t) + 0.4 * np.sin(25 * t))
               + np.exp(-0.2 * t) * (0.3 * np.cos(57 * t) - 0.2 * np.sin(57 * t))
               + 0.05 * np.cos(43 * t) + 0.03 * np.sin(43 * t))
    np.testing.assert_allclose(terms.basis() @ beta, written, rtol=1e-12, atol=1e-12)
    J = terms.jacobian(beta)
    np.testing.assert_allclose(J[:, :st.n_linear], terms.basis())
    for j in range(theta.size):
        fd = central_difference(lambda th: Terms(t, th, st).basis() @ beta, theta, j, 1e-6 * abs(theta[j]))
        np.testing.assert_allclose(J[:, st.n_linear + j], fd, atol=1e-6 * np.abs(fd).max())
    # another time range moves the baseline's variable with it
    late = Terms(t, theta, st, t_range=(-3.0, 3.0)).baseline_basis()
    np.testing.assert_allclose(late[:, 1], t / 3.0)


def test_amplitudes_for_known_rates_and_the_covariance_of_a_badly_scaled_jacobian(make):
    t = np.arange(2000) / FS
    modes = (make.mode(0.2, 5.6, amplitude=0.8, phase=2.5), make.mode(0.05, 3.1, amplitude=0.1, phase=-1.0))
    x = 0.7 + damped(t, modes)
    got = linear_amplitudes(t, x, [(m.sigma_per_s, m.omega_rad_s) for m in modes])
    np.testing.assert_allclose(got, pack(0.7, modes), rtol=1e-9, atol=1e-12)
    # columns 1e12 apart in scale, and one that does not enter at all
    rng = np.random.default_rng(5)
    J = rng.standard_normal((200, 3)) * np.array([1e6, 1.0, 1e-6])
    q, r = np.linalg.qr(J)
    exact = np.linalg.inv(r) @ np.linalg.inv(r).T  # (J^T J)^-1 without forming J^T J
    np.testing.assert_allclose(parameter_covariance(J, 4.0), 4.0 * exact, rtol=1e-8)
    with_zero = parameter_covariance(np.column_stack([J, np.zeros(200)]), 4.0)
    np.testing.assert_allclose(with_zero[:3, :3], 4.0 * exact, rtol=1e-8)
    assert np.all(with_zero[3] == 0) and np.all(with_zero[:, 3] == 0)


@pytest.mark.parametrize("st, words", [
    (Structure(0, 1, False), "1 damped mode + offset"),
    (Structure(1, 2, False), "2 damped modes + offset + linear drift"),
    (Structure(2, 1, True), "1 damped mode + offset + quadratic drift + a sustained oscillation (limit cycle)"),
    (Structure(3, 1, False), "1 damped mode + offset + drift of order 3"),
])
def test_a_structure_says_what_it_is_made_of(st, words):
    assert st.describe() == words
    assert st.n_params == st.baseline_order + 1 + 4 * st.n_modes + 3 * int(st.sustained)


# -- the fits ------------------------------------------------------------------------------

def test_a_structured_fit_recovers_drift_mode_and_limit_cycle_with_their_uncertainties(make, rng):
    t = np.arange(4000) / FS
    mode = make.mode(0.05, 5.0, amplitude=1.0, phase=0.3)
    cycle = DampedSinusoid(0.08, -1.2, 0.0, 2 * math.pi * 7.3)
    u = 2 * t / t[-1] - 1
    drift = 0.5 + 0.03 * u - 0.02 * (3 * u**2 - 1) / 2
    noise = make.noise_for_snr(40)
    clean = drift + damped(t, [mode, cycle])
    x = clean + noise * rng.standard_normal(t.size)
    st = Structure(baseline_order=2, n_modes=1, sustained=True)
    # started with both frequencies negative: -omega with -b is the same signal
    fit = fit_structure(t, x, [mode.sigma_per_s * 1.1, -mode.omega_rad_s * 1.01, -cycle.omega_rad_s * 1.002], st)
    assert fit.structure == st and fit.t_range == (t[0], t[-1]) and fit.n_samples == t.size
    assert fit.covariance_kind == "gls" and 1e-3 < fit.whitened_ljung_box_p <= 1 and fit.nfev >= 1
    assert fit.theta[1] > 0 and fit.theta[2] > 0
    est = fit.mode(0)
    bound = cramer_rao_bound(t, 0.5, [mode], noise, baseline_order=2, sustained=cycle)[0]
    assert abs(est.zeta - 0.05) < 4 * est.zeta_stderr and est.zeta_stderr == pytest.approx(bound.zeta_stderr, rel=0.1)
    assert abs(est.fn_hz - 5.0) < 4 * est.fn_stderr_hz and est.fn_stderr_hz == pytest.approx(bound.fn_stderr_hz, rel=0.1)
    w, w_err = fit.omega_lc()
    assert abs(w - cycle.omega_rad_s) < 4 * w_err
    for i, (amplitude, phase) in enumerate([(mode.amplitude, mode.phase_rad), (cycle.amplitude, cycle.phase_rad)]):
        a, a_err, ph = fit.amplitude(i)
        assert abs(a - amplitude) < 4 * a_err and abs(ph - phase) < 4 * a_err / amplitude
    # a real sinusoid's frequency in white noise: var = 24 s^2 / (A^2 N^3) (rad/sample)^2 (Rife & Boorstyn 1974)
    assert 0.8 < w_err / (math.sqrt(24 * noise**2 / (cycle.amplitude**2 * t.size**3)) * FS) < 1.25
    assert np.max(np.abs(fit.baseline(t) - drift)) < 0.2 * noise
    assert np.sqrt(np.mean((fit.predict(t) - clean) ** 2)) < 0.2 * noise
    part = slice(1000, 2000)  # evaluated on part of the record, the fit is the same curve
    np.testing.assert_allclose(fit.predict(t[part]), fit.predict(t)[part], rtol=1e-12)
    np.testing.assert_allclose(fit.baseline(t[part]), fit.baseline(t)[part], rtol=1e-12)
    np.testing.assert_allclose(fit.residual, x - fit.predict(t), atol=1e-12)
    dof = t.size - st.n_params
    assert fit.whitened_rss == pytest.approx(fit.residual @ fit.residual, rel=1e-9)  # white: nothing to whiten
    assert fit.noise.std == fit.noise.innovation_std == pytest.approx(math.sqrt(fit.whitened_rss / dof), rel=1e-12)


def test_a_fit_started_near_its_solution_converges_in_a_few_evaluations(make, rng):
    # the exact variable-projection Jacobian: 5-10 evaluations from 10-100 % off in sigma, 1-10 % in omega
    t = np.arange(4000) / FS
    m = make.mode(0.05, 5.0)
    x = 0.5 + damped(t, [m]) + make.noise_for_snr(40) * rng.standard_normal(t.size)
    for s0, w0 in [(1.1, 1.01), (1.3, 1.05), (0.7, 0.97), (2.0, 1.1)]:
        fit = fit_structure(t, x, [m.sigma_per_s * s0, m.omega_rad_s * w0], Structure())
        assert fit.nfev <= 20 and abs(fit.mode(0).zeta - 0.05) < 4 * fit.mode(0).zeta_stderr


def test_the_packed_fit_is_the_structured_fit_reordered(make, rng):
    t = np.arange(4000) / FS
    modes = [make.mode(0.21, 5.6), make.mode(0.05, 3.1, amplitude=0.1, phase=-1.0)]
    x = 1.5 + damped(t, modes) + make.noise_for_snr(45) * rng.standard_normal(t.size)
    rates = [(6.0, 35.0), (1.0, 19.0)]
    noise = ar1_with_corner(0.005, 50.0, FS)
    for noise_model in (None, noise):
        fit = fit_damped_sinusoids(t, x, rates, noise=noise_model)
        s = fit_structure(t, x, np.ravel(rates), Structure(0, 2, False), noise_model)
        assert (fit.n_samples, fit.nfev) == (s.n_samples, s.nfev)
        assert fit.offset == s.beta[0] and fit.offset_stderr == pytest.approx(math.sqrt(s.cov[0, 0]), rel=1e-12)
        for i in range(2):
            amplitude, amplitude_err, phase = s.amplitude(i)
            assert fit.components[i].amplitude == pytest.approx(amplitude, rel=1e-12)
            assert fit.components[i].phase_rad == pytest.approx(phase, rel=1e-12)
            assert fit.amplitude_stderr[i] == pytest.approx(amplitude_err, rel=1e-9)
            assert fit.modes[i] == pytest.approx(s.mode(i))
            j = s.structure.n_linear + 2 * i
            np.testing.assert_allclose(fit.cov[3 + 4 * i:5 + 4 * i, 3 + 4 * i:5 + 4 * i], s.cov[j:j + 2, j:j + 2])
        np.testing.assert_allclose(fit.params, pack(fit.offset, fit.components), rtol=1e-12)
        np.testing.assert_allclose(fit.predict(t), s.predict(t), rtol=1e-12)
        assert np.allclose(fit.cov, fit.cov.T)
    residual = x - fit.predict(t)
    assert fit.residual_std == pytest.approx(math.sqrt(residual @ residual / (t.size - 9)), rel=1e-12)
    assert fit.modes[0] != pytest.approx(fit_damped_sinusoids(t, x, rates).modes[0])  # the noise model counts


def test_least_squares_uncertainties_match_the_monte_carlo_scatter(make):
    rng = np.random.default_rng(11)
    t = np.arange(3000) / FS
    m = make.mode(0.05, 5.0)
    noise = make.noise_for_snr(35)
    clean = 0.7 + damped(t, [m])
    runs = []
    for _ in range(60):
        fit = fit_damped_sinusoids(t, clean + noise * rng.standard_normal(t.size), [(m.sigma_per_s * 1.2, m.omega_rad_s * 1.01)])
        e = fit.modes[0]
        runs.append((e.zeta, e.zeta_stderr, e.fn_hz, e.fn_stderr_hz, fit.offset, fit.offset_stderr,
                     fit.components[0].amplitude, fit.amplitude_stderr[0]))
    r = np.array(runs)
    for k, what in enumerate(["zeta", "fn", "offset", "amplitude"]):
        assert 0.7 < ratio(r[:, 2 * k], r[:, 2 * k + 1]) < 1.35, what  # 60 runs: the ratio is known to ~9 %


def test_correlated_residuals_get_a_newey_west_covariance_and_the_right_noise_model_gls(make):
    rng = np.random.default_rng(3)
    t = np.arange(3000) / FS
    m = make.mode(0.05, 5.0)
    ar = ar1_with_corner(0.01, 10.0, FS)  # strongly correlated probe noise
    e = rng.standard_normal(t.size) * ar.innovation_std
    colored = np.empty_like(e)
    colored[0] = e[0] / math.sqrt(1 - ar.coefficients[0] ** 2)
    for i in range(1, e.size):
        colored[i] = ar.coefficients[0] * colored[i - 1] + e[i]
    x = damped(t, [m]) + colored
    start = [m.sigma_per_s * 1.1, m.omega_rad_s * 1.01]
    naive = fit_structure(t, x, start, Structure())
    assert naive.covariance_kind == "newey_west" and naive.whitened_ljung_box_p < 1e-3
    modelled = fit_structure(t, x, start, Structure(), ar)
    assert modelled.covariance_kind == "gls" and modelled.noise.coefficients == ar.coefficients
    assert modelled.noise.std / modelled.noise.innovation_std == pytest.approx(ar.std / ar.innovation_std)
    ew = whiten(modelled.residual, ar)
    dof = t.size - Structure().n_params
    assert modelled.noise.innovation_std == pytest.approx(math.sqrt(ew @ ew / dof), rel=1e-6)


def test_a_fit_that_cannot_converge_is_refused_not_returned(make, rng):
    t = np.arange(3000) / FS
    m = make.mode(0.05, 5.0)
    x = damped(t, [m]) + 0.01 * rng.standard_normal(t.size)
    with pytest.raises(NotIdentifiable, match="converge"):
        fit_structure(t, x, [m.sigma_per_s * 3, m.omega_rad_s * 1.5], Structure(), max_nfev=2)
    with pytest.raises(NotIdentifiable, match="5 samples for 5 parameters"):
        fit_structure(t[:5], x[:5], [m.sigma_per_s, m.omega_rad_s], Structure())
    try:  # a start whose model overflows: a clean refusal or a fit, nothing else
        fit = fit_structure(t, x, [-400.0, m.omega_rad_s], Structure())
    except NotIdentifiable:
        pass
    else:
        assert np.all(np.isfinite(fit.theta)) and np.all(np.isfinite(fit.cov))


# -- the logarithmic decrement -------------------------------------------------------------

def test_log_decrement_extrema_are_the_true_extrema_and_its_line_is_the_heights(make, rng):
    m = make.mode(0.02, 4.0, phase=0.3)
    t = np.arange(6000) / FS
    x = damped(t, [m])
    ld = log_decrement(x, FS, 1e-6, 4.0)
    period = 2 * math.pi / m.omega_rad_s
    true = extremum_times(m, t[-1])
    inside = true[(true >= period / 4) & (true <= t[-1] - period / 4)]
    # a quadratic over +-period/12: the decaying envelope shifts each vertex nearly alike, by less than sigma h^2
    np.testing.assert_allclose(ld.extrema_t_s, inside, atol=m.sigma_per_s * (period / 12) ** 2)
    np.testing.assert_allclose(np.diff(ld.extrema_t_s), period / 2, rtol=1e-4)
    # a quadratic fitted over +-a of a cosine's phase is low at the peak by a^4 / 280 (a = pi / 6), every extremum alike
    np.testing.assert_allclose(ld.extrema_value, damped(inside, [m]), rtol=2 * (math.pi / 6) ** 4 / 280)
    np.testing.assert_array_equal(ld.pair_t_s, ld.extrema_t_s[:-1])
    np.testing.assert_allclose(ld.pair_height, np.abs(np.diff(ld.extrema_value)))
    assert ld.used.all() and np.isfinite(ld.chi2_dof) and ld.decrement_stderr > 0
    k = np.arange(ld.pair_height.size)
    np.testing.assert_allclose(ld.pair_height, np.exp(ld.intercept - ld.decrement / 2 * k), rtol=1e-4)


def test_log_decrement_uses_no_extremum_within_a_quarter_period_of_either_edge(make):
    fd = 5.0 * math.sqrt(1 - 0.03**2)
    period = 1 / fd
    for phase in np.linspace(0, 2 * math.pi, 9)[:-1]:
        m = make.mode(0.03, 5.0, phase=phase)
        t = np.arange(3210) / FS
        ld = log_decrement(damped(t, [m]), FS, 1e-6, 5.0)
        true = extremum_times(m, t[-1])
        inside = true[(true >= period / 4 + 1e-3) & (true <= t[-1] - period / 4 - 1e-3)]
        assert ld.extrema_t_s[0] >= period / 4 - 1e-3 and ld.extrema_t_s[-1] <= t[-1] - period / 4 + 1e-3
        assert ld.extrema_t_s[0] == pytest.approx(inside[0], abs=1e-3)
        assert ld.extrema_t_s[-1] == pytest.approx(inside[-1], abs=1e-3)


def test_an_extremum_exactly_a_quarter_period_from_an_edge_is_used(make):
    # undamped at 5 Hz: extrema every 100 samples, the first at sample 50 = period / 4, the last at N - 1 - 50
    t = np.arange(2101) / FS
    x = np.cos(2 * math.pi * 5.0 * (t - 0.05))
    ld = log_decrement(x, FS, 1e-3, 5.0)
    assert ld.extrema_t_s[0] == pytest.approx(0.05, abs=1e-9) and ld.extrema_t_s[-1] == pytest.approx(2.05, abs=1e-9)
    assert ld.decrement == pytest.approx(0.0, abs=1e-9) and ld.mode.fd_hz == pytest.approx(5.0, rel=1e-9)
    # one sample further in, the last extremum is inside the quarter period and left out
    ld = log_decrement(x[:2100], FS, 1e-3, 5.0)
    assert ld.extrema_t_s[-1] == pytest.approx(1.95, abs=1e-9)


def test_extrema_alternate_and_of_two_alike_in_a_row_the_more_extreme_is_kept():
    # Gaussian bumps 10 samples wide; with a 200-sample period, extrema count when 140 samples apart, so
    # the dip between two maxima 140 apart is hidden by a deeper minimum within 140 of it (and the other
    # way round): maxima 1.5 then 2.0 keep the second, minima -0.5 then -0.8 the second, maxima 2.5 then
    # 1.2 the first, two equal minima the first
    n = np.arange(1900.0)
    bumps = [(100, 1.0), (240, -2.0), (300, 1.5), (440, 2.0), (580, -0.5), (720, -0.8), (780, 3.0), (900, -3.0),
             (950, 2.5), (1090, 1.2), (1250, -1.0), (1400, 3.0), (1460, -1.0), (1600, -1.0), (1750, 1.0)]
    x = sum(a * np.exp(-(n - c) ** 2 / (2 * 10**2)) for c, a in bumps)
    x[[1460, 1600]] = -1.0  # exactly equal, as quantised samples are
    np.testing.assert_array_equal(_alternating_extrema(x, 200.0),
                                  [100, 240, 440, 720, 780, 900, 950, 1250, 1400, 1460, 1750])
    # in noise, where such runs are common: increasing, each a local extremum, maxima and minima in turn
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = rng.standard_normal(3000)
        idx = _alternating_extrema(x, 200.0)
        assert idx.dtype.kind == "i" and np.all(np.diff(idx) > 0) and idx[-1] > 3000 - 2 * 200
        is_max = np.array([x[i] >= x[i - 1] and x[i] >= x[i + 1] for i in idx])
        is_min = np.array([x[i] <= x[i - 1] and x[i] <= x[i + 1] for i in idx])
        assert np.all(is_max | is_min) and np.all(is_max[1:] != is_max[:-1])


def test_three_extrema_are_enough_and_two_or_none_are_not(make):
    m = make.mode(0.02, 5.0, phase=0.0)
    period = 2 * math.pi / m.omega_rad_s
    for cycles, n_extrema in ((2.3, 4), (1.8, 3), (1.3, 2)):
        t = np.arange(int(cycles * period * FS)) / FS
        x = damped(t, [m])
        if n_extrema > 2:
            ld = log_decrement(x, FS, 1e-6, 5.0)
            assert ld.extrema_t_s.size == n_extrema and ld.used.sum() == n_extrema - 1
            assert ld.decrement == pytest.approx(2 * math.pi * 0.02 / math.sqrt(1 - 0.02**2), rel=1e-3)
            assert math.isnan(ld.chi2_dof) if n_extrema == 3 else math.isfinite(ld.chi2_dof)  # 2 pairs: no dof
        else:
            with pytest.raises(NotIdentifiable, match="only 2 extrema"):
                log_decrement(x, FS, 1e-6, 5.0)
    for flat in (np.zeros(3000), np.linspace(0.0, 1.0, 3000)):  # nothing oscillates
        with pytest.raises(NotIdentifiable, match="only 0 extrema"):
            log_decrement(flat, FS, 1e-3, 5.0)


def test_noise_alone_has_no_pair_above_the_floor_and_a_noiseless_record_still_has_weights(make, rng):
    with pytest.raises(NotIdentifiable) as err:
        log_decrement(1e-3 * rng.standard_normal(6000), FS, 1e-3, 5.0)
    assert str(err.value) == "0 peak-to-peak pair(s) above 10 x noise; need 2"
    # stated noiseless: noise below 1e-9 of the record's range counts as that
    t = np.arange(6000) / FS
    clean = damped(t, [make.mode(0.04, 5.0)])
    floor = log_decrement(clean, FS, 0.0, 5.0)
    assert floor.decrement_stderr == log_decrement(clean, FS, 1e-9 * np.ptp(clean), 5.0).decrement_stderr > 0


def test_a_growing_oscillation_is_measured_from_its_first_pair_above_the_noise_floor(make):
    zeta, fn = -0.01, 5.0  # negative damping: the amplitude grows out of the noise
    wn = 2 * math.pi * fn
    m = DampedSinusoid(1e-4, 0.3, zeta * wn, wn * math.sqrt(1 - zeta**2))
    t = np.arange(8000) / FS
    ld = log_decrement(damped(t, [m]), FS, 2e-4, fn)
    first = int(np.argmax(ld.used))
    assert first > 0 and ld.used[first:].all()  # the early, small pairs are under the floor
    assert ld.decrement == pytest.approx(2 * math.pi * zeta / math.sqrt(1 - zeta**2), rel=1e-3)
    assert ld.mode.zeta == pytest.approx(zeta, rel=1e-3) and ld.mode.fd_hz == pytest.approx(m.omega_rad_s / (2 * math.pi), rel=1e-5)
    k = np.flatnonzero(ld.used)
    np.testing.assert_allclose(ld.pair_height[k], np.exp(ld.intercept - ld.decrement / 2 * k), rtol=1e-3)


def monte_carlo_decrement(make, snr_db, runs, seed, zeta=0.02, fn=5.0, seconds=6.0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    m = make.mode(zeta, fn)
    noise = make.noise_for_snr(snr_db)
    clean = 0.2 + damped(t, [m])
    out = []
    for _ in range(runs):
        ld = log_decrement(clean + noise * rng.standard_normal(t.size), FS, noise, fn)
        out.append((ld.decrement, ld.decrement_stderr, ld.mode.zeta, ld.mode.zeta_stderr, ld.mode.fd_hz,
                    ld.mode.fd_stderr_hz, ld.chi2_dof))
    return np.array(out)


def test_log_decrement_uncertainties_match_the_monte_carlo_scatter(make):
    # 400 records at 50 dB: the ratio is known to ~4 %, the extrema's first-order errors are exact
    r = monte_carlo_decrement(make, 50, 400, seed=1)
    assert 0.85 < ratio(r[:, 0], r[:, 1]) < 1.15  # the decrement: shared extrema correlate successive pairs
    assert 0.85 < ratio(r[:, 2], r[:, 3]) < 1.15  # zeta
    assert 0.85 < ratio(r[:, 4], r[:, 5]) < 1.15  # f_d, from the extremum times
    assert 0.95 < np.mean(r[:, 6]) < 1.05  # chi2/dof of the height regression: 1 when the noise is the stated one


@pytest.mark.xfail(strict=True, reason="log_decrement's f_d stderr is 1.3-1.6x smaller than the scatter once the "
                                       "used pairs reach the noise floor (SNR <= 40 dB); reported, issue 11")
def test_log_decrement_fd_uncertainty_near_the_noise_floor(make):
    r = monte_carlo_decrement(make, 30, 300, seed=2, zeta=0.03, seconds=4.0)
    assert 0.85 < ratio(r[:, 4], r[:, 5]) < 1.15


def test_chi2_scaling_widens_an_understated_noise_and_never_narrows_an_overstated_one(make, rng):
    t = np.arange(6000) / FS
    m = make.mode(0.02, 5.0)
    noise = make.noise_for_snr(40)
    x = damped(t, [m]) + noise * rng.standard_normal(t.size)
    stated = log_decrement(x, FS, noise, 5.0)
    unscaled = stated.decrement_stderr / math.sqrt(max(1.0, stated.chi2_dof))
    # overstated 3x (same pairs): chi2/dof falls 9x, below 1, and the stderr is the stated noise's, 3x
    over = log_decrement(x, FS, 3 * noise, 5.0, min_snr=10 / 3)
    assert np.array_equal(over.used, stated.used) and over.chi2_dof == pytest.approx(stated.chi2_dof / 9)
    assert over.decrement == pytest.approx(stated.decrement, rel=1e-12)
    assert over.decrement_stderr == pytest.approx(3 * unscaled, rel=1e-9)
    # understated 1.25x: chi2/dof (1 < chi2 < 2 here) scales the stderr back to what the scatter says
    under = log_decrement(x, FS, noise / 1.25, 5.0, min_snr=12.5)
    assert np.array_equal(under.used, stated.used) and 1 < under.chi2_dof < 2
    assert under.decrement_stderr == pytest.approx(unscaled * math.sqrt(stated.chi2_dof), rel=1e-9)


def test_the_noise_of_block_means_is_that_of_the_samples_averaged():
    """``block_mean_noise`` against a simulation: AR(1) noise with a 50 Hz corner at 1 kHz,
    averaged over 26 samples (a 1.59 Hz decay's blocks), has the block means' variance and
    lag-1 autocovariance the model says (within 4 of their sampling errors), and white noise
    stays white with its variance over k."""
    from scipy.signal import lfilter

    from fpse_lab.analysis.noise import autocovariance, block_mean_noise, white

    m = ar1_with_corner(1.0, 50.0, 1000.0)
    b = block_mean_noise(m, 26)
    rng = np.random.default_rng(3)
    n_blocks = 100_000
    x = lfilter([1.0], [1.0, -m.coefficients[0]], m.innovation_std * rng.standard_normal(26 * n_blocks))
    g = autocovariance(x.reshape(-1, 26).mean(axis=1), 1)
    se = g[0] * math.sqrt(2 / n_blocks)
    assert abs(b.std**2 - g[0]) < 4 * se
    model_g1 = b.std**2 * b.coefficients[0]  # AR(1) of the means: gamma_1 = phi gamma_0
    assert abs(model_g1 - g[1]) < 4 * g[0] / math.sqrt(n_blocks)
    assert 0.05 < b.coefficients[0] < 0.09  # the colour left, weak but not nothing
    w = block_mean_noise(white(2.0), 16)
    assert w.white and w.std == pytest.approx(0.5)


def test_a_decay_in_coloured_noise_averaged_to_blocks_has_errors_at_the_bound_not_below(make):
    """A 1.59 Hz decay (zeta 0.31) in AR(1) noise with a 50 Hz corner at 1 kHz, 20 dB: block
    means for 24 a period leave the noise nearly white, and taken as white the least-squares
    errors of f_n and zeta were 0.84-0.87 of the Cramer-Rao bound of the record (an honest
    error cannot be smaller). With the block means' noise from the AR model of the samples'
    own residual (``_sample_noise``) they are at the bound."""
    from scipy.signal import lfilter

    from fpse_lab.analysis.methods import analyze_decay

    fn, zeta = 1.59, 0.31
    noise = ar1_with_corner(1 / math.sqrt(2) / 10, 50.0, 1000.0)
    rng = np.random.default_rng(21)
    t = np.arange(3000) / 1000.0
    mode = make.mode(zeta, fn, amplitude=1.0, phase=0.4)
    ratios = []
    for _ in range(4):
        w = lfilter([1.0], [1.0, -noise.coefficients[0]], noise.innovation_std * rng.standard_normal(t.size))
        x = make.synth(t, 0.7, [mode], 0.0, rng) + w
        a = analyze_decay(x, 1000.0, frequency_hz=fn)
        bound = cramer_rao_bound(t, 0.7, [mode], noise.std, noise=noise)[0]
        m = a.mode("least_squares")
        ratios.append((m.fn_stderr_hz / bound.fn_stderr_hz, m.zeta_stderr / bound.zeta_stderr))
    ratios = np.array(ratios)
    assert a.model.block > 1
    assert np.all(ratios > 0.93) and np.all(ratios < 1.15), ratios


def test_plainly_white_never_skips_colour_the_ar_fit_would_find():
    """``plainly_white`` (a few autocorrelations, the cheap check of every decay's samples) says
    white only where ``fit_ar``'s BIC chooses white too: on white, weakly and clearly coloured
    series of 300-9000 samples; it says coloured for AR(1) noise with a 50 Hz corner."""
    from scipy.signal import lfilter

    from fpse_lab.analysis.noise import fit_ar, plainly_white

    rng = np.random.default_rng(8)
    for phi in (0.0, 0.02, 0.05, 0.1, -0.05):
        for _ in range(40):
            r = lfilter([1.0], [1.0, -phi], rng.standard_normal(int(rng.integers(300, 9000))))
            if plainly_white(r):
                assert fit_ar(r).white, (phi, r.size)
    ar1 = ar1_with_corner(1.0, 50.0, 1000.0)
    assert not any(plainly_white(lfilter([1.0], [1.0, -ar1.coefficients[0]], rng.standard_normal(2000)))
                   for _ in range(20))
