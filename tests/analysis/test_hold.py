"""The release where the held model fits best (fpse_lab.analysis.hold): against the explicit
computation, the truth that made the record, and a record with no hold."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from fpse_lab.analysis.decay import Structure, fit_structure
from fpse_lab.analysis.hold import held_release, profile, residuals
from fpse_lab.analysis.noise import NoiseModel, ar1_with_corner, white

FS = 1000.0


@pytest.mark.parametrize("noise", [white(1.0), ar1_with_corner(1.0, 50.0, FS), NoiseModel(1.0, 0.5, (0.5, -0.2, 0.1))],
                         ids=["white", "ar1", "ar3"])
@pytest.mark.parametrize("cycle", [False, True], ids=["decay", "with-cycle"])
def test_profile_is_the_explicit_least_squares_at_every_release(noise, cycle):
    """The prefix / suffix sums give, at every candidate, the whitened residual sum of squares
    of the held design built and fitted explicitly."""
    rng = np.random.default_rng(3)
    n = 300
    t = np.arange(n) / FS
    E = np.exp(t[:, None] * np.array([-70 + 150j, -20 + 40j]))
    cols = [np.ones(n), *E.real.T, *E.imag.T] + ([0.3 * np.cos(150 * t)] if cycle else [])
    X = np.column_stack(cols)
    x = rng.standard_normal(n) + X[:, :5] @ rng.standard_normal(5)
    idx = np.arange(noise.order + 1, 80)
    explicit = np.array([np.sum(residuals(x, X, 5, r, noise) ** 2) for r in idx])
    np.testing.assert_allclose(profile(x, X, 5, idx, noise), explicit, rtol=1e-9)


def _plucked(rng, zeta=0.5, fn=24.0, snr_db=40.0, n_hold=300, before=None, corner_hz=50.0):
    """A hold at the release position, then a free decay from a random phase, in AR(1) noise
    with a 50 Hz corner (the accuracy grid's; ``corner_hz`` None: white). ``before``: the
    samples before the release instead of the hold (a hand moving the piston)."""
    wn = 2 * math.pi * fn
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    n = n_hold + 1000
    tt = (np.arange(n) - n_hold) / FS
    phase = rng.uniform(-math.pi, math.pi)
    x = 1.0 + np.exp(-s * tt) * np.cos(wd * tt - phase)
    x[:n_hold] = x[n_hold] if before is None else before(tt[:n_hold]) + x[n_hold]
    sigma = 1 / math.sqrt(2) / 10 ** (snr_db / 20)
    if corner_hz is None:
        return x + sigma * rng.standard_normal(n), (s, wd)
    nm = ar1_with_corner(sigma, corner_hz, FS)
    e = nm.innovation_std * rng.standard_normal(n)
    e[0] = sigma * rng.standard_normal()
    return x + lfilter([1.0], [1.0, -nm.coefficients[0]], e), (s, wd)


def _model_from(y, r0, rates):
    """The decay's model fitted from r0 on (t = 0 at r0), as the change point's model is."""
    t = np.arange(y.size - r0) / FS
    return fit_structure(t, y[r0:], np.array(rates), Structure(0, 1, False))


@pytest.mark.parametrize("offset", [-8, -3, -1, 1, 3, 8])
def test_release_found_from_a_wrong_start(offset):
    """From a release a few samples early (hold samples in the model's fit) or late, under
    AR(1) noise, the held model's profile, with the model refitted from what it finds (as
    identify does, three passes at most), finds the sample where the piston was let go."""
    rng = np.random.default_rng(100 + offset)
    found = []
    for _ in range(5):
        y, rates = _plucked(rng)
        r = 300 + offset
        for _ in range(3):
            held = held_release(y, r, _model_from(y, r, rates), 1, FS, r - 22, r + 150, 21)
            if held is None or held.index == r:
                break
            r = held.index
        found.append(r)
    assert found == [300] * 5


def test_no_hold_before_the_release_is_no_release():
    """A piston plucked while it still swings (at a tenth of the pluck's amplitude) was not
    held: no release is returned and the change point's stands."""
    rng = np.random.default_rng(7)
    y, rates = _plucked(rng, before=lambda tt: 0.1 * np.sin(2 * math.pi * 24.0 * tt))
    fit = _model_from(y, 300, rates)
    assert held_release(y, 300, fit, 1, FS, 278, 450, 21) is None


def test_release_of_a_grid_trial_the_change_point_put_early():
    """Trial 1 of the accuracy grid's cell zeta 0.5, 24 Hz, 40 dB, AR(1) noise (no event): the
    change point put the release 10 samples early (hold samples in the fit: zeta 0.435 +-
    0.005, 14 standard errors off). Through identify, the release is now the true one."""
    from accuracy_bench import identified

    out = identified(dict(zeta=0.5, fn=24.0, snr=40, noise="ar1", drift=0.0, lc=0.0), 1, event=False)
    assert out["discarded"] == 0


def test_a_fast_mode_extrapolated_back_does_not_break_the_profile():
    """A model with a mode that is over in a millisecond (the selection's answer to a
    release transient: sigma 16,000 /s, an amplitude of 1e108 at t = 0) overflows when
    extrapolated to candidates before its start: those cost infinitely much, and the others
    are still profiled (before: 'Singular matrix', then 'Eigenvalues did not converge', and a
    simulated run's channel was not identified)."""
    from dataclasses import replace

    rng = np.random.default_rng(11)
    y, rates = _plucked(rng)
    fit = _model_from(y, 303, rates)
    fast = replace(fit, structure=Structure(0, 2, False), theta=np.r_[fit.theta, 16000.0, 60.0],
                   beta=np.r_[fit.beta, 1e108, 1e108])
    held = held_release(y, 303, fast, 1, FS, 100, 450, 200)
    assert held is None or 100 < held.index < 450


def test_heavy_decay_at_20_db_peak_region_from_its_loud_part():
    """Trial 0 of the accuracy grid's cell zeta 0.5, 24 Hz, 20 dB, white (the pluck event): the
    release was found exactly, but over the 2 s record the periodogram's highest bin was a noise
    bin and the peak region 44-48 Hz, so least squares' f_d of 19.3 Hz (the truth 20.8) was
    "outside the spectral peak" and the decay refused. The region is now that of the record's
    loud part, and of the record from the release (not the first model's, from after the
    decay was over)."""
    from accuracy_bench import identified

    identified(dict(zeta=0.5, fn=24.0, snr=20, noise="white", drift=0.0, lc=0.0), 0, event=True)


def test_a_decay_that_starts_with_a_jump_keeps_its_release():
    """A record whose position jumps at the release (the app tests' synthetic sweep: rest, then
    a decay from 2 mm at once; no piston does that, but a glitch or a synthetic file may): the
    held model cannot hold that level, its best release lies before the jump where the decay
    extrapolated back crosses the rest level, and the model from there fits its record far worse.
    The change point's release (the jump) stands (before: 8-24 samples early, three modes,
    zeta 0.152 for 0.180)."""
    from fpse_lab.analysis.channel import ArrayChannel
    from fpse_lab.analysis.identify import identify

    fs, zeta, fn = 500.0, 0.18, 5.6
    wn = 2 * math.pi * fn
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    u = np.arange(600) / fs
    x = np.concatenate([np.zeros(400), 2e-3 * np.exp(-s * u) * (np.cos(wd * u) + s / wd * np.sin(wd * u))])
    x += 5e-6 * np.random.default_rng(5).standard_normal(x.size)
    d = identify({"x_p": ArrayChannel("x_p", "m", fs, x)})["channels"]["x_p"]["decay"]
    assert d["release"]["index"] == 400
    assert abs(d["zeta"] - zeta) < 3 * d["zeta_stderr"]


@pytest.mark.parametrize("cell, k", [
    (dict(zeta=0.5, fn=24.0, snr=40, noise="ar1", drift=0.0, lc=0.0), 28),
    (dict(zeta=0.31, fn=5.6, snr=20, noise="white", drift=0.05, lc=0.0), 0),
], ids=["zeta0.5-40dB-ar1-t28", "zeta0.31-20dB-drift-t0"])
def test_release_search_frequency_from_the_hold_end_only_where_the_peak_is_no_noise(cell, k):
    """Grid trials whose envelope's segment starts after the first swing: from there the
    spectral peak misses the decay (3.8 Hz for 24 Hz: the release search then ran with a period
    of 262 samples and found no decay above the noise). From the hold's end the peak is the
    decay's, but at 20 dB a peak of a period of decay may be noise (43.5 Hz for 5.6 Hz): it
    counts only where it stands 20 noise powers above its bin."""
    from accuracy_bench import identified

    identified(cell, k, event=k % 2 == 0)


@pytest.mark.parametrize("seed", range(6))
def test_release_search_profiles_the_rates_with_the_release(seed):
    """A heavy decay at 20 dB in white noise (the search's premise) with no model and no
    frequency to start from (the band the envelope searches): the search's cost is no higher
    than the cost at the true release and rates (it is the minimum over both), and its release
    within 5 samples (an eighth of a period) of the truth. (Under AR(1) noise the release
    moves further: there the decay's model, its noise model found, moves it again: ``_held``.)"""
    from fpse_lab.analysis.hold import release_search

    rng = np.random.default_rng(seed)
    y, (s, wd) = _plucked(rng, snr_db=20.0, corner_hz=None)
    n_hold = 300
    found = release_search(y, 200, 450, 240, 340, FS, (0.3, 150.0))
    t = (np.arange(200, 450) - n_hold) / FS
    E = np.exp(np.maximum(t, 0) * complex(-s, wd))
    X = np.column_stack([np.ones(t.size), E.real, E.imag])
    at_truth = float(np.sum(residuals(y[200:450], X, 3, 0) ** 2))
    assert found.cost <= at_truth * (1 + 1e-9)
    assert abs(found.index - n_hold) <= 5


@pytest.mark.parametrize("k, event, before", [(1, False, "no decay above the noise"),
                                              (97, False, "half_power at 325 Hz, fn 861 CRB off"),
                                              (4, True, "no decay above the noise")])
def test_heavy_decay_at_20_db_from_the_searched_release(k, event, before):
    """Grid trials of the cell zeta 0.5, 24 Hz, 20 dB, white: the change point's model, from
    after the first swing, was the noise's, and the decay refused or the biased half-power
    chosen. From the release the held model finds with its rates profiled, least squares."""
    from accuracy_bench import identified

    identified(dict(zeta=0.5, fn=24.0, snr=20, noise="white", drift=0.0, lc=0.0), k, event=event)


@pytest.mark.parametrize("k", [1, 67])
def test_a_release_that_left_out_the_first_swing_is_searched_again(k):
    """Grid trials of the cell zeta 0.5, 5.6 Hz, 20 dB, white, into a 10 % limit cycle (no
    event): the change point put the release 72-83 samples (nearly half a period) late, after
    the decay's first swing, and its model was the limit cycle: a `decay` of zeta 0.0007 +-
    0.0013 (390 standard errors off) or 0.0023 +- 0.0013. The half period before that release
    spreads more than the period after it; the searched release fits better by far, and from
    it the decay and the cycle are found."""
    from accuracy_bench import identified

    out = identified(dict(zeta=0.5, fn=5.6, snr=20, noise="white", drift=0.0, lc=0.1), k, event=False)
    assert out["regime"] == "decay_to_limit_cycle"
    assert abs(out["discarded"]) <= 3


def test_a_release_far_off_is_moved_until_the_held_model_stops_moving_it():
    """Trial 77 of the grid's cell zeta 0.5, 24 Hz, 40 dB, AR(1), into a 10 % limit cycle (no
    event): the change point put the release 18 samples early; with the rates of a model
    fitted there (pulled by the hold's samples) the held model moved it 3 samples a pass, and
    after 3 passes, 9 samples early, a second, fast mode took the rest of the hold: zeta
    0.404 +- 0.005, 19.6 standard errors off. It now moves until it stops."""
    from accuracy_bench import identified

    out = identified(dict(zeta=0.5, fn=24.0, snr=40, noise="ar1", drift=0.0, lc=0.1), 77, event=False)
    assert abs(out["discarded"]) <= 3
