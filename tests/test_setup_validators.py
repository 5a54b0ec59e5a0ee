"""Each cross-field check of a setup alone, on both sides of its edge; the temperature grammar of
sweep profiles parsed from text; errors of a setup file name the file, the key and the value
(issue 11). Starts from configs/config2.yaml and changes one thing at a time."""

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
