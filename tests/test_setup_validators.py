"""Each cross-field check of a setup alone, on both sides of its edge; the temperature grammar of
sweep profiles parsed from text; errors of a setup file name the file, the key and the value
(issue 11). Starts from configs/config2.yaml and changes one thing at a time."""

import math
import re
from pathlib import Path

import pytest

from fpse_lab.errors import UserError
from fpse_lab.setupfile import load_setup, parse_setup, parse_temperatures

TEXT = (Path(__file__).parents[1] / "configs" / "config2.yaml").read_text()
LIMITS = "limits: {min_c: 0.0, max_c: 350.0, current_limit_a: 8.0}"


def edit(*changes: tuple[str, str], text: str = TEXT) -> str:
    for old, new in changes:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def refused(text: str, key: str, source: str = "s.yaml") -> str:
    """The one-line error naming ``source`` and the key; returns it."""
    with pytest.raises(UserError) as info:
        parse_setup(text, source)
    message = str(info.value)
    assert "\n" not in message and message.startswith(source) and key in message, message
    return message


def with_profile(*steps: str, text: str = TEXT) -> str:
    return text + "\nprofile:\n" + "".join(f"  - {step}\n" for step in steps)


def at(text: str, needle: str) -> str:
    """``line:column`` (from 1) where ``needle`` first stands in ``text``: where an error must point."""
    before = text[:text.index(needle)]
    line = before.count("\n") + 1
    column = len(before) - before.rfind("\n")  # rfind is -1 on the first line
    return f"{line}:{column}"


# -- each check alone, both sides of its edge ----------------------------------------------

def test_tec_limits_must_be_ordered():
    # margin 0 and the setpoint on both limits: only the order of the limits can be wrong
    base = edit(("setpoint_margin_c: 5.0", "setpoint_margin_c: 0.0"))
    ok = edit((LIMITS, "limits: {min_c: 314.99, max_c: 315.0, current_limit_a: 8.0}"), text=base)
    assert parse_setup(ok).tec.limits.min_c == 314.99
    refused(edit((LIMITS, "limits: {min_c: 315.0, max_c: 315.0, current_limit_a: 8.0}"), text=base), "tec.limits")


def test_the_setpoint_lies_within_the_limits_and_the_margin_below_the_trip():
    assert parse_setup(edit(("setpoint_c: 315.0", "setpoint_c: 0.0"))).tec.setpoint_c == 0.0  # on min_c
    refused(edit(("setpoint_c: 315.0", "setpoint_c: -0.01")), "tec")
    assert parse_setup(edit(("setpoint_c: 315.0", "setpoint_c: 345.0"))).tec.setpoint_c == 345.0  # max_c - margin
    refused(edit(("setpoint_c: 315.0", "setpoint_c: 345.01")), "tec")
    no_margin = edit(("setpoint_margin_c: 5.0", "setpoint_margin_c: 0.0"), ("setpoint_c: 315.0", "setpoint_c: 350.0"))
    assert parse_setup(no_margin).tec.setpoint_c == 350.0  # on max_c itself when there is no margin


def test_the_cooler_annulus_has_its_inner_diameter_below_the_outer():
    # outer 0.152 m; an annulus narrower than 0.1 mm (MIN_LENGTH_M) is no annulus
    assert parse_setup(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.1518"))).engine.cooler.inner_diameter_m
    refused(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.15191")), "engine.cooler")
    refused(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.152")), "engine.cooler")
    wider = refused(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.2")), "engine.cooler")
    assert "inner_diameter_m (0.2) must be less than outer_diameter_m (0.152)" in wider  # said, not a negative width
    assert "must be less than" in refused(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.152")), "engine.cooler")


def engine_lengths(model=None, path=("engine",)):
    """Every length of the engine section: its fields in m (``*_m``), as (path, the model that holds it)."""
    from fpse_lab.setupfile import Engine
    model = model or Engine
    for name, field in model.model_fields.items():
        sub = field.annotation
        if isinstance(sub, type) and hasattr(sub, "model_fields"):
            yield from engine_lengths(sub, path + (name,))
        elif name.endswith("_m") and not name.endswith("_per_m"):
            yield path + (name,)


def test_every_length_of_the_engine_is_at_least_a_tenth_of_a_millimetre():
    """docs/robustness.md: lengths (magnets, diameters, cooler) are 0.1 mm .. 1 m; a rod is 0 (none) or a length."""
    import yaml
    lengths = list(engine_lengths())
    assert ("engine", "cooler", "inner_diameter_m") in lengths and ("engine", "rod", "diameter_m") in lengths
    assert len(lengths) >= 10
    for path in lengths:
        data = yaml.safe_load(TEXT)
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = 5e-5  # 0.05 mm
        message = refused(yaml.safe_dump(data), ".".join(path))
        assert "0.0001" in message and "5e-05" in message, message  # the bound and the value, like every length's
    rod = "  rod: {diameter_m: %s}\n  effective:"
    assert parse_setup(edit(("  effective:", rod % "0.0"))).engine.rod.diameter_m == 0.0  # no rod
    assert parse_setup(edit(("  effective:", rod % "1.0e-4"))).engine.rod.diameter_m == 1e-4  # the shortest length
    refused(edit(("  effective:", rod % "-1.0e-4")), "engine.rod.diameter_m")
    assert parse_setup(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 1.0e-4"))).engine.cooler.inner_diameter_m == 1e-4


def test_profile_temperatures_lie_within_the_limits_edges_included():
    # tec.limits [0, 350] C with setpoint_margin_c 5 C below the trip: setpoints in [0, 345] C
    assert parse_setup(with_profile("{step: ramp, to_c: 345.0, rate_c_per_min: 10}")).profile[0].to_c == 345.0
    assert parse_setup(with_profile("{step: ramp, to_c: 0.0, rate_c_per_min: 10}")).profile[0].to_c == 0.0
    for outside in (345.01, -0.01):
        refused(with_profile(f"{{step: ramp, to_c: {outside}, rate_c_per_min: 10}}"), "profile")
    sweep = parse_setup(with_profile("{step: sweep, temperatures_c: '0:345:4'}")).profile[0]
    assert sweep.temperatures_c == [0.0, 115.0, 230.0, 345.0]
    refused(with_profile("{step: sweep, temperatures_c: '100:345.5:2'}"), "profile")
    refused(with_profile("{step: sweep, temperatures_c: [100, -1]}"), "profile")


def test_ramps_run_at_most_three_quarters_of_the_runaway_limit():
    # tec.max_rise_c_per_min: 60, so ramps and sweeps may rise at 45 C/min and no faster
    assert parse_setup(with_profile("{step: ramp, to_c: 200, rate_c_per_min: 45}")).profile[0].rate_c_per_min == 45
    refused(with_profile("{step: ramp, to_c: 200, rate_c_per_min: 45.01}"), "profile")
    assert parse_setup(with_profile("{step: sweep, temperatures_c: [100, 200], rate_c_per_min: 45}")).profile
    refused(with_profile("{step: sweep, temperatures_c: [100, 200], rate_c_per_min: 46}"), "profile")
    unchecked = edit(("max_rise_c_per_min: 60.0", "max_rise_c_per_min: null"))
    assert parse_setup(with_profile("{step: ramp, to_c: 200, rate_c_per_min: 1000}", text=unchecked)).profile


def test_a_calibration_is_a_table_or_a_file_with_as_many_volts_as_gaps():
    refused(edit(("    side: far\n", "    side: far\n    file: sheet.csv\n")), "sensor.calibration")  # both
    assert "gap_m has 24 points but volts has 25" in refused(edit(("0.014, 0.016]", "0.014]")), "sensor.calibration")
    start = TEXT.index("    gap_m:")
    table = TEXT[start:TEXT.index("\n\ntec:")]
    neither = TEXT.replace(table, "")
    refused(neither, "sensor.calibration")
    four = "    gap_m: [0.003, 0.005, 0.007, 0.009]\n    volts: [3.7, 2.0, 1.2, 0.8]"  # the standoff 6 mm inside
    assert len(parse_setup(TEXT.replace(table, four)).sensor.calibration.gap_m) == 4
    refused(TEXT.replace(table, "    gap_m: [0.005, 0.007, 0.009]\n    volts: [2.0, 1.2, 0.8]"), "sensor.calibration")


def test_positive_fields_refuse_zero_and_non_negative_ones_refuse_less():
    refused(edit(("    mass_kg: 0.001            # m_p", "    mass_kg: 0.0")), "engine.piston.mass_kg")
    refused(edit(("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: -0.01")), "engine.piston.added_mass_kg")
    assert parse_setup(edit(("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.0"))).engine.piston.added_mass_kg == 0


def test_the_simulated_hot_end_starts_at_most_at_max_c():
    """``sim.thermal.initial_c``, the simulated hot end's start, may be the trip max_c itself (350 C), not above it."""
    assert parse_setup(edit(("ambient_c: 25.0,", "ambient_c: 25.0, initial_c: 350.0,"))).sim.thermal.initial_c == 350.0
    text = edit(("ambient_c: 25.0,", "ambient_c: 25.0, initial_c: 350.01,"))
    message = refused(text, "sim.thermal.initial_c")
    assert message == f"s.yaml:{at(text, '350.01')}: sim.thermal.initial_c: 350.01 C is above tec.limits.max_c 350 C"


def test_a_run_records_at_least_one_sample():
    """At 1000 Hz 1 ms is one sample and 0.9 ms none; with a profile the run lasts until the profile ends."""
    assert parse_setup(edit(("duration_s: 20.0", "duration_s: 0.001"))).duration_s == 0.001
    short = edit(("duration_s: 20.0", "duration_s: 0.0009"))
    assert refused(short, "duration_s") == (
        f"s.yaml:{at(short, '0.0009')}: duration_s: a run of 0.0009 s at 1000 Hz records no sample")
    assert parse_setup(with_profile("{step: wait, seconds: 1}", text=short)).profile[0].seconds == 1


def test_an_adc_range_runs_from_its_low_end_up_to_its_high_end():
    """An empty ADC range is refused as such, as is a reversed one (not as one that misses the probe's output)."""
    for low, high in ((5, 5), (5, -5)):  # an empty range, a reversed one
        text = edit(("adc_range_v: [-10.0, 10.0]", f"adc_range_v: [{low}, {high}]"))
        assert refused(text, "sim.adc_range_v").endswith(
            f"sim.adc_range_v: the low end {low} V must be below the high end {high} V")


def test_a_pluck_may_take_the_target_to_either_end_of_the_chart_and_no_further():
    """The far side runs 2 .. 16 mm; from the 6 mm standoff (gap = standoff - direction * amplitude) +4 mm and
    -10 mm reach its ends."""
    pluck = "- {time_s: 1.0, amplitude_m: 0.002}"
    for amplitude in (0.004, -0.01):
        setup = parse_setup(edit((pluck, f"- {{time_s: 1.0, amplitude_m: {amplitude}}}")))
        assert setup.sim.plucks[0].amplitude_m == amplitude
    text = edit((pluck, "- {time_s: 1.0, amplitude_m: -0.0101}"))
    assert refused(text, "sim.plucks.0.amplitude_m") == (
        f"s.yaml:{at(text, '-0.0101')}: sim.plucks.0.amplitude_m: a pluck of -0.0101 m takes the target to a gap of "
        f"0.0161 m, off the far side of the probe's calibration (0.002 .. 0.016 m)")
    # a probe below the piston (direction -1) sees the same pluck move the other way: +10 mm reaches 16 mm
    below = edit(("direction: 1 ", "direction: -1 "), (pluck, "- {time_s: 1.0, amplitude_m: 0.01}"))
    assert parse_setup(below).sim.plucks[0].amplitude_m == 0.01
    refused(edit(("direction: 1 ", "direction: -1 "), (pluck, "- {time_s: 1.0, amplitude_m: -0.0041}")), "sim.plucks.0")


def test_every_kind_of_profile_step_is_checked_for_what_it_does():
    """Soak and wait steps have nothing to check; a pluck step, like a sweep's plucks, stays on the chart."""
    steps = ("{step: ramp, to_c: 200, rate_c_per_min: 10}", "{step: soak}", "{step: pluck, amplitude_m: -0.01}",
             "{step: wait, seconds: 5}", "{step: sweep, temperatures_c: [100, 200], amplitude_m: 0.004}")
    assert [s.step for s in parse_setup(with_profile(*steps)).profile] == ["ramp", "soak", "pluck", "wait", "sweep"]
    off = "off the far side of the probe's calibration (0.002 .. 0.016 m)"
    text = with_profile("{step: soak}", "{step: pluck, amplitude_m: 0.0041}")
    assert refused(text, "profile.1.amplitude_m") == (
        f"s.yaml:{at(text, '0.0041')}: profile.1.amplitude_m: a pluck of 0.0041 m takes the target to a gap of "
        f"0.0019 m, {off}")
    text = with_profile("{step: wait, seconds: 5}", "{step: sweep, temperatures_c: [100, 200], amplitude_m: -0.0101}")
    assert refused(text, "profile.1.amplitude_m").endswith(
        f"profile.1.amplitude_m: a pluck of -0.0101 m takes the target to a gap of 0.0161 m, {off}")


def test_a_profile_temperature_or_rate_out_of_bounds_is_named_with_the_bounds():
    """Setpoints in [0, 345] C (max_c 350 less the 5 C margin); ramps at most 0.75 x 60 = 45 C/min."""
    bounds = "is outside [0, 345] C (tec.limits, and setpoint_margin_c = 5 C below the trip max_c)"
    text = with_profile("{step: soak}", "{step: ramp, to_c: 345.5, rate_c_per_min: 10}")
    assert refused(text, "profile.1.to_c") == f"s.yaml:{at(text, '345.5')}: profile.1.to_c: 345.5 C {bounds}"
    text = with_profile("{step: sweep, temperatures_c: [100, -1, 400]}")  # the first one outside is named
    assert refused(text, "profile.0.temperatures_c") == (
        f"s.yaml:{at(text, '[100')}: profile.0.temperatures_c: -1 C {bounds}")
    text = with_profile("{step: sweep, temperatures_c: [100, 200], rate_c_per_min: 45.5}")
    assert refused(text, "profile.0.rate_c_per_min") == (
        f"s.yaml:{at(text, '45.5')}: profile.0.rate_c_per_min: rate_c_per_min 45.5 is above 0.75 x "
        f"tec.max_rise_c_per_min = 45 C/min (the controller's overshoot would trip the runaway guard)")


# -- the TEC's temperature sensor ----------------------------------------------------------

THERMISTOR = "thermistor: {model: rtd, r0_ohm: 100.0, a: 3.9083e-3, b: -5.775e-7, c: -4.183e-12}"
COLD_LIMITS = "limits: {min_c: -50.0, max_c: 350.0, current_limit_a: 8.0}"  # below 0 C for the RTD's c term


def thermistor(model: str):
    """The setup's sensor model, with ``model`` as the thermistor over limits of -50 .. 350 C."""
    return parse_setup(edit((THERMISTOR, f"thermistor: {model}"), (LIMITS, COLD_LIMITS))).tec.thermistor.sensor()


def test_a_beta_thermistor_reads_as_its_equation():
    """R = r0 exp(beta (1/T - 1/T0)): 10 kohm at 50 C (not the usual 25 C), beta 3950 K."""
    sensor = thermistor("{model: beta, r0_ohm: 10000.0, t0_c: 50.0, beta_k: 3950.0}")
    assert sensor.resistance_ohm(50.0) == pytest.approx(10000.0)
    assert sensor.resistance_ohm(200.0) == pytest.approx(10000.0 * math.exp(3950.0 * (1 / 473.15 - 1 / 323.15)))
    assert sensor.temperature_c(1000.0) == pytest.approx(1 / (1 / 323.15 + math.log(0.1) / 3950.0) - 273.15)


def test_a_steinhart_hart_thermistor_reads_as_its_equation():
    """1/T = a + b ln R + c (ln R)^3: ATC Semitec 104GT-2's coefficients."""
    a, b, c = 8.0965e-4, 2.11636e-4, 7.0742e-8
    sensor = thermistor(f"{{model: steinhart_hart, a: {a}, b: {b}, c: {c}}}")
    for r in (100.0, 1000.0, 1e5):
        assert sensor.temperature_c(r) == pytest.approx(1 / (a + b * math.log(r) + c * math.log(r) ** 3) - 273.15)


def test_an_rtd_reads_as_callendar_van_dusen_with_its_own_coefficients():
    """A Pt1000 with coefficients of its own: R = R0 (1 + a t + b t^2 [+ c (t - 100) t^3 below 0 C])."""
    r0, a, b, c = 1000.0, 3.9e-3, -6.0e-7, -5.0e-12
    sensor = thermistor(f"{{model: rtd, r0_ohm: {r0}, a: {a}, b: {b}, c: {c}}}")
    assert sensor.resistance_ohm(0.0) == pytest.approx(r0)
    assert sensor.resistance_ohm(300.0) == pytest.approx(r0 * (1 + a * 300 + b * 300**2))
    assert sensor.resistance_ohm(-50.0) == pytest.approx(r0 * (1 - a * 50 + b * 50**2 + c * (-150) * (-50) ** 3))


# -- the probe's calibration ---------------------------------------------------------------

def test_peak_v_rescales_the_sheet_to_the_peak_measured_in_situ():
    """The sheet peaks at 5 V at 2 mm; a probe reading 2.5 V there reads every gap at half the sheet's volts."""
    chart = parse_setup(edit(("    side: far\n", "    side: far\n    peak_v: 2.5\n"))).sensor.calibration.chart()
    assert chart.peak_v == 2.5 and chart.peak_gap_m == 0.002
    assert chart.volts_range == pytest.approx((0.1562 / 2, 2.5))
    assert parse_setup(TEXT).sensor.calibration.chart().volts_range == (0.1562, 5.0)


def test_a_chart_the_probe_driver_refuses_is_refused_with_its_reason():
    """The probe driver's own words (here: two points at one gap) name what is wrong with the chart."""
    text = edit(("gap_m: [0.0005, 0.001, 0.0015,", "gap_m: [0.0005, 0.0015, 0.0015,"))
    assert refused(text, "sensor.calibration").endswith(
        "sensor.calibration: gap_m must increase strictly: gap_m[2] = 0.0015 m follows gap_m[1] = 0.0015 m")


# -- the sweep grammar ---------------------------------------------------------------------

@pytest.mark.parametrize("text, values", [
    ("100:315:6", [100.0, 143.0, 186.0, 229.0, 272.0, 315.0]),
    ("100:315:2", [100.0, 315.0]),
    ("315:100:3", [315.0, 207.5, 100.0]),
    ("100:100:1", [100.0]),
    ("0:1:4", [0.0, 0.333333, 0.666667, 1.0]),  # to a millionth of a degree
    (" 315 ", [315.0]),
    ("100, 200,250", [100.0, 200.0, 250.0]),
])
def test_temperatures_parse_from_text(text, values):
    assert parse_temperatures(text) == values


@pytest.mark.parametrize("text", ["100:200:1", "100:200:0", "100:200:-2", "100:200", "1:2:3:4", "a:b:3", "100:200:2.5",
                                  "100,,200", "", "hot"])
def test_malformed_temperatures_are_refused_saying_the_grammar(text):
    with pytest.raises(ValueError) as err:
        parse_temperatures(text)
    assert str(err.value) == (f"temperatures {text.strip()!r}: expected START:STOP:COUNT (e.g. 100:315:6, COUNT >= 2 "
                              f"or START = STOP) or a list T1,T2,... in C")


@pytest.mark.parametrize("text", ["nan,100", "100:inf:3", "-inf"])
def test_temperatures_must_be_finite(text):
    with pytest.raises(ValueError) as err:
        parse_temperatures(text)
    assert str(err.value) == f"temperatures {text!r}: every temperature must be a finite number of C"


# -- errors in words -----------------------------------------------------------------------

def test_setup_errors_name_the_source_the_key_and_the_value():
    assert refused(edit(("  sample_rate_hz: 1000", "  sample_rate_hz: 1000\n  smaple_rate: 3")),
                   "sensor.smaple_rate").endswith("sensor.smaple_rate: unknown key (did you mean 'sample_rate_hz'?)")
    assert refused(TEXT.replace("  standoff_m: 0.006          # on the far side of the optical peak\n", ""),
                   "sensor.standoff_m").endswith("sensor.standoff_m: missing key")
    message = refused(edit(("mean_pressure_pa: 101500", "mean_pressure_pa: lots")), "engine.mean_pressure_pa")
    assert "'lots'" in message and "more)" not in message  # the value, quoted; one error, said once
    two = edit(("mean_pressure_pa: 101500", "mean_pressure_pa: lots"), ("gas_density_kg_m3: 1.0", "gas_density_kg_m3: -1"))
    assert refused(two, "engine").endswith(" (and 1 more)")
    assert refused(with_profile("{step: ramp, to_c: 500, rate_c_per_min: 10}"), "profile")
    with pytest.raises(UserError, match=r"^<setup>:1:8: not valid YAML"):  # no file named: the text is the source
        parse_setup("name: [")


def test_a_check_that_says_what_is_wrong_is_quoted_as_it_says_it():
    """A validator's own sentence, without pydantic's "Value error, " in front of it."""
    both = refused(edit(("    side: far\n", "    side: far\n    file: sheet.csv\n")), "sensor.calibration")
    assert both.endswith(": sensor.calibration: give either file or gap_m/volts, not both")
    text = edit(("name: config2", "name: ../x"))
    assert refused(text, "name") == (
        f"s.yaml:{at(text, '../x')}: name: a setup name is a name, not a path: letters, digits, '.', '_' and '-', "
        f"starting with a letter or digit (it names the run files data/<name>-<time>.h5), got '../x'")


@pytest.mark.parametrize("old, new, key, said", [  # a renamed key is also missing under its own name: "(and 1 more)"
    ("    head_loss: 0.05", "    head_los: 0.05", "head_los",
     "engine.cooler.head_los: unknown key (did you mean 'head_loss'?) (and 1 more)"),
    ("- {time_s: 1.0, amplitude_m: 0.002}", "- {tme_s: 1.0, amplitude_m: 0.002}", "tme_s",
     "sim.plucks.0.tme_s: unknown key (did you mean 'time_s'?) (and 1 more)"),
    ("sensor:\n", "sensr:\n", "sensr", "sensr: unknown key (did you mean 'sensor'?) (and 1 more)"),
    ("fit:\n", "zzzz: 1\nfit:\n", "zzzz", "zzzz: unknown key"),  # nothing like it: no suggestion
    ("r0_ohm: 100.0,", "r0: 100.0,", "r0:", "tec.thermistor.r0: unknown key"),  # in one of the thermistor models
])
def test_an_unknown_key_is_pointed_at_itself_with_the_nearest_known_key(old, new, key, said):
    """An unknown key is located at the key, at any depth, in a list or a union, with the closest key if any."""
    text = edit((old, new))
    assert refused(text, said) == f"s.yaml:{at(text, key)}: {said}"


def test_a_missing_section_points_at_the_top_of_the_file():
    """A missing key points at its section: for a top-level one, the file's first key."""
    text = TEXT.replace(TEXT[TEXT.index("\nsensor:\n"):TEXT.index("\ntec:\n")], "")
    assert refused(text, "sensor") == f"s.yaml:{at(text, 'name: config2')}: sensor: missing key"


def test_inside_a_thermistor_or_a_profile_step_the_keys_are_the_files():
    """pydantic puts the union member ('rtd', 'ramp') in its error locations; the file has no such key."""
    text = edit(("r0_ohm: 100.0,", "r0_ohm: -1,"))
    assert refused(text, "tec.thermistor.r0_ohm") == (
        f"s.yaml:{at(text, '-1,')}: tec.thermistor.r0_ohm: Input should be greater than 0, got -1")
    text = with_profile("{step: soak}", "{step: ramp, to_c: 200, rate_c_per_min: -1}")
    assert refused(text, "profile.1.rate_c_per_min").startswith(
        f"s.yaml:{at(text, '-1}')}: profile.1.rate_c_per_min: Input should be greater than 0, got -1")
    text = with_profile("{step: ramp, to_c: 200, rat_c_per_min: 1}")
    assert refused(text, "profile.0.rat_c_per_min").startswith(
        f"s.yaml:{at(text, 'rat_c')}: profile.0.rat_c_per_min: unknown key")


def test_a_bad_default_is_named_by_its_keys_and_located_at_the_section_that_leaves_it_out():
    """Without sim.plucks the default pluck (2 mm) is checked: from a 3.5 mm standoff it leaves the chart (2 mm)."""
    plucks = "  plucks:\n    - {time_s: 1.0, amplitude_m: 0.002}\n    - {time_s: 11.0, amplitude_m: 0.002}\n"
    text = edit((plucks, ""), ("standoff_m: 0.006", "standoff_m: 0.0035"))
    assert refused(text, "sim.plucks.0.amplitude_m").startswith(
        f"s.yaml:{at(text, 'seed: 2')}: sim.plucks.0.amplitude_m: a pluck of 0.002 m takes the target to a gap of "
        f"0.0015 m")


def test_text_that_is_no_setup_says_where_and_what():
    message = refused("name: x\nengine:\n  mass: 1\n    bad: 2\n", "not valid YAML")
    assert re.search(r"line 4, column 8|:4:8:", message) and "mapping values are not allowed here" in message
    assert refused("- a\n- b\n", "a setup must be a mapping of keys, got list")
    with pytest.raises(UserError) as info:  # an error the YAML reader raises without a position
        parse_setup("name: bell\x07\n", "s.yaml")
    control = str(info.value)
    assert control.startswith("s.yaml: not valid YAML: unacceptable character #x0007") and "None" not in control


def test_a_control_character_in_a_setup_is_a_one_line_error():
    refused("name: bell\x07\n", "not valid YAML")


def test_load_setup_reads_the_file_verbatim_and_says_what_is_wrong_with_it(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text(TEXT, encoding="utf-8")
    setup, text = load_setup(path)
    assert text == TEXT and setup.name == "config2"
    bad = tmp_path / "bad.yaml"
    bad.write_text(edit(("inner_diameter_m: 0.139", "inner_diameter_m: 0.2")))
    with pytest.raises(UserError, match=rf"^{re.escape(str(bad))}\S*: engine.cooler"):
        load_setup(bad)
    with pytest.raises(UserError, match=rf"^{re.escape(str(tmp_path / 'none.yaml'))}: setup file not found"):
        load_setup(tmp_path / "none.yaml")
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(TEXT.replace("config2", "café").encode("latin-1"))
    with pytest.raises(UserError, match=rf"^{re.escape(str(latin))}: "):
        load_setup(latin)
