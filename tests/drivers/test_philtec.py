"""Philtec calibration (PCHIP both ways, NaN outside, validation) and the probe reader."""

import numpy as np
import pytest

from drivers.daq.sim import SimAnalogInput
from drivers.errors import ConfigError, DriverError
from drivers.probe import PhiltecCalibration, PhiltecProbe, probe_signal

# a small far-side-only chart, 4 points, falling
FAR_GAP = np.array([0.5, 1.0, 1.5, 2.0]) * 1e-3
FAR_V = np.array([4.0, 3.0, 2.0, 1.0])


@pytest.mark.parametrize("side", ["near", "far"])
def test_round_trip_gap_volts_gap(side):
    cal = PhiltecCalibration.default_d_series(side)
    lo, hi = cal.gap_range_m
    # stay 5 um off the peak, where the slope (and so the inverse) vanishes
    lo, hi = (lo, hi - 5e-6) if side == "near" else (lo + 5e-6, hi)
    gap = np.linspace(lo, hi, 20_001)
    np.testing.assert_allclose(cal.gap_from_volts(cal.volts_from_gap(gap)), gap, rtol=0, atol=1e-12)


def test_curve_passes_through_every_chart_point():
    cal = PhiltecCalibration.default_d_series("far")
    np.testing.assert_allclose(cal.volts_from_gap(cal.gap_m), cal.volts, rtol=0, atol=1e-15)
    far = slice(int(np.argmax(cal.volts)), None)
    np.testing.assert_allclose(cal.gap_from_volts(cal.volts[far]), cal.gap_m[far], atol=1e-15)


def test_linear_chart_inverts_to_the_line():
    # PCHIP reproduces collinear data exactly, so the inverse is the analytic line
    cal = PhiltecCalibration(FAR_GAP, FAR_V, "far")
    v = np.linspace(1.0, 4.0, 301)
    np.testing.assert_allclose(cal.gap_from_volts(v), (0.5 + (4.0 - v) / 2.0) * 1e-3, atol=1e-15)


def test_nan_outside_calibrated_range_never_extrapolated():
    cal = PhiltecCalibration.default_d_series("far")
    assert np.isnan(cal.gap_from_volts(cal.peak_v + 0.01))  # above the optical peak
    assert np.isnan(cal.gap_from_volts(cal.volts[-1] - 0.01))  # beyond the far end
    assert np.isnan(cal.gap_from_volts(np.nan))
    assert np.isnan(cal.volts_from_gap(2.5e-3)) and np.isnan(cal.volts_from_gap(-1e-6))
    near = PhiltecCalibration.default_d_series("near")
    assert np.isnan(near.gap_from_volts(-0.001))
    out = cal.gap_from_volts(np.array([[2.0, 9.0], [3.0, 0.1]]))
    assert out.shape == (2, 2)
    np.testing.assert_array_equal(np.isnan(out), [[False, True], [False, True]])
    assert isinstance(cal.gap_from_volts(3.0), float)


def test_default_curve_matches_d12_data_sheet_figures():
    cal = PhiltecCalibration.default_d_series("far")
    slope = np.gradient(cal.volts, cal.gap_m) * 1e-6  # V/um
    assert cal.peak_v == pytest.approx(5.0, abs=1e-6)
    assert cal.peak_gap_m == pytest.approx(0.23e-3)
    assert slope.max() == pytest.approx(0.040, rel=0.05)  # 40 mV/um near side
    assert -slope.min() == pytest.approx(0.005, rel=0.05)  # 5 mV/um far side
    assert cal.gap_m[-1] == pytest.approx(2.0e-3)


@pytest.mark.parametrize(
    "gap, volts, side, message",
    [
        (FAR_GAP[:3], FAR_V[:3], "far", "at least 4 points, got 3"),
        (FAR_GAP, [4.0, 3.0, 3.2, 1.0], "far", r"volts\[2\] = 3.2 V"),
        ([0.5e-3, 1.0e-3, 0.9e-3, 2.0e-3], FAR_V, "far", r"gap_m\[2\] = 0.0009"),
        (FAR_GAP, FAR_V, "middle", "'middle'"),
        (FAR_GAP, [4.0, np.nan, 2.0, 1.0], "far", r"volts\[1\] = nan"),
        (FAR_GAP, FAR_V, "near", "near side .* only 1 calibration points"),
        (FAR_GAP, FAR_V[:3], "far", "equal length"),
    ],
)
def test_validation_names_the_bad_value(gap, volts, side, message):
    with pytest.raises(ConfigError, match=message):
        PhiltecCalibration(gap, volts, side)


@pytest.mark.parametrize("direction", [+1, -1])
def test_probe_recovers_simulated_target_motion(direction):
    cal = PhiltecCalibration.default_d_series("far")
    standoff = 0.8e-3

    def motion(t):
        return 100e-6 * np.sin(2 * np.pi * 12.0 * t)

    ai = SimAnalogInput(probe_signal(motion, cal, standoff, direction), 5000.0, bits=16)
    probe = PhiltecProbe(ai, cal, standoff, direction)
    probe.start()
    volts, x = probe.read(2000)
    t = np.arange(2000) / 5000.0
    # 16 bits over 20 V: LSB 0.3 mV; far-side slope >= 2.6 mV/um here -> < 0.06 um per LSB
    np.testing.assert_allclose(x, motion(t), atol=0.1e-6)
    assert volts.shape == x.shape == (2000,)
    assert probe.sample_rate_hz == 5000.0 and probe.channel == "sim/ai0"
    # moving towards the tip shrinks the gap: on the far side that raises the voltage
    toward = np.argmax(motion(t) * direction)
    assert volts[toward] > cal.volts_from_gap(standoff)
    probe.close()


def test_probe_and_signal_argument_errors():
    cal = PhiltecCalibration.default_d_series("far")
    ai = SimAnalogInput(lambda t: np.zeros_like(t), 100.0)
    with pytest.raises(ConfigError, match="standoff_m = 0.0001 m is outside the far side"):
        PhiltecProbe(ai, cal, 0.1e-3)
    with pytest.raises(ConfigError, match="direction"):
        PhiltecProbe(ai, cal, 1e-3, direction=2)
    signal = probe_signal(lambda t: np.full_like(t, 1.5e-3), cal, 1e-3)  # gap -0.5 mm
    with pytest.raises(DriverError, match="left the probe calibration"):
        signal(np.array([0.0, 0.1]))


def test_standoff_at_the_optical_peak_is_refused():
    cal = PhiltecCalibration.default_d_series("far")
    ai = SimAnalogInput(lambda t: np.zeros_like(t), 100.0)
    with pytest.raises(ConfigError, match=r"too close to the optical peak .* slope there is .* under 0.1 of"):
        PhiltecProbe(ai, cal, cal.peak_gap_m + 2e-6)
    probe = PhiltecProbe(ai, cal, 0.8e-3)
    assert probe.slope_v_per_m == pytest.approx(abs(float(cal.slope_v_per_m(0.8e-3))))
    # the slope is the PCHIP's derivative: compare with a central difference of the curve itself
    h = 1e-7
    assert float(cal.slope_v_per_m(0.8e-3)) == pytest.approx(
        (cal.volts_from_gap(0.8e-3 + h) - cal.volts_from_gap(0.8e-3 - h)) / (2 * h), rel=1e-6)


def test_samples_off_the_chart_and_on_the_rails_are_counted():
    cal = PhiltecCalibration.default_d_series("far")
    volts = np.array([3.0, 5.5, 0.0, 3.0, 9.9997, 12.0, -11.0, 2.0])  # 5.5 V: above the 5 V peak, off the chart
    ai = SimAnalogInput(lambda t: volts[: t.size], 100.0, range_v=(-10.0, 10.0), bits=16)
    probe = PhiltecProbe(ai, cal, 0.8e-3)
    probe.start()
    _, x = probe.read(8)
    # off the far side's 0.19 .. 5 V: 5.5, 0.0, 9.9997 and the two clipped samples
    assert probe.out_of_range_count == int(np.isnan(x).sum()) == 5
    assert probe.rail_count == 3  # 9.9997 V (top code), 12 V and -11 V clipped
    assert probe.samples_read == 8


def test_peak_normalisation_rescales_the_sheet():
    cal = PhiltecCalibration.default_d_series("far", peak_v=5.0)
    measured = cal.rescaled(4.2)
    assert measured.peak_v == pytest.approx(4.2) and measured.peak_gap_m == cal.peak_gap_m
    np.testing.assert_allclose(measured.volts, cal.volts * 4.2 / 5.0)
    # the same gap reads 0.84 of the voltage; converted back through the rescaled sheet, it is the same gap
    assert measured.gap_from_volts(0.84 * cal.volts_from_gap(1.0e-3)) == pytest.approx(1.0e-3, abs=1e-12)
    with pytest.raises(ConfigError, match="peak_v"):
        cal.rescaled(0.0)


def test_calibration_sheet_from_csv(tmp_path):
    good = tmp_path / "sheet.csv"
    good.write_text("# Philtec D12, serial 1234\nvolts,gap_um,note\n4.0,500,a\n3.0,1000,\n2.0,1500,\n1.0,2000,\n")
    cal = PhiltecCalibration.from_csv(good, "far")
    np.testing.assert_allclose(cal.gap_m, [0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3])
    np.testing.assert_allclose(cal.volts, FAR_V)
    cases = {
        "gap,volts\n1,2\n": r"row 1: the header must name a gap column",
        "gap_mm,volts\n0.5,4.0\n1.0,three\n": r"row 3: expected numbers",
        "gap_mm,volts\n0.5,4.0\n1.0,nan\n": r"row 3: .* is not finite",
        "gap_mm,volts\n0.5,4.0\n1.0,3.0\n1.5,3.5\n2.0,1.0\n": r"row 4: the far side must fall strictly: volts\[2\] = 3.5 V",
        "": "empty",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"bad{i}.csv"
        path.write_text(text)
        with pytest.raises(ConfigError, match=f"{path.name}: {message}" if message != "empty" else "empty"):
            PhiltecCalibration.from_csv(path, "far")
    with pytest.raises(ConfigError, match="missing.csv: cannot read the calibration sheet"):
        PhiltecCalibration.from_csv(tmp_path / "missing.csv", "far")
