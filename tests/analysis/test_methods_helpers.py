"""The helpers of analysis/methods.py and decay.py that choose what a decay reports."""

import math

import numpy as np
import pytest


def test_the_reported_mode_is_the_one_that_rings_not_the_largest_at_the_release():
    """A sweep of config2 fitted the piston (5.30 Hz, zeta 0.218, 2.85 mm) beside the release's
    heavily damped transient (8.22 Hz, zeta 0.80, 3.24 mm), both in the spectral peak region
    [0, 10.1] Hz: the largest at the release is the transient, the mode with the most energy
    over the 2.3 s record is the piston's, and that one is reported."""
    import math
    from types import SimpleNamespace

    from fpse_lab.analysis.methods import primary_mode, reported_mode
    from fpse_lab.analysis.modal import ModeEstimate

    def mode(fd, zeta):
        wn = 2 * math.pi * fd / math.sqrt(1 - zeta**2)
        return ModeEstimate.from_sigma_omega(zeta * wn, 2 * math.pi * fd, [[1e-6, 0], [0, 1e-6]])

    modes = [mode(5.30, 0.218), mode(8.22, 0.80)]
    amplitudes = [2.85e-3, 3.24e-3]
    fit = SimpleNamespace(structure=SimpleNamespace(n_modes=2, sustained=False), mode=lambda i: modes[i],
                          amplitude=lambda i: (amplitudes[i], 1e-6, 0.0))
    region = (0.0, 10.1)
    assert primary_mode(fit, 2.3, region) == 1  # by amplitude: the transient
    assert reported_mode(fit, 2.3, region) == 0  # by energy: the piston
    # energy = A^2 (1 - exp(-2 sigma T)) / (2 sigma): the piston's is 7 times the transient's
    energy = [a**2 * -math.expm1(-2 * m.sigma_per_s * 2.3) / (2 * m.sigma_per_s) for a, m in zip(amplitudes, modes)]
    assert energy[0] > 5 * energy[1]


def test_the_main_mode_beside_a_limit_cycle_is_judged_by_its_own_bandwidth():
    """zeta 0.5 at 24 Hz (f_d 20.8 Hz, amplitude 1) into a 10 % limit cycle at 24 Hz: the
    spectral peak region is the cycle's narrow line [22.8, 25.4] Hz, and a remnant light mode
    (0.13 % of the amplitude, zeta 0.009) lies in it. The decay's half-power band
    [f_d - sigma / pi, f_d + sigma / pi] (sigma 75 /s: +- 24 Hz) reaches the region, as
    ``_choose`` requires of a chosen method's mode, and its energy over the 2 s record is 10^4
    times the remnant's: the decay is reported, not the remnant."""
    import math
    from types import SimpleNamespace

    from fpse_lab.analysis.methods import primary_mode, reported_mode
    from fpse_lab.analysis.modal import ModeEstimate

    def mode(fd, zeta):
        wn = 2 * math.pi * fd / math.sqrt(1 - zeta**2)
        return ModeEstimate.from_sigma_omega(zeta * wn, 2 * math.pi * fd, [[1e-6, 0], [0, 1e-6]])

    modes = [mode(23.33, 0.0088), mode(20.87, 0.4975)]
    amplitudes = [1.3e-3, 1.0]
    fit = SimpleNamespace(structure=SimpleNamespace(n_modes=2, sustained=False), mode=lambda i: modes[i],
                          amplitude=lambda i: (amplitudes[i], 1e-6, 0.0))
    region = (22.8, 25.4)
    assert not region[0] <= modes[1].fd_hz <= region[1]
    assert region[0] - modes[1].sigma_per_s / math.pi <= modes[1].fd_hz
    energy = [a**2 * -math.expm1(-2 * m.sigma_per_s * 2.0) / (2 * m.sigma_per_s) for a, m in zip(amplitudes, modes)]
    assert energy[1] > 1e3 * energy[0]
    assert reported_mode(fit, 2.0, region) == 1
    # and the main mode the selection builds on (the largest at the release) is the decay too:
    # beside it the remnant, or the cycle fitted as an undamped mode, is a further mode
    assert primary_mode(fit, 2.0, region) == 1


def test_beside_a_limit_cycle_the_main_mode_is_judged_as_the_fit_was_accepted():
    """At 20 dB a zeta-0.5 decay over in a period has its f_d known to 25-30 %: a fit with a
    limit cycle is accepted when its main mode's f_d is known to a third (SUSTAINED_FD_SPREAD),
    and the main mode among several is judged the same way. At FD_SPREAD alone the decay
    would not count as oscillating and a remnant light mode, 0.1 % of its amplitude, would be
    the main mode of a fit accepted for the decay."""
    from types import SimpleNamespace

    from fpse_lab.analysis.methods import FD_SPREAD, SUSTAINED_FD_SPREAD, primary_mode, reported_mode
    from fpse_lab.analysis.modal import ModeEstimate

    def mode(fd, zeta, fd_se):
        wn = 2 * math.pi * fd / math.sqrt(1 - zeta**2)
        return ModeEstimate.from_sigma_omega(zeta * wn, 2 * math.pi * fd, [[1e-6, 0], [0, (2 * math.pi * fd_se)**2]])

    modes = [mode(23.33, 0.0088, 0.01), mode(20.87, 0.4975, 0.27 * 20.87)]
    assert FD_SPREAD * modes[1].fd_hz < modes[1].fd_stderr_hz < SUSTAINED_FD_SPREAD * modes[1].fd_hz
    amplitudes = [1.3e-3, 1.0]
    region = (22.8, 25.4)
    for sustained, main in ((True, 1), (False, 0)):
        fit = SimpleNamespace(structure=SimpleNamespace(n_modes=2, sustained=sustained), mode=lambda i: modes[i],
                              amplitude=lambda i: (amplitudes[i], 1e-6, 0.0))
        assert primary_mode(fit, 2.0, region) == main, sustained
        assert reported_mode(fit, 2.0, region) == main, sustained


def test_a_mode_above_the_nyquist_frequency_is_folded_to_its_alias():
    """At samples dt apart, a mode at omega and at 2 pi / dt - omega are the same signal; the fit
    reports the one inside [0, pi / dt] (started at the aliased frequency, it would otherwise
    report a fast mode that the samples cannot see)."""
    import math

    import numpy as np

    from fpse_lab.analysis.decay import Structure, fit_structure

    dt = 1 / 72.0
    t = np.arange(500) * dt
    wd, sigma = 2 * math.pi * 1.5, 3.1
    y = 3e-3 * np.exp(-sigma * t) * np.cos(wd * t) + 2e-3 * np.exp(-2 * t) * np.cos(5.0 * t)
    y += 1e-6 * np.random.default_rng(1).standard_normal(t.size)
    alias = 2 * math.pi / dt - 5.0
    fit = fit_structure(t, y, [sigma, wd, 2.0, alias], Structure(0, 2, False))
    omegas = sorted(fit.theta[1:4:2])
    assert all(0 <= w <= math.pi / dt for w in omegas)
    assert omegas[0] == pytest.approx(5.0, rel=0.02) and omegas[1] == pytest.approx(wd, rel=1e-3)


def test_a_heavily_damped_release_is_not_taken_back_into_the_hold():
    """Trial 89 of the accuracy grid's cell zeta 0.5, 5.6 Hz, 40 dB, white noise (a 0.21 s hold,
    then the decay; no pluck event): its release was put 70 ms early, in the hold, and the
    decay fitted as zeta 0.32 at 3.2 Hz. Found from the signal alone, the release is now within
    a few samples and the decay the true one."""
    from accuracy_bench import trial

    cell = dict(zeta=0.5, fn=5.6, snr=40, noise="white", drift=0.0, lc=0.0)
    bench, rec = trial(cell, 89)
    row = bench.run_fpse(rec, with_event=False)
    assert abs(row["discarded"]) <= 8, row
    assert abs(row["zeta"] - 0.5) < 5 * row["zeta_se"] and abs(row["fn"] - 5.6) < 5 * row["fn_se"], row


def test_a_weak_cycle_that_just_entered_the_model_is_reported_with_the_p_value_that_let_it_in():
    """A pure decay (the grid's zeta 0.005, 1.59 Hz, 20 dB, drift cell, trial 48) where a cycle
    passed its score test (it enters the model at p < 1e-2) but is too weak to call a limit
    cycle: the warning said "p = nan" (it looked only at Wald and likelihood-ratio tests). (The
    trial this test had, 74 of the 40 dB cell, now has no cycle: the selection goes on when the
    check on the record from the release changes the model.)"""
    from accuracy_bench import trial

    cell = dict(zeta=0.005, fn=1.59, snr=20, noise="white", drift=0.05, lc=0.0)
    bench, rec = trial(cell, 48)
    ch = bench.ArrayChannel("x", "mm", bench.FS, rec["x"])
    d = bench.identify_record({"x": ch}, [])["channels"]["x"]["decay"]
    assert d["limit_cycle"] is not None and d["limit_cycle"]["significant"] is False
    cycle = [t for t in d["tests"] if t["component"] == "limit cycle"]
    held = [t for t in cycle if t["test"] in ("wald", "likelihood_ratio")] or [t for t in cycle if t["passed"]]
    warning = next(w for w in d["warnings"] if "too weak to call a limit cycle" in w)
    assert math.isfinite(held[-1]["p_value"]) and f"(p = {held[-1]['p_value']:.2g})" in warning, warning


def test_noise_alone_is_no_decay_and_a_heavy_decay_at_20_db_is():
    """White noise is fitted with some mode (least squares' best over the record) and some
    half-power width; neither is a decay. Least squares' mode must have an amplitude above the
    noise (its Wald statistic against the threshold of a search over the peak region), and a
    biased method answers only where least squares or the pencil found a mode: else nothing is
    identified (before: zeta 0.001-0.095 at 14-60 Hz, from noise, with errors far below the
    difference). The same record with a zeta-0.5 decay of 20 dB (above the noise for less than
    a period) is identified, within its errors."""
    import math

    import numpy as np

    from fpse_lab.analysis.methods import analyze_decay
    from fpse_lab.analysis.modal import NotIdentifiable

    t = np.arange(1800) / 1000.0
    s, wd = 0.5 * 2 * math.pi * 5.6, 2 * math.pi * 5.6 * math.sqrt(0.75)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        noise = 1.0 + 0.07 * rng.standard_normal(t.size)
        with pytest.raises(NotIdentifiable, match="above the noise"):
            analyze_decay(noise, 1000.0, noise=0.07, frequency_hz=4.85)
        a = analyze_decay(noise + np.exp(-s * t) * np.cos(wd * t - rng.uniform(-3, 3)), 1000.0, noise=0.07,
                          frequency_hz=4.85)
        assert abs(a.chosen.zeta - 0.5) < 4 * a.chosen.zeta_stderr
