"""Setup files: physical, bounded, and every error one line at the line of the bad value."""

import math
import os
import re
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml

from fpse_lab.cli import main
from fpse_lab.errors import UserError
from fpse_lab.setupfile import (
    MAX_HOT_END_C, MAX_SAMPLE_RATE_HZ, MAX_SETUP_BYTES, SERIAL_BITS_PER_SAMPLE, Setup, check_simulation, load_setup,
    parse_setup,
)

ROOT = Path(__file__).parents[1]
CONFIG2 = ROOT / "configs" / "config2.yaml"
TEXT = CONFIG2.read_text()


def edit(old: str, new: str, text: str = TEXT) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def refused(text: str, source: str = "s.yaml") -> str:
    with pytest.raises(UserError) as info:
        parse_setup(text, source)
    message = str(info.value)
    assert "\n" not in message and message.startswith(source)
    return message


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


# --------------------------------------------------------------------------- the schema

UNIT_OF_SUFFIX = [  # the field name's unit suffix -> the unit its description must name (longest first)
    ("_n_s_per_m3", "N s/m^3"), ("_n_s_per_m", "N s/m"), ("_n_per_m", "N/m"), ("_a_per_k_s", "A/(K s)"),
    ("_a_per_k", "A/K"), ("_j_per_k", "J/K"), ("_k_per_w", "K/W"), ("_kg_m3", "kg/m^3"), ("_m_s2", "m/s^2"),
    ("_c_per_min", "degC per minute"), ("_v_rms", "V rms"), ("_m2", "m^2"), ("_m3", "m^3"), ("_kg", "kg"),
    ("_hz", "Hz"), ("_ohm", "ohm"), ("_pa", "Pa"), ("_m", "m"), ("_s", "s"), ("_v", "V"), ("_a", "A"), ("_k", "K"),
    ("_c", "degC"), ("_t", "T"),
]
UNITS = {unit for _, unit in UNIT_OF_SUFFIX} | {"1/K", "1/degC", "1/degC^2", "1/degC^4", "baud", "bits", "dimensionless"}


def names_unit(description: str, unit: str) -> bool:
    return re.search(r"(^|[ ,(])" + re.escape(unit) + r"($|[ ,;)])", description) is not None


def schema_properties():
    schema = Setup.model_json_schema()
    for model, definition in [*schema["$defs"].items(), ("Setup", schema)]:
        for name, prop in definition["properties"].items():
            yield model, name, prop


def is_numeric(prop: dict) -> bool:
    kinds = [prop, *prop.get("anyOf", []), prop.get("items", {}), *prop.get("prefixItems", [])]
    return any(k.get("type") in ("number", "integer") for k in kinds if isinstance(k, dict))


def test_every_property_has_a_description_and_every_number_its_unit():
    props = list(schema_properties())
    assert len(props) > 100
    for model, name, prop in props:
        description = prop.get("description", "")
        assert description, f"{model}.{name} has no description"
        if not is_numeric(prop) or name in ("step", "model"):
            continue
        suffix_unit = next((unit for suffix, unit in UNIT_OF_SUFFIX if name.endswith(suffix)), None)
        if suffix_unit is not None:
            assert names_unit(description, suffix_unit), f"{model}.{name}: {description!r} does not say {suffix_unit}"
        else:
            assert any(names_unit(description, u) for u in UNITS), f"{model}.{name}: {description!r} names no unit"


def test_schema_carries_the_per_backend_sample_rate_limits():
    sensor = Setup.model_json_schema()["$defs"]["Sensor"]
    limits = {c["if"]["properties"]["backend"]["const"]: c["then"]["properties"]["sample_rate_hz"]["maximum"]
              for c in sensor["allOf"]}
    assert limits == MAX_SAMPLE_RATE_HZ
    assert "baud_rate / 20" in sensor["properties"]["sample_rate_hz"]["description"]


# --------------------------------------------------------------------------- numbers

def numeric_leaves(data, path=()):
    if isinstance(data, dict):
        for k, v in data.items():
            yield from numeric_leaves(v, path + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data[:2]):
            yield from numeric_leaves(v, path + (i,))
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield path, data


def test_no_numeric_field_takes_inf():
    base = parse_setup(TEXT).model_dump(mode="json")  # every field, defaults included
    leaves = list(numeric_leaves(base))
    assert len(leaves) > 70
    for path, _ in leaves:
        data = yaml.safe_load(TEXT)
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(key, str) else node[key]
        node[path[-1]] = math.inf
        with pytest.raises(UserError) as info:
            parse_setup(yaml.safe_dump(data), "s.yaml")
        assert ".".join(map(str, path[:2])) in str(info.value), (path, str(info.value))


@pytest.mark.parametrize("old, new, key", [
    ("mean_pressure_pa: 101500", "mean_pressure_pa: .nan", "engine.mean_pressure_pa"),
    ("mean_pressure_pa: 101500", "mean_pressure_pa: 1.0e+308", "engine.mean_pressure_pa"),
    ("    mass_kg: 0.001            # m_p", "    mass_kg: -0.001", "engine.piston.mass_kg"),
    ("cold_temperature_k: 298.0", "cold_temperature_k: 0", "engine.cold_temperature_k"),
    ("limits: {min_c: 0.0,", "limits: {min_c: -300.0,", "tec.limits.min_c"),
    ("  sample_rate_hz: 1000", "  sample_rate_hz: 0.5", "sensor.sample_rate_hz"),
])
def test_unphysical_values_are_refused(old, new, key):
    assert key in refused(edit(old, new))


def test_max_c_ceiling_is_the_hot_end_hardware():
    at = edit("max_c: 350.0", f"max_c: {MAX_HOT_END_C}")
    assert parse_setup(at).tec.limits.max_c == MAX_HOT_END_C
    message = refused(edit("max_c: 350.0", f"max_c: {MAX_HOT_END_C + 0.001}"))
    assert "tec.limits.max_c" in message and "400" in message
    assert "tec.limits.max_c" in refused(edit("max_c: 350.0", "max_c: 1000"))  # the 1000 C setpoint


def test_each_cross_field_check_alone():
    # TEC limits ordered, the setpoint inside them (edges included)
    assert "tec.limits.min_c" in refused(edit("min_c: 0.0", "min_c: 350.0"))
    assert parse_setup(edit("setpoint_c: 315.0", "setpoint_c: 345.0")).tec.setpoint_c == 345.0  # max_c - margin
    assert "tec.setpoint_c" in refused(edit("setpoint_c: 315.0", "setpoint_c: 345.5"))  # inside the trip's margin
    assert "tec.setpoint_c" in refused(edit("setpoint_c: 315.0", "setpoint_c: 350.5"))
    # the annulus
    assert "engine.cooler.inner_diameter_m" in refused(edit("inner_diameter_m: 0.139", "inner_diameter_m: 0.152"))
    # the standoff strictly inside the far side (peak at 2 mm, chart to 16 mm)
    for standoff in ("0.002", "0.016", "0.001", "0.02"):
        assert "sensor.standoff_m" in refused(edit("standoff_m: 0.006", f"standoff_m: {standoff}"))
    assert parse_setup(edit("standoff_m: 0.006", "standoff_m: 0.0159")).sensor.standoff_m == 0.0159
    # a pluck that leaves the chart: 6 mm - 4 mm = 2 mm is the edge, 4.1 mm is past it
    pluck = "- {time_s: 1.0, amplitude_m: 0.002}"
    assert parse_setup(edit(pluck, "- {time_s: 1.0, amplitude_m: 0.004}"))
    assert "sim.plucks.0.amplitude_m" in refused(edit(pluck, "- {time_s: 1.0, amplitude_m: 0.0041}"))
    # profile ramps within the limits
    assert "profile.0.to_c" in refused(TEXT + "\nprofile:\n  - {step: ramp, to_c: 351, rate_c_per_min: 5}\n")
    # a run records at least one sample
    assert "duration_s" in refused(edit("duration_s: 20.0", "duration_s: 0.0005"))


def test_adc_range_must_contain_the_probe_output():
    # the probe's far side spans 0.1562 .. 5.0 V: [-10, 0] would make the run NaN (issue 11)
    message = refused(edit("adc_range_v: [-10.0, 10.0]", "adc_range_v: [-10, 0]"))
    assert "sim.adc_range_v" in message and "0.1562" in message
    assert parse_setup(edit("adc_range_v: [-10.0, 10.0]", "adc_range_v: [0.1562, 5.0]")).sim.adc_range_v == (0.1562, 5.0)
    assert "sim.adc_range_v" in refused(edit("adc_range_v: [-10.0, 10.0]", "adc_range_v: [0.2, 5.0]"))
    assert "sim.adc_range_v" in refused(edit("adc_range_v: [-10.0, 10.0]", "adc_range_v: [5, -5]"))
    nidaq = edit("  backend: sim\n  channel: sim/ai0", "  backend: nidaqmx\n  channel: Dev1/ai0\n  range_v: [0, 4.9]")
    assert "sensor.range_v" in refused(nidaq)


def test_sample_rate_per_backend():
    rate = MAX_SAMPLE_RATE_HZ["sim"]
    assert parse_setup(edit("  sample_rate_hz: 1000", f"  sample_rate_hz: {rate:g}")).sensor.sample_rate_hz == rate
    assert "sensor.sample_rate_hz" in refused(edit("  sample_rate_hz: 1000", f"  sample_rate_hz: {rate * 1.01:g}"))
    serial = edit("  backend: sim\n  channel: sim/ai0", "  backend: serial\n  channel: /dev/ttyUSB0\n  baud_rate: 9600")
    top = 9600 / SERIAL_BITS_PER_SAMPLE
    assert parse_setup(edit("  sample_rate_hz: 1000", f"  sample_rate_hz: {top:g}", serial)).sensor.sample_rate_hz == top
    message = refused(edit("  sample_rate_hz: 1000", f"  sample_rate_hz: {top + 1:g}", serial))
    assert "sensor.sample_rate_hz" in message and "9600 baud" in message


@pytest.mark.parametrize("name", ["../../x", "/abs/path", "sub/dir", "a\x00b", "x" * 300, ".hidden", "-rf", "", "a b"])
def test_a_setup_name_is_not_a_path(name):
    message = refused(edit("name: config2", f"name: {yaml.safe_dump(name).strip().removesuffix('...').strip()}"))
    assert "name" in message and len(message) < 400


def test_names_that_are_names_pass():
    for name in ("config2", "rig-3.b_7", "A" * 64):
        assert parse_setup(edit("name: config2", f"name: {name}")).name == name


# --------------------------------------------------------------------------- messages and lines

def test_errors_give_the_line_and_column_of_the_bad_value():
    cases = [
        (edit("  sample_rate_hz: 1000", "  sample_rate_hz: fast"), "sample_rate_hz: fast", "sensor.sample_rate_hz"),
        (edit("    head_loss: 0.05", "    head_loss: -1"), "head_loss: -1", "engine.cooler.head_loss"),
        (edit("    head_loss: 0.05", "    head_loss: 0.05\n    headloss: 1"), "headloss: 1", "engine.cooler.headloss"),
        (edit("max_c: 350.0", "max_c: 1000"), "max_c: 1000", "tec.limits.max_c"),
        (edit("standoff_m: 0.006", "standoff_m: 0.02"), "standoff_m: 0.02", "sensor.standoff_m"),
        (edit("- {time_s: 11.0, amplitude_m: 0.002}", "- {time_s: 11.0, amplitude_m: 0.03}"), "time_s: 11.0",
         "sim.plucks.1.amplitude_m"),
    ]
    for text, needle, key in cases:
        message = refused(text, "bad.yaml")
        m = re.match(r"bad\.yaml:(\d+):(\d+): (\S+): ", message)
        assert m, message
        assert int(m.group(1)) == line_of(text, needle), message
        assert m.group(3) == key, message
    line, col = map(int, re.match(r"bad\.yaml:(\d+):(\d+)", refused(cases[0][0], "bad.yaml")).groups())
    assert cases[0][0].splitlines()[line - 1][col - 1:] == "fast"  # the column is the value's


def test_a_missing_key_points_at_its_section_and_a_typo_gets_a_suggestion():
    text = edit("  sample_rate_hz: 1000\n", "  sampel_rate_hz: 1000\n")
    message = refused(text, "t.yaml")
    assert "sensor.sampel_rate_hz: unknown key (did you mean 'sample_rate_hz'?)" in message
    assert message.startswith(f"t.yaml:{line_of(text, 'sampel_rate_hz')}:")


def test_error_messages_quote_only_an_excerpt():
    huge = "x" * 200_000
    message = refused(edit("  dialect: arroyo", f"  dialect: {huge}"))
    assert "tec.dialect" in message and len(message) < 300


# --------------------------------------------------------------------------- the file itself

def fast(fun, limit_s=5.0):
    """Run fun in a thread; fail (not hang the suite) if it takes longer than limit_s."""
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault("r", _catch(fun)), daemon=True)
    thread.start()
    thread.join(limit_s)
    assert not thread.is_alive(), f"still running after {limit_s} s"
    return out["r"]


def _catch(fun):
    try:
        return fun()
    except Exception as exc:  # noqa: BLE001 - returned to the test
        return exc


def laughs(levels=9):
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("text, expected", [
    (laughs(), "aliases are expanded"),
    ("name: " + "[" * 10_000 + "]" * 10_000, "nested more than"),
    ("name: " + "{a: " * 10_000 + "1" + "}" * 10_000, "nested more than"),
    ("a: &a [*a]\n", "recursive"),
    (TEXT + "\nname: again\n", "duplicate key 'name' (first at line 4)"),
    ("duration_s: " + "9" * 5000 + "\n", "not a valid setup value"),
    ("!!python/object/apply:os.system ['echo owned']\n", "not valid YAML"),
    ("", "empty file"),
])
def test_hostile_yaml_is_a_clean_error_fast_and_small(text, expected):
    tracemalloc.start()
    try:
        result = fast(lambda: parse_setup(text, "h.yaml"))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert isinstance(result, UserError) and expected in str(result), result
    assert peak < 200e6  # the billion laughs grew past 1.9 GB


def test_setup_files_are_regular_files_of_bounded_size(tmp_path, capsys):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # no writer: a blocking open would hang
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# " + b"x" * MAX_SETUP_BYTES + b"\n")
    latin = tmp_path / "latin.yaml"
    latin.write_bytes(b"name: caf\xe9\n")
    cases = [("/dev/zero", "not a regular file"), (fifo, "not a regular file"), (tmp_path, "is a folder"),
             (big, "larger than"), (latin, "not UTF-8"), (tmp_path / "none.yaml", "not found")]
    for path, expected in cases:
        result = fast(lambda: load_setup(path))
        assert isinstance(result, UserError) and expected in str(result) and str(path) in str(result), (path, result)
    code = fast(lambda: main(["record", "--setup", "/dev/zero", "--output", str(tmp_path / "r.h5")]))
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: /dev/zero: ") and len(err.splitlines()) == 1
    assert not (tmp_path / "r.h5").exists()


def test_load_setup_returns_the_verbatim_text(tmp_path):
    crlf = tmp_path / "crlf.yaml"
    crlf.write_bytes(TEXT.replace("\n", "\r\n").encode())
    setup, text = load_setup(crlf)
    assert setup.name == "config2" and text == TEXT.replace("\n", "\r\n")


# --------------------------------------------------------------------------- before a simulation

@pytest.mark.parametrize("config", ["config1", "config2", "config3"])
def test_the_lab_setups_can_be_simulated(config):
    text = (ROOT / "configs" / f"{config}.yaml").read_text()
    check_simulation(parse_setup(text), text, config)


def simulation_refused(text: str) -> str:
    setup = parse_setup(text)
    with pytest.raises(UserError) as info:
        check_simulation(setup, text, "sim.yaml")
    return str(info.value)


def test_a_runaway_piston_is_refused_naming_the_spring():
    text = edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000")
    message = simulation_refused(text)
    assert message.startswith(f"sim.yaml:{line_of(text, 'extra_stiffness_n_per_m: -1000')}:")
    assert "engine.effective.extra_stiffness_n_per_m = -1000" in message and "raise it" in message
    # the same spring a little softer than the magnet and gas: still statically stable
    assert check_simulation(parse_setup(edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -40"))) is None


def test_a_stiff_engine_is_refused_and_the_estimate_is_the_integrators():
    """The step estimate agrees with the steps DOP853 takes (within a factor 2), both sides of the budget."""
    from fpse_lab.model import engine, integrate
    from fpse_lab.setupfile import _pluck_amplitude_m, _probe_excursion_m, _simulation_failure

    for damping, stiff in ((1e3, False), (1e4, True)):  # f_l / m_p = 1e4 and 1e5 1/s
        text = edit("linear_damping_n_s_per_m: 1.49", f"linear_damping_n_s_per_m: {damping:g}")
        text = edit("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.02", text)
        setup = parse_setup(text)
        p = engine.engine_params(setup.engine, hot_temperature_k=setup.tec.setpoint_c + 273.15)
        t = np.linspace(0.0, 0.05, 51)
        steps = (len(integrate.dop853(engine.make_inline_rhs(p), t, [0, 0, 0.002, 0], engine.RTOL, engine.ATOL).steps)
                 - 1) / 0.05
        failure = _simulation_failure(setup.engine, [p.t_h], _pluck_amplitude_m(setup), _probe_excursion_m(setup))
        if stiff:
            message = simulation_refused(text)
            estimate = float(re.search(r"about ([0-9.e+]+) integration steps", message).group(1))
            assert "engine.load.linear_damping_n_s_per_m = 10000" in message
        else:
            assert failure is None
            estimate = damping / 0.0210 / 6.0  # |lambda| = f_l / m_p for the overdamped mode, /6 per step
        assert 0.5 < steps / estimate < 2.0, (damping, steps, estimate)


def test_record_refuses_an_unsimulable_setup_in_one_line(tmp_path, capsys):
    bad = tmp_path / "soft.yaml"
    bad.write_text(edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000"))
    started = time.monotonic()
    code = main(["record", "--setup", str(bad), "--no-pace", "--output", str(tmp_path / "r.h5")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {bad}:")
    assert "extra_stiffness_n_per_m" in err[0] and not (tmp_path / "r.h5").exists()
    assert time.monotonic() - started < 60  # a bound for a hang, not a speed test
