"""identify on the signals of issue 10: coloured noise, drift, a decay into a limit cycle,
short records, NaN holes; against the truth that made them and its Cramer-Rao bound."""

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.signal import lfilter

from fpse_lab.analysis.channel import ArrayChannel
from fpse_lab.analysis.crb import cramer_rao_bound
from fpse_lab.analysis.decay import DampedSinusoid
from fpse_lab.analysis.identify import identify
from fpse_lab.analysis.methods import decay_model
from fpse_lab.analysis.noise import ar1_with_corner, fit_ar, white, whiten

FS = 1000.0


@dataclass
class Event:
    time_s: float
    kind: str
    detail: dict


def _pluck(rng, zeta, fn, snr_db, *, hold=0.3, duration=3.0, noise="white", drift=0.0, lc=0.0, phase=None):
    """Hold at the release position, then a free decay of amplitude 1 (mm) from a random phase."""
    wn = 2 * math.pi * fn
    s, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)
    n_hold, n = int(hold * FS), int((hold + duration) * FS)
    t = np.arange(n) / FS
    tt = t[n_hold:] - hold
    phase = rng.uniform(-math.pi, math.pi) if phase is None else phase
    x = np.empty(n)
    x[n_hold:] = 1.0 + np.exp(-s * tt) * np.cos(wd * tt - phase) + lc * np.cos(wn * tt - 1.0)
    x[:n_hold] = x[n_hold]
    x += drift * (t - hold) / duration
    sigma = 1 / math.sqrt(2) / 10 ** (snr_db / 20)
    if noise == "ar1":
        model = ar1_with_corner(sigma, 50.0, FS)
        e = model.innovation_std * rng.standard_normal(n)
        e[0] = sigma * rng.standard_normal()
        w = lfilter([1.0], [1.0, -model.coefficients[0]], e)
    else:
        model, w = white(sigma), sigma * rng.standard_normal(n)
    truth = dict(mode=DampedSinusoid(1.0, phase, s, wd), t=tt, noise=model,
                 lc=DampedSinusoid(lc, 1.0, 0.0, wn) if lc else None, drift=drift)
    return x + w, truth


def _decay(x, events=()):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing may escape identify as a Python warning
        return identify({"x_p": ArrayChannel("x_p", "mm", FS, x)}, list(events))["channels"]["x_p"]


def test_first_swing_belongs_to_the_decay(rng):
    """The release is found to a few samples, with and without the pluck event."""
    for k in range(4):
        x, _ = _pluck(rng, 0.21, 5.6, 40)
        ch = _decay(x, [Event(0.3, "pluck", {})] if k % 2 else [])
        release = ch["segments"][0]["decay"]["release"]["time_s"]
        assert abs(release - 0.3) <= 0.004  # 4 samples of 178 per period


def test_ar1_noise_is_modelled_and_its_intervals_cover(rng):
    """AR(1) noise with a 50 Hz corner under a 24 Hz decay (where the colour survives the block
    averaging): the noise model is AR, and the 95 % intervals cover the truth in 6 or more of
    8 trials (binomial: probability 0.994 at 95 % coverage; a white-noise error, half as
    wide, covers about 68 %: 6 or more with probability 0.35). Its RMSE is not asserted here:
    it is 1.9 x the coloured-noise bound there (docs/identify.md, the misses)."""
    cover = 0
    for _ in range(8):
        x, tr = _pluck(rng, 0.05, 24.0, 40, noise="ar1", duration=2.0)
        d = _decay(x)["decay"]
        assert d["noise"]["model"].startswith("AR(")
        cover += abs(d["zeta"] - 0.05) <= 1.96 * d["zeta_stderr"]
    assert cover >= 6


def test_drift_is_found_and_reported(rng):
    x, _ = _pluck(rng, 0.05, 5.6, 40, drift=0.05, duration=4.0)
    d = _decay(x)["decay"]
    assert d["baseline"]["order"] >= 1
    assert d["baseline"]["drift_per_s"] == pytest.approx(0.05 / 4.0, rel=0.1)
    assert abs(d["zeta"] - 0.05) < 4 * d["zeta_stderr"]


def test_decay_into_a_limit_cycle(rng):
    """A decay that settles into a 10 % limit cycle: a decay row with the true damping, a
    limit_cycle row with the cycle's amplitude and frequency, regime decay_to_limit_cycle."""
    x, _ = _pluck(rng, 0.21, 5.6, 40, lc=0.1, phase=0.0)
    ch = _decay(x)
    assert ch["regime"] == "decay_to_limit_cycle"
    assert [r["regime"] for r in ch["segments"]] == ["decay", "limit_cycle"]
    d = ch["decay"]
    assert abs(d["zeta"] - 0.21) < 4 * d["zeta_stderr"]
    lc = ch["segments"][1]
    assert lc["amplitude"] == pytest.approx(0.1, abs=4 * lc["amplitude_stderr"])
    assert lc["frequency_hz"] == pytest.approx(5.6, abs=4 * lc["frequency_stderr_hz"])
    assert ch["oscillation"]["regime"] == "limit_cycle"


def test_decay_cancelling_its_limit_cycle_is_one_decay(rng):
    """A light decay in antiphase with a limit cycle at its frequency: the envelope dips to the
    noise where the two cancel and rises again, slower than it fell; without an event that is
    no new pluck (the benchmark's regime failures at 1.59 Hz before the dip test)."""
    x, _ = _pluck(rng, 0.05, 1.59, 40, lc=0.1, phase=1.0 + math.pi, duration=10.0)
    ch = _decay(x)
    assert ch["regime"] == "decay_to_limit_cycle"
    assert ch["decay"]["n_decays"] == 1
    assert abs(ch["decay"]["zeta"] - 0.05) < 4 * ch["decay"]["zeta_stderr"]


def test_decay_cancelling_its_limit_cycle_keeps_the_cycle_after_the_dip(rng):
    """A very light decay (zeta 0.005, 24 Hz) in antiphase with its limit cycle: the envelope
    stays below the noise floor for longer than a dip is bridged, so the segmentation ends the
    decay there and calls the cycle's recovery a growth. The decay's record is the whole record
    (one decay, regime decay_to_limit_cycle), and its f_n as well determined as the record
    allows: a standard error within 1.5 x the Cramer-Rao bound of the whole record (from the
    dip only: 30 x), the truth within 4 of them."""
    zeta, fn = 0.005, 24.0
    x, truth = _pluck(rng, zeta, fn, 40, lc=0.1, phase=1.0 + math.pi, duration=6.6)
    ch = _decay(x)
    assert ch["regime"] == "decay_to_limit_cycle"
    assert [r["regime"] for r in ch["segments"]] == ["decay", "limit_cycle"]
    d = ch["decay"]
    assert d["duration_s"] > 6.0
    bound = cramer_rao_bound(truth["t"], 1.0, [truth["mode"]], truth["noise"].std, sustained=truth["lc"],
                             noise=truth["noise"])[0]
    assert d["fn_stderr_hz"] < 1.5 * bound.fn_stderr_hz
    assert abs(d["fn_hz"] - fn) < 4 * d["fn_stderr_hz"]
    assert abs(d["zeta"] - zeta) < 4 * d["zeta_stderr"]


@pytest.mark.parametrize("seed", [7, 21])
def test_cycle_kept_by_its_likelihood_ratio_where_the_wald_test_fails(seed):
    """A 1.59 Hz decay at zeta 0.005 over its one time constant (20 s) into a 10 % limit cycle at
    20 dB: the cycle is about 5 of its Cramer-Rao errors, and the fit with it puts a small cycle
    near the decay's frequency, where the amplitude's local (Wald) error is several times what
    the likelihood says. Records (these seeds) where the Wald test dropped the cycle although
    the fit without it costs more than the threshold: the model keeps it (the likelihood ratio
    passes), and the decay's errors cover the truth (without the cycle: 21-39 stderr off)."""
    x, _ = _pluck(np.random.default_rng(seed), 0.005, 1.59, 20, lc=0.1, duration=20.0)
    dm = decay_model(x[300:], FS)
    assert dm.fit.structure.sustained
    assert any(t.component == "limit cycle" and t.kind == "likelihood_ratio" and t.passed for t in dm.tests)
    m = dm.fit.mode(0)
    assert abs(m.zeta - 0.005) < 3 * m.zeta_stderr
    assert abs(m.fn_hz - 1.59) < 3 * m.fn_stderr_hz


def test_two_periods_identify(rng):
    """A 2 s record of a 1.59 Hz decay (3.2 periods; the issue's 'too short' failure)."""
    x, _ = _pluck(rng, 0.05, 1.59, 40, hold=0.2, duration=1.8)
    d = _decay(x)["decay"]
    assert abs(d["zeta"] - 0.05) < 4 * d["zeta_stderr"]
    assert abs(d["fn_hz"] - 1.59) < 4 * d["fn_stderr_hz"]


def test_short_nan_holes_are_bridged_and_change_nothing_much(rng):
    x, _ = _pluck(rng, 0.05, 5.6, 40)
    clean = _decay(x)["decay"]
    holey = x.copy()
    for i in (700, 1400, 2100):
        holey[i:i + 3] = np.nan
    ch = _decay(holey)
    d = ch["decay"]
    assert ch["bridged_holes"] == 3 and any("bridged" in w for w in ch["warnings"])
    assert abs(d["zeta"] - clean["zeta"]) < 0.3 * clean["zeta_stderr"]
    assert abs(d["fn_hz"] - clean["fn_hz"]) < 0.3 * clean["fn_stderr_hz"]


def test_whitening_is_exact_for_ar1():
    """The innovations of a stationary AR(1) series are white with the innovation variance,
    the first sample included (Prais-Winsten)."""
    rng = np.random.default_rng(1)
    model = ar1_with_corner(1.0, 50.0, FS)
    phi = model.coefficients[0]
    e = model.innovation_std * rng.standard_normal((4000, 50))
    e[0] = rng.standard_normal(50)
    w = lfilter([1.0], [1.0, -phi], e, axis=0)
    out = whiten(w, model)
    assert np.std(out[0]) == pytest.approx(model.innovation_std, rel=0.25)
    assert np.std(out) == pytest.approx(model.innovation_std, rel=0.02)
    fitted = fit_ar(w[:, 0])
    assert fitted.order >= 1 and fitted.coefficients[0] == pytest.approx(phi, abs=0.05)


def test_heavily_damped_decay_with_drift_into_a_limit_cycle(rng):
    """The hard case of issue 10: zeta 0.31 (over in three periods) with a 5 % drift and a
    10 % limit cycle: the model holds all three, the decay's estimate is within its errors
    (which include their correlation with the decay), and the cycle is measured."""
    for k in range(2):
        x, _ = _pluck(rng, 0.31, 5.6, 40, drift=0.05, lc=0.1, duration=2.0)
        ch = _decay(x, [Event(0.3, "pluck", {})] if k else [])
        d = ch["decay"]
        assert ch["regime"] == "decay_to_limit_cycle"
        assert d["baseline"]["order"] >= 1 and d["limit_cycle"] is not None
        assert abs(d["zeta"] - 0.31) < 4 * d["zeta_stderr"]
        assert abs(d["fn_hz"] - 5.6) < 4 * d["fn_stderr_hz"]
        lc = d["limit_cycle"]
        assert abs(lc["amplitude"] - 0.1) < 4 * lc["amplitude_stderr"]
        assert {t["component"] for t in d["tests"]} >= {"limit cycle", "linear drift"}


def test_no_limit_cycle_or_drift_from_noise(rng):
    """Pure decays in white and in AR(1) noise: no limit cycle is added (the regime stays a
    decay) and the tests that keep the model small are reported."""
    for noise in ("white", "ar1", "white", "ar1"):
        x, _ = _pluck(rng, 0.21, 5.6, 40, noise=noise, duration=2.0)
        ch = _decay(x)
        assert ch["regime"] == "decay"
        assert ch["decay"]["limit_cycle"] is None
        assert all(not t["passed"] for t in ch["decay"]["tests"] if t["test"] == "score")


def test_other_methods_run_on_the_best_decay_only(make, rng):
    """Matrix pencil, Hilbert and half-power run on the best-determined decay only; the log
    decrement (the thesis's method, cheap) on every decay."""
    _, x = make.pluck_train(FS, 12.0, [1.0, 5.0, 9.0], 0.05, 4.0, 0.5, 1.0, 1e-3, rng)
    ch = _decay(x)
    ran = [s["index"] for s in ch["segments"] if "error" not in s["decay"]["methods"]["matrix_pencil"]]
    assert len(ran) == 1 and ch["spectrum"]["segment"] == ran[0]
    others = [s for s in ch["segments"] if s["index"] != ran[0]]
    assert all(s["decay"]["methods"][m]["error"].startswith("not run") for s in others
               for m in ("matrix_pencil", "hilbert", "half_power"))
    for s in ch["segments"]:
        ld = s["decay"]["methods"]["log_decrement"]
        assert "error" not in ld and abs(ld["zeta"] - 0.05) < 5 * ld["zeta_stderr"]
    assert ch["decay"]["n_decays"] == 3 and ch["decay"]["method"] == "least_squares"


def test_coloured_noise_alone_has_no_segments(rng):
    """The envelope's floor is measured from the noise's own spectrum: AR(1) noise, whose level
    above fs/4 reads a third of its std, does not pass for oscillations."""
    from fpse_lab.analysis.segment import find_segments

    e = rng.standard_normal(60_000)
    phi = ar1_with_corner(1.0, 50.0, FS).coefficients[0]
    _, segs = find_segments(ArrayChannel("x_p", "mm", FS, lfilter([1.0], [1.0, -phi], e)))
    assert segs == ()


def test_heavy_decay_frequency_from_its_loud_part():
    """zeta 0.5 at 24 Hz is above the noise for about two periods of a 2 s record: the
    frequency that sets the release search (periods, margins) comes from those periods, not
    from a spectral peak of the whole record (broad, barely above the noise's), nor from the
    envelope's hint (the hold's step outweighs the decay there: 4 Hz)."""
    from fpse_lab.analysis.identify import _read_segment

    fd = 24.0 * math.sqrt(1 - 0.5**2)
    for k, phase in enumerate(np.linspace(-3, 3, 8)):
        x, _ = _pluck(np.random.default_rng(k), 0.5, 24.0, 40, duration=2.0, phase=phase)
        _, _, f = _read_segment(ArrayChannel("x", "mm", FS, x), 0, x.size, 4.0, skip=320)  # 20 ms after it
        assert abs(f / fd - 1) < 0.25, (phase, f)


def test_heavy_decay_into_a_limit_cycle_released_before_it_fades():
    """zeta 0.5 at 24 Hz into a 10 % limit cycle, no event: the envelope's peak lags the release
    by a third of a period, and the decay selected from a safe start after it is mostly the
    cycle (a light mode that explains nothing before it); the end of the first swing brackets
    the release (without it: released 25-35 ms late, zeta 0.0 for 0.5)."""
    for seed in (3, 11):
        x, _ = _pluck(np.random.default_rng(seed), 0.5, 24.0, 40, duration=2.0, lc=0.1)
        d = _decay(x)["decay"]
        assert abs(d["release"]["time_s"] - 0.3) <= 0.004
        assert abs(d["zeta"] - 0.5) < 4 * d["zeta_stderr"]


def test_heavy_decay_into_a_limit_cycle_frequency_from_the_whole_record():
    """zeta 0.5 at 5.6 Hz into a 10 % limit cycle at 5.6 Hz: the cycle keeps the whole record
    loud (it is no noise), so the frequency comes from all of it, the cycle's line, not from the
    first tenth of a second (before: the envelope's 1.6 Hz, the release search periods 3.5 x too
    long and the release a period late)."""
    from fpse_lab.analysis.identify import _read_segment

    for k, phase in enumerate(np.linspace(-3, 3, 4)):
        x, _ = _pluck(np.random.default_rng(k), 0.5, 5.6, 40, duration=2.0, phase=phase, lc=0.1)
        _, _, f = _read_segment(ArrayChannel("x", "mm", FS, x), 0, x.size, 1.59, skip=320)
        assert abs(f / 5.6 - 1) < 0.05, (phase, f)


def test_heavy_slow_decay_into_a_limit_cycle_released_before_it_fades():
    """A trial of the accuracy grid (zeta 0.5 at 1.59 Hz, 60 dB, 16-bit, into a 10 % limit
    cycle, no event): the envelope's time constant is the hold's and the cycle's (0.9 s, the
    decay's 0.2 s), so the margin after the first swing is a quarter period (175 ms) and from
    there too the model is mostly the cycle; a quarter of the margin after the first swing
    brackets the release (before: 251 samples late, zeta 0.18 +- 230)."""
    from accuracy_bench import trial

    cell = dict(zeta=0.5, fn=1.59, snr=60, noise="q16", drift=0.0, lc=0.1)
    bench, rec = trial(cell, 7)  # trial 7 has no event (odd trials have none)
    out = bench.run_fpse(rec, with_event=False)
    assert abs(out["discarded"]) <= 5
    assert abs(out["zeta"] - 0.5) < 4 * out["zeta_se"]
    assert out["zeta_se"] < 5 * rec["bound"].zeta_stderr


def test_slow_decay_released_near_its_extreme_is_released_there():
    """A trial of the accuracy grid (zeta 0.31 at 1.59 Hz, 60 dB, 16-bit, no event): released
    near its extreme, the decay leaves the hold slowly and the change point's cost has a narrow
    minimum at the release between broad shoulders; a coarse grid refined around its best
    missed it (34 samples early, zeta 5.5 stderr low). Every candidate is evaluated."""
    from accuracy_bench import trial

    cell = dict(zeta=0.31, fn=1.59, snr=60, noise="q16", drift=0.0, lc=0.0)
    bench, rec = trial(cell, 23)  # trial 23 has no event
    out = bench.run_fpse(rec, with_event=False)
    assert abs(out["discarded"]) <= 3
    assert abs(out["zeta"] - 0.31) < 3 * out["zeta_se"]


def test_a_decay_above_the_noise_for_two_envelope_points_is_a_segment():
    """Trial 14 of the accuracy grid's cell zeta 0.31, 24 Hz, 20 dB, AR(1) (the pluck event):
    the decay is above the noise for 40 ms, four points of the envelope with its peak the
    third, and a decay segment needed three from its peak: "the record (2.3 s) is too short
    for one period of its oscillation". Alone in its piece, two points make the segment."""
    from accuracy_bench import identified

    identified(dict(zeta=0.31, fn=24.0, snr=20, noise="ar1", drift=0.0, lc=0.0), 14, event=True)


@pytest.mark.parametrize("k", [48, 68])
def test_a_limit_cycle_kept_through_the_held_move_keeps_its_test(k):
    """Trials of the accuracy grid's cell zeta 0.5, 24 Hz, 20 dB, AR(1), into a 10 % limit cycle
    (48: the pluck event; 68 too): the check round added the cycle, the held model then moved the
    release a sample, and the refit from there carried no tests, so the cycle's regime test had
    no statistic (p = nan) and the channel was a plain ``decay``. The components are tested
    again on the refit's record."""
    from accuracy_bench import trial

    cell = dict(zeta=0.5, fn=24.0, snr=20, noise="ar1", drift=0.0, lc=0.1)
    bench, rec = trial(cell, k)
    out = bench.run_fpse(rec, with_event=k % 2 == 0)
    assert out["regime"] == "decay_to_limit_cycle", out
    assert abs(out["zeta"] - 0.5) < 3 * out["zeta_se"] and abs(out["fn"] - 24.0) < 3 * out["fn_se"]


def test_a_heavy_decay_beside_a_limit_cycle_needs_its_frequency_to_a_third_only():
    """Trial 4 of the same cell (the pluck event): the decay is over in less than a period, and
    the model with the cycle put its frequency at 19.2 +- 5.4 Hz (28 %): refused as "not an
    oscillation" (20 % then), so the channel was a plain decay, its residual holding the
    cycle. Beside a cycle a decay's frequency must be known to a third."""
    from accuracy_bench import trial

    cell = dict(zeta=0.5, fn=24.0, snr=20, noise="ar1", drift=0.0, lc=0.1)
    bench, rec = trial(cell, 4)
    out = bench.run_fpse(rec, with_event=True)
    assert out["regime"] == "decay_to_limit_cycle", out
    assert abs(out["zeta"] - 0.5) < 3 * out["zeta_se"] and abs(out["fn"] - 24.0) < 3 * out["fn_se"]


def test_a_release_found_late_where_the_held_model_points_earlier_is_searched():
    """Trial 81 of the accuracy grid's cell zeta 0.5, 5.6 Hz, 20 dB, AR(1), into a 10 % limit
    cycle (no event): the change point's release was 30 samples late, the model from there the
    cycle taken for a decay (zeta 0.012 +- 0.002, 195 stderr off), and the held model's best
    release, one sample from the truth, fit better by a likelihood ratio of 3.81 only, short of
    a move. A held model's best release that far before the one found now sends it to the
    release search."""
    from accuracy_bench import trial

    cell = dict(zeta=0.5, fn=5.6, snr=20, noise="ar1", drift=0.0, lc=0.1)
    bench, rec = trial(cell, 81)
    out = bench.run_fpse(rec, with_event=False)
    assert out["regime"] == "decay_to_limit_cycle" and out["searched"], out
    assert abs(out["discarded"]) <= 5
    assert abs(out["zeta"] - 0.5) < 3 * out["zeta_se"] and abs(out["fn"] - 5.6) < 3 * out["fn_se"]


def test_a_cycle_at_the_decays_frequency_keeps_its_wide_errors_under_the_samples_noise():
    """Trial 13 of the accuracy grid's cell zeta 0.005, 1.59 Hz, 40 dB, AR(1), into a 10 % limit
    cycle (no event): the cycle sits at the decay's own frequency, and the covariance is the one
    of the cycle at exactly that frequency (the two are told apart only by the envelope's
    shape). The refit under the noise of the samples' residual had dropped that: zeta 19 and
    f_n 18 of its standard errors off (20 times too small errors). Now within 3."""
    from accuracy_bench import identified

    out = identified(dict(zeta=0.005, fn=1.59, snr=40, noise="ar1", drift=0.0, lc=0.1), 13, event=False)
    assert out["regime"] == "decay_to_limit_cycle"
