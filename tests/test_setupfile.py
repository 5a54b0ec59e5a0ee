"""Setup files: physical, bounded, and every error one line at the line of the bad value."""

import errno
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
from hypothesis import example, given
from hypothesis import strategies as st

from fpse_lab.cli import main
from fpse_lab.errors import UserError
from fpse_lab.setupfile import (
    MAX_HOT_END_C, MAX_SAMPLE_RATE_HZ, MAX_SETUP_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES, SERIAL_BITS_PER_SAMPLE, Setup,
    check_simulation, load_setup, parse_setup, read_setup_text,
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


def test_a_quoted_value_is_cut_to_an_excerpt_of_60_characters_at_most():
    """Four strings of 50 characters: their repr is ~170 characters; the message quotes its start and marks the cut."""
    value = "[" + ", ".join(letter * 50 for letter in "abcd") + "]"
    message = refused(edit("  dialect: arroyo", f"  dialect: {value}"))
    quoted = message.split(", got ", 1)[1]
    assert quoted.startswith("['aaaa") and quoted.endswith("...") and len(quoted) <= 60


@given(st.text(max_size=300), st.integers(min_value=3, max_value=200))
@example("x" * 40, 40)
def test_a_text_that_fits_is_kept_whole_and_a_longer_one_cut_to_fit_and_marked(text, n):
    from fpse_lab.setupfile import _cut

    cut = _cut(text, n)
    if len(text) <= n:
        assert cut == text
    else:
        assert len(cut) == n and cut.endswith("...") and text.startswith(cut[:-3])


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


def test_nesting_is_bounded_at_max_yaml_depth_levels():
    """Every value on the way down is a level (config2: the file, engine, displacer, magnet, radius_m: 5 levels);
    "name:" in the file's mapping and 63 lists in each other are 64 levels, YAML like any other.
    """
    assert "nested" not in refused("name: " + "[" * 63 + "]" * 63)
    assert refused("name: " + "[" * 64 + "]" * 64) == (  # pointed at the bracket that opens level 65
        f"s.yaml:1:{len('name: ') + 64}: not valid YAML: nested more than {MAX_YAML_DEPTH} levels deep")


def test_nesting_through_aliases_is_bounded_the_same_once_they_are_expanded():
    """An alias counts as the value it stands for: 64 levels once expanded are YAML, 65 are not."""
    deep = "a: &a " + "[" * 31 + "]" * 31 + "\n"  # a's lists are levels 2 .. 32
    assert "nested" not in refused(deep + "b: " + "[" * 32 + "*a" + "]" * 32 + "\n")  # 1 + 32 + 31 = 64 levels
    message = refused(deep + "b: " + "[" * 33 + "*a" + "]" * 33 + "\n")
    assert re.fullmatch(rf"s\.yaml:\d+:\d+: not valid YAML: nested more than {MAX_YAML_DEPTH} levels deep once its "
                        r"aliases are expanded", message), message


def test_a_document_has_at_most_max_yaml_nodes_values_once_its_aliases_are_expanded():
    """Every key and value counts: the file 1, a 1 + 1 + 100, b 1 + 1 + 989 x 101, c 1 + 1 + n: 99,996 + n."""
    def text(n):
        return (f"a: &a [{', '.join(['x'] * 100)}]\nb: [{', '.join(['*a'] * 989)}]\n"
                f"c: [{', '.join(['y'] * n)}]\n")

    assert "values" not in refused(text(MAX_YAML_NODES - 99_996))
    message = refused(text(MAX_YAML_NODES - 99_995))
    assert re.fullmatch(rf"s\.yaml:\d+:\d+: not valid YAML: more than {MAX_YAML_NODES} values once its aliases are "
                        r"expanded", message), message


def test_a_repeated_key_is_pointed_at_where_it_is_repeated():
    """PyYAML would keep the last of two keys silently; the error points at the second and names the first's line."""
    text = TEXT + "\nname: again\n"
    assert refused(text) == (f"s.yaml:{line_of(text, 'name: again')}:1: not valid YAML: duplicate key 'name' "
                             f"(first at line {line_of(TEXT, 'name: config2')})")


def test_yaml_merge_keys_share_values_and_two_in_one_mapping_are_a_repeated_key():
    """The piston's magnet is the displacer's, merged in: one merge key, several mappings in a list. Two merge keys
    in one mapping are refused as a repeated key, naming both lines: PyYAML up to 6.0.3 merged both, 6.0.5 keeps the
    last (the displacer's magnet silently gone), so a setup would mean different things on different machines."""
    magnet = "magnet: {flux_density_t: 1.32, radius_m: 0.0254, thickness_m: 0.003175, convention: thesis}"
    text = TEXT.replace(magnet, "magnet: &magnet " + magnet.removeprefix("magnet: "), 1)
    setup = parse_setup(edit(magnet, "magnet: {<<: [*magnet, {strength_factor: 1.0}]}", text))
    assert setup.engine.piston.magnet == setup.engine.displacer.magnet
    twice = edit(magnet, "magnet: {<<: *magnet, <<: {strength_factor: 1.0}}", text)
    line = next(i for i, t in enumerate(twice.splitlines(), 1) if "<<: *magnet, <<:" in t)
    message = refused(twice)
    assert message.startswith(f"s.yaml:{line}:") and "duplicate merge key <<" in message, message
    assert f"(first at line {line})" in message and "<<: [*a, *b]" in message


@pytest.mark.parametrize("text, message", [
    ("a: &a [*a]\n", "h.yaml:1:4: not valid YAML: an alias refers to a value that contains it (a recursive structure)"),
    ("? [a, b]\n: 1\n", "h.yaml:1:3: not valid YAML: found unhashable key"),  # a key that is a list
    ("name: bell\x07\n", "h.yaml: not valid YAML: unacceptable character #x0007: special characters are not allowed "
                          "(character 11 of the file)"),  # the bell is the 11th character
    ("", "h.yaml: a setup must be a mapping of keys, got an empty file"),
])
def test_text_that_is_not_a_setups_yaml_says_what_and_where(text, message):
    """What is wrong, and where when YAML can tell: the line and column, or the character's place in the file."""
    assert refused(text, "h.yaml") == message


def test_an_integer_too_long_to_read_is_refused_saying_so():
    """Python refuses to read an integer of more than 4300 digits; the message passes on why."""
    message = refused("duration_s: " + "9" * 5000 + "\n")
    assert message.startswith("s.yaml: not a valid setup value: ") and "value has 5000 digits" in message


def test_setup_text_is_at_most_max_setup_bytes_characters():
    """At the bound the text goes on to be read as YAML (here the bell at its start is what is wrong with it)."""
    assert "unacceptable character" in refused("\x07" + "#" * (MAX_SETUP_BYTES - 1))
    assert refused("\x07" + "#" * MAX_SETUP_BYTES) == (
        f"s.yaml: {MAX_SETUP_BYTES + 1} characters; a setup file is at most {MAX_SETUP_BYTES} bytes")


def test_a_setup_file_is_at_most_max_setup_bytes(tmp_path):
    """A file of exactly MAX_SETUP_BYTES is read whole; one byte more is refused."""
    path = tmp_path / "full.yaml"
    path.write_bytes(b"#" * MAX_SETUP_BYTES)
    assert len(read_setup_text(path)) == MAX_SETUP_BYTES
    path.write_bytes(b"#" * (MAX_SETUP_BYTES + 1))
    with pytest.raises(UserError, match="larger than 1048576 bytes"):
        read_setup_text(path)


def test_a_huge_setup_file_is_refused_without_reading_it_into_memory(tmp_path):
    """Only MAX_SETUP_BYTES + 1 bytes are read to know that a file is too large, not the whole file."""
    huge = tmp_path / "huge.yaml"
    with open(huge, "wb") as fh:
        fh.truncate(64 * MAX_SETUP_BYTES)  # 64 MiB of holes: no disk used
    tracemalloc.start()
    try:
        result = _catch(lambda: load_setup(huge))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert isinstance(result, UserError) and "larger than" in str(result)
    assert peak < 4 * MAX_SETUP_BYTES


def test_reading_setup_files_leaves_no_file_open(tmp_path):
    """The file descriptor opened without blocking is closed after the read (a long session loads many setups)."""
    path = tmp_path / "rig.yaml"
    path.write_text(TEXT)
    before = len(os.listdir("/proc/self/fd"))
    for _ in range(20):
        read_setup_text(path)
    assert len(os.listdir("/proc/self/fd")) <= before


def test_a_path_that_cannot_be_opened_or_read_says_why(tmp_path):
    """The system's reason, in its words, after the path: not the errno and the path again."""
    rig = tmp_path / "rig.yaml"
    rig.write_text(TEXT)
    cases = [(rig / "x.yaml", os.strerror(errno.ENOTDIR)),  # a file taken for a folder
             (tmp_path / ("x" * 300 + ".yaml"), os.strerror(errno.ENAMETOOLONG)),
             (tmp_path / "a\x00b.yaml", "embedded null byte"),
             (Path("/proc/self/mem"), os.strerror(errno.EIO))]  # a regular file whose first page cannot be read
    for path, why in cases:
        with pytest.raises(UserError) as info:
            load_setup(path)
        assert str(info.value) == f"{path}: cannot read setup file: {why}"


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
            # the integrator confirms it, and stops where the simulated rig would: twice the budget
            from fpse_lab.setupfile import MAX_STEPS_PER_SIMULATED_S
            assert steps > 2 * MAX_STEPS_PER_SIMULATED_S
            stop = re.search(r"\(DOP853 stops ([0-9.e+-]+) s into a free decay: step budget of (\d+) steps exhausted\)",
                             message)
            assert int(stop.group(2)) == 2 * MAX_STEPS_PER_SIMULATED_S * 0.2
            assert float(stop.group(1)) == pytest.approx(int(stop.group(2)) / steps, rel=0.1)
        else:
            assert failure is None
            estimate = damping / 0.0210 / 6.0  # |lambda| = f_l / m_p for the overdamped mode, /6 per step
        assert 0.5 < steps / estimate < 2.0, (damping, steps, estimate)


def step_estimate(message: str) -> float:
    return float(re.search(r"about ([0-9.e+]+) integration steps", message).group(1))


def test_the_runaway_refusal_is_the_one_the_docs_show():
    """docs/robustness.md's example: the spring to raise, then the two gas-spring parameters that help most."""
    text = edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000")
    line = line_of(text, "extra_stiffness_n_per_m: -1000")
    column = text.splitlines()[line - 1].index("-1000") + 1  # at the value
    said = ("engine.effective.extra_stiffness_n_per_m = -1000: the simulated engine has no equilibrium it returns to "
            "(a mode leaves rest at 86 1/s, doubling every 0.0081 s); raise it, or raise engine.mean_pressure_pa = "
            "101500, or raise engine.effective.gas_stiffness_factor = 0.295 (the stiffness of the magnets and the gas "
            "must outweigh extra_stiffness_n_per_m)")
    assert simulation_refused(text) == f"sim.yaml:{line}:{column}: {said}"
    with pytest.raises(UserError) as info:  # no file named: the setup is the source, as for parse_setup
        check_simulation(parse_setup(text))
    assert str(info.value) == f"<setup>: {said}"


@pytest.mark.parametrize("name, old, new", [
    ("soft.yaml", "extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000"),
    ("rod.yaml", "  effective:", "  rod: {diameter_m: 0.01}\n  effective:"),
])
def test_the_docs_show_what_the_command_prints(name, old, new, tmp_path, monkeypatch, capsys):
    """docs/robustness.md's check_simulation examples, made from config2 as the docs say and run as they show."""
    docs = (ROOT / "docs" / "robustness.md").read_text()
    command = f"$ fpse-lab record --setup {name}\n"
    shown = docs[docs.index(command) + len(command):].splitlines()[0]
    text = edit(old, new)
    with pytest.raises(UserError):  # refused, so the command records nothing
        check_simulation(parse_setup(text))
    (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    assert main(command.split()[2:]) == 2
    assert capsys.readouterr().err.strip() == shown


def test_a_stiff_engine_is_told_what_to_lower_and_what_to_raise():
    """The overdamped mode's rate is f_l / m_p: lower the damping, or raise either of the piston's masses."""
    text = edit("linear_damping_n_s_per_m: 1.49", "linear_damping_n_s_per_m: 1e4")
    message = simulation_refused(edit("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.02", text))
    assert ": engine.load.linear_damping_n_s_per_m = 10000: the simulated engine is too stiff to integrate" in message
    assert message.endswith("; lower it, or raise engine.piston.added_mass_kg = 0.02, or raise engine.piston.mass_kg = "
                            "0.001 (the simulated rig takes at most 20000)")


def free_decay_steps_per_s(text: str, amplitude_m: float = 0.002, t_h: float = 315.0 + 273.15) -> float:
    """The simulator's truth: DOP853's steps (accepted and rejected) per simulated second over the first 0.2 s of
    the free engine released from rest at ``amplitude_m``."""
    from fpse_lab.model import engine, integrate

    p = engine.engine_params(parse_setup(text).engine, hot_temperature_k=t_h)
    sol = integrate.dop853(engine.make_inline_rhs(p), np.array([0.0, 0.2]), [0, 0, amplitude_m, 0], engine.RTOL, engine.ATOL)
    return (len(sol.steps) - 1 + sol.rejected) / 0.2


def steps_taken(message: str) -> float:
    return float(re.search(r"DOP853 takes ([0-9.e+]+) in the first 0.2 s of a free decay", message).group(1))


LIGHT_LOAD = edit("linear_damping_n_s_per_m: 1.49", "linear_damping_n_s_per_m: 0.1")  # a fast mode rings on


def narrow_cooler(area: str, displacer_added_kg: str = "0.1") -> str:
    """config2 with a cooler of ``area`` m^2 flow area and a displacer carrying ``displacer_added_kg``."""
    text = edit("flow_area_m2: 0.017671", f"flow_area_m2: {area}")
    return edit("    added_mass_kg: 0.1        # m_da", f"    added_mass_kg: {displacer_added_kg}", text)


@pytest.mark.parametrize("area", ["1.0e-6", "1.0e-8"])  # 1e-8 m^2: the narrowest the schema allows
def test_a_narrow_cooler_the_integrator_runs_within_the_budget_is_accepted(area, monkeypatch):
    """The flow loss of a narrow cooler drags the displacer along with the piston, so the flow stays slow; the
    estimate sets each piston moving with the other at rest, a flow the engine never makes (config2 with 1e-6 m^2:
    4.3e5 steps per simulated second estimated, ~400 taken). The integrator decides."""
    from fpse_lab import setupfile

    text = narrow_cooler(area)
    assert max(free_decay_steps_per_s(text, x) for x in (0.002, -0.002)) < setupfile.MAX_STEPS_PER_SIMULATED_S
    assert check_simulation(parse_setup(text), text, "sim.yaml") is None
    monkeypatch.setattr(setupfile, "_steps_taken", lambda *args: "not asked")  # the estimate alone: over the budget
    assert step_estimate(simulation_refused(text)) > 10 * setupfile.MAX_STEPS_PER_SIMULATED_S


def test_a_narrow_cooler_too_stiff_for_the_integrator_is_refused_with_its_count():
    """1e-8 m^2 and a displacer of 11 g: the flow loss locks it to the piston at ~1.6e5 1/s, over the budget."""
    from fpse_lab.setupfile import MAX_STEPS_PER_SIMULATED_S

    text = narrow_cooler("1.0e-8", "0.01")
    truth = free_decay_steps_per_s(text)
    assert MAX_STEPS_PER_SIMULATED_S < truth < 2 * MAX_STEPS_PER_SIMULATED_S
    message = simulation_refused(text)
    assert "the simulated engine is too stiff to integrate in time" in message
    assert steps_taken(message) == pytest.approx(truth, rel=0.01)


def test_a_stiff_oscillation_is_estimated_at_its_frequency():
    """A 1e5 N/m spring on the bare 1 g piston rings at |lambda| = sqrt(k / m) ~ 1e4 1/s: |lambda| / 0.45 steps per
    simulated second while it rings. Lightly loaded (0.1 N s/m) it rings on and DOP853 takes more than the budget:
    raise the mass, or lower the spring or the area the gas spring acts on. Under config2's 1.49 N s/m it is damped
    out in milliseconds and DOP853 takes a fifth of the budget: the estimate alone would refuse an engine that runs.
    """
    from fpse_lab.model import engine
    from fpse_lab.setupfile import MAX_STEPS_PER_SIMULATED_S

    loaded = edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: 1e5")
    loaded = edit("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.0", loaded)
    text = edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: 1e5", LIGHT_LOAD)
    text = edit("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.0", text)
    message = simulation_refused(text)
    p = engine.engine_params(parse_setup(text).engine, hot_temperature_k=315.0 + 273.15)
    assert step_estimate(message) == pytest.approx(math.sqrt(engine.linear_stiffness(p)[1, 1] / p.m_p) / 0.45, rel=0.01)
    truth = free_decay_steps_per_s(text)
    assert truth > MAX_STEPS_PER_SIMULATED_S and steps_taken(message) == pytest.approx(truth, rel=0.01)
    assert message.startswith(f"sim.yaml:{line_of(text, 'mass_kg: 0.001            # m_p')}:")
    assert ": engine.piston.mass_kg = 0.001: the simulated engine is too stiff to integrate in time: " in message
    assert message.endswith("; raise it, or lower engine.effective.extra_stiffness_n_per_m = 100000, or lower "
                            "engine.piston.diameter_m = 0.035 (the simulated rig takes at most 20000)")
    half = edit("extra_stiffness_n_per_m: 1e5", "extra_stiffness_n_per_m: 5e4", text)  # 0.71 x the rate: 15,700
    assert check_simulation(parse_setup(half)) is None and free_decay_steps_per_s(half) < MAX_STEPS_PER_SIMULATED_S
    assert free_decay_steps_per_s(loaded) < MAX_STEPS_PER_SIMULATED_S / 2
    assert check_simulation(parse_setup(loaded)) is None  # the same estimate (f_l does not enter it), but it runs


def test_cubic_damping_is_estimated_at_the_largest_pluck():
    """f_c x_p^2 damps the piston where it is: 1e9 N s/m^3 at 4 mm is 16,000 N s/m on 0.101 kg, an overdamped
    rate of 158,000 1/s, / 6 = 26,400 steps per simulated second; at the plucks' 2 mm a quarter of that.
    """
    text = edit("cubic_damping_n_s_per_m3: 0.0", "cubic_damping_n_s_per_m3: 1e9")
    assert check_simulation(parse_setup(text)) is None
    pluck = "- {time_s: 1.0, amplitude_m: 0.002}"
    for bigger in (edit(pluck, "- {time_s: 1.0, amplitude_m: 0.004}", text),  # a pluck of the plain recording
                   text + "\nprofile:\n  - {step: pluck, amplitude_m: -0.004}\n"):  # or a pluck step of the profile
        message = simulation_refused(bigger)
        assert ": engine.load.cubic_damping_n_s_per_m3 = 1e+09: the simulated engine is too stiff" in message
        assert step_estimate(message) == pytest.approx(1e9 * 0.004**2 / 0.101 / 6.0, rel=0.02)


def weak_magnet(who: str, text: str = TEXT) -> str:
    """``text`` with the ``who`` magnets weakened to float their piston at a 2.1 mm gap (eq. 4.4)."""
    head, tail = text.split("  piston:\n")
    strong = "magnet: {flux_density_t: 1.32,"
    weak = "magnet: {flux_density_t: 0.01, strength_factor: 0.06,"
    if who == "displacer":
        return edit(strong, weak, head) + "  piston:\n" + tail
    return head + "  piston:\n" + edit(strong, weak, tail)


@pytest.mark.parametrize("who", ["piston", "displacer"])
def test_a_pluck_that_nearly_closes_a_magnet_gap_is_refused(who):
    """Magnets that float their piston at 2.15 mm: a 2 mm pluck nearly closes the gap, a 1 mm one does not."""
    from fpse_lab.model import engine

    p = engine.engine_params(parse_setup(weak_magnet(who)).engine)
    assert 2.05e-3 < (p.z_p0 if who == "piston" else p.z_d0) < 2.2e-3
    one_mm = TEXT.replace("amplitude_m: 0.002}", "amplitude_m: 0.001}")  # both plucks
    assert check_simulation(parse_setup(weak_magnet(who, one_mm))) is None
    message = simulation_refused(weak_magnet(who))
    assert ("a displacement of 2 mm nearly closes a magnet gap or the working-gas volume (the engine's equations are "
            "singular there)") in message and message.endswith("(the run's plucks must stay well inside both)")
    assert f"raise engine.{who}.magnet.flux_density_t = 0.01" in message  # a stronger magnet floats it higher


ROD = ("  effective:", "  rod: {diameter_m: 0.0002}\n  effective:")  # a 0.2 mm rod: config2 self-excites over ~450 K


def long_chart(text: str = TEXT) -> str:
    """``text`` with the probe's chart out to a 40 mm gap: from the 6 mm standoff the target can move 34 mm."""
    text = edit("0.014, 0.016]", "0.014, 0.016, 0.02, 0.03, 0.04]", text)
    return edit("0.2040, 0.1562]", "0.2040, 0.1562, 0.11, 0.06, 0.04]", text)


def test_a_self_exciting_engine_is_checked_over_the_probes_whole_range():
    """docs/robustness.md: for a self-exciting engine the probe's whole range must stay clear of the singularities;
    34 mm nearly closes the working gas (|a| + |b| = 27 1/m at 315 C), the plucks' 2 mm do not.
    """
    assert check_simulation(parse_setup(long_chart())) is None  # it decays: what matters is the 2 mm pluck
    message = simulation_refused(long_chart(edit(*ROD)))
    assert ("a displacement of 34 mm nearly closes a magnet gap or the working-gas volume (the engine's equations are "
            "singular there)") in message and message.endswith("(the run's plucks must stay well inside both)")
    assert "raise engine.compression_volume_m3 = 0.0002007" in message  # more gas, farther from closing
    # the step estimate too: 2e8 N s/m^3 at 10 mm (the chart's far end) is 20,000 N s/m on 0.101 kg, / 6 = 33,000
    # steps per simulated second; the decaying engine stays at its 2 mm plucks (1,300)
    damped = edit("cubic_damping_n_s_per_m3: 0.0", "cubic_damping_n_s_per_m3: 2e8")
    assert check_simulation(parse_setup(damped)) is None
    message = simulation_refused(edit(*ROD, damped))
    assert "too stiff" in message and step_estimate(message) == pytest.approx(2e8 * 0.010**2 / 0.101 / 6.0, rel=0.02)


def test_a_self_exciting_engine_grows_from_an_equilibrium_and_is_simulated():
    """A 2 mm rod: config2's oscillation grows from rest at ~0.6 1/s, a complex pair; no real eigenvalue leaves rest,
    so it is no runaway."""
    from fpse_lab.model import engine, linear

    text = edit("  effective:", "  rod: {diameter_m: 0.002}\n  effective:")
    assert linear.growth_rate(engine.engine_params(parse_setup(text).engine, hot_temperature_k=315.0 + 273.15)) > 0.3
    assert check_simulation(parse_setup(text)) is None


def test_a_runaway_the_gas_drives_is_refused_and_the_drive_blamed():
    """A 10 mm rod: the gas drive outgrows the springs and two real eigenvalues leave rest (the largest 18.4 1/s)."""
    from fpse_lab.model import engine, linear

    text = edit("  effective:", "  rod: {diameter_m: 0.01}\n  effective:")
    lam = np.linalg.eigvals(linear.jacobian(engine.engine_params(parse_setup(text).engine, hot_temperature_k=588.15)))
    rate = lam[lam.imag == 0].real.max()
    message = simulation_refused(text)
    assert f"the simulated engine has no equilibrium it returns to (a mode leaves rest at {rate:.3g} 1/s" in message
    assert "lower engine.mean_pressure_pa = 101500" in message  # less gas, less drive


def displacer_stiffness(text: str, t_h: float = 588.15) -> float:
    """k_dd of the displacer alone (N/m) from eq. 4.38 and 2.28-2.30: its magnets' spring rate plus the rod's gas
    forces, A_r P_m (gamma A_r / V_sm - b); negative when the working gas's pressure on the rod pushes it away."""
    from fpse_lab.model import magnetic, schmidt

    e = parse_setup(text).engine
    m = e.displacer.total_mass_kg
    mag = e.displacer.magnet
    c = mag.strength_factor * magnetic.force_constant(magnetic.magnetization(mag.flux_density_t, mag.convention),
                                                      mag.radius_m)
    k_mag = magnetic.pair_stiffness(magnetic.pair_equilibrium_gap(m, c, mag.thickness_m, e.gravity_m_s2), c,
                                    mag.thickness_m)
    a_r = math.pi * e.rod.diameter_m**2 / 4
    s = schmidt.schmidt_s(e.expansion_volume_m3, e.compression_volume_m3, t_h, e.cold_temperature_k)
    _, b = schmidt.schmidt_ab(e.piston.area_m2, e.displacer.area_m2, s, t_h, e.cold_temperature_k, a_r)
    return k_mag + a_r * e.mean_pressure_pa * (e.rod.gamma * a_r / e.rod.spring_volume_m3 - b)


@pytest.mark.parametrize("factor", ["0.295", "0.05"])  # held statically by the gas coupling to the piston, or not
def test_a_runaway_the_rod_drives_names_the_rod_not_a_spring_that_is_not_there(factor):
    """With a 10 mm rod the working gas's pressure on it makes the displacer's own stiffness negative (-121 N/m at
    315 C); extra_stiffness_n_per_m is 0 and no part of it, so the hint names the rod."""
    text = edit("  effective:", "  rod: {diameter_m: 0.01}\n  effective:")
    text = edit("gas_stiffness_factor: 0.295", f"gas_stiffness_factor: {factor}", text)
    assert displacer_stiffness(text) < 0 < displacer_stiffness(TEXT)
    message = simulation_refused(text)
    assert "the simulated engine has no equilibrium it returns to" in message
    assert "extra_stiffness_n_per_m" not in message, message
    assert message.endswith("(the stiffness of the displacer's magnets and its rod's gas spring must outweigh the "
                            "working gas's pressure on the rod)"), message
    # the spring's own runaway still blames the spring (test_the_runaway_refusal_is_the_one_the_docs_show)
    assert displacer_stiffness(edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000")) > 0


def test_the_simulated_engine_runs_at_the_temperatures_the_tec_sets():
    """With the simulated TEC the hot end is at the setpoint, every ramp target and the start temperature;
    engine.hot_temperature_k is for runs without a TEC. Below about 450 K the rod engine decays.
    """
    hot = long_chart(edit(*ROD))
    cold = edit("setpoint_c: 315.0", "setpoint_c: 100.0", hot)
    assert check_simulation(parse_setup(cold)) is None
    assert check_simulation(parse_setup(edit("hot_temperature_k: 588.0", "hot_temperature_k: 10000", cold))) is None
    for text in (edit("hot_temperature_k: 588.0", "hot_temperature_k: 300", hot),
                 cold + "\nprofile:\n  - {step: ramp, to_c: 315, rate_c_per_min: 10}\n",
                 edit("ambient_c: 25.0,", "ambient_c: 25.0, initial_c: 315.0,", cold)):
        assert "a displacement of 34 mm nearly closes" in simulation_refused(text)
    # nor does it change any other refusal: a runaway (a spring's, the gas drive's), a gas spring too stiff to
    # integrate (P_m = 1e8 Pa on the bare, lightly loaded piston)
    stiff_gas = edit("mean_pressure_pa: 101500", "mean_pressure_pa: 1e8",
                     edit("    added_mass_kg: 0.1        # m_pa", "    added_mass_kg: 0.0", LIGHT_LOAD))
    for text in (edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000"),
                 edit("  effective:", "  rod: {diameter_m: 0.01}\n  effective:"), stiff_gas):
        elsewhere = edit("hot_temperature_k: 588.0", "hot_temperature_k: 10000", text)
        assert simulation_refused(elsewhere) == simulation_refused(text)
    # a real controller: the check knows only engine.hot_temperature_k
    real = edit("  backend: sim\n  dialect: arroyo", "  backend: visa\n  dialect: arroyo", cold)
    assert "a displacement of 34 mm nearly closes" in simulation_refused(real)
    assert check_simulation(parse_setup(edit("hot_temperature_k: 588.0", "hot_temperature_k: 300", real))) is None


def test_an_engine_whose_equations_cannot_be_evaluated_is_one_error_line():
    """A setup changed in Python (model_copy(update=...) does not validate): a NaN pressure reaches the equations."""
    setup = parse_setup(TEXT)
    bad = setup.model_copy(update={"engine": setup.engine.model_copy(update={"mean_pressure_pa": math.nan})})
    with pytest.raises(UserError) as info:
        check_simulation(bad, None, "x.yaml")
    assert str(info.value) == ("x.yaml: engine: the engine's equations cannot be evaluated with these values "
                               "(LinAlgError: Array must not contain infs or NaNs); look for a value far from the lab "
                               "setups'")


def test_the_hot_end_temperatures_checked_span_the_run_and_no_more():
    """From the coolest temperature of the run (here its start, initial_c) to the hottest (the setpoint)."""
    from fpse_lab.setupfile import _hot_temperatures_k

    assert _hot_temperatures_k(parse_setup(TEXT)) == [pytest.approx(315.0 + 273.15)]
    text = edit("ambient_c: 25.0,", "ambient_c: 25.0, initial_c: 50.0,")
    text += "\nprofile:\n  - {step: ramp, to_c: 200, rate_c_per_min: 10}\n"
    temps = _hot_temperatures_k(parse_setup(text))
    assert temps == sorted(temps) and len(temps) > 2
    assert temps[0] == pytest.approx(50.0 + 273.15) and temps[-1] == pytest.approx(315.0 + 273.15)


def test_the_probes_range_is_how_far_the_target_can_move_on_the_chart():
    """The far side runs 2 .. 16 mm: from a 6 mm standoff the target can move 10 mm out, from 12.5 mm 10.5 mm in."""
    from fpse_lab.setupfile import _probe_excursion_m

    assert _probe_excursion_m(parse_setup(TEXT)) == pytest.approx(0.010)
    assert _probe_excursion_m(parse_setup(edit("standoff_m: 0.006", "standoff_m: 0.0125"))) == pytest.approx(0.0105)
    # a sheet in a file, read by the rig later: twice the standoff stands for the probe's range
    table = TEXT[TEXT.index("    gap_m:"):TEXT.index("\n\ntec:")]
    assert _probe_excursion_m(parse_setup(edit(table, "    file: sheet.csv"))) == pytest.approx(0.012)


def test_the_step_estimate_linearises_the_engines_own_equations():
    """Finite differences of model.engine's equations at rest: the analytic Jacobian of model.linear."""
    from fpse_lab.model import engine, linear
    from fpse_lab.setupfile import _jacobian

    for text in (TEXT, edit(*ROD), edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: 1e5")):
        p = engine.engine_params(parse_setup(text).engine)
        assert np.allclose(_jacobian(engine.make_rhs(p), np.zeros(4)), linear.jacobian(p), rtol=1e-4, atol=1e-6)


def test_record_refuses_an_unsimulable_setup_in_one_line(tmp_path, capsys):
    bad = tmp_path / "soft.yaml"
    bad.write_text(edit("extra_stiffness_n_per_m: 0.0", "extra_stiffness_n_per_m: -1000"))
    started = time.monotonic()
    code = main(["record", "--setup", str(bad), "--no-pace", "--output", str(tmp_path / "r.h5")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {bad}:")
    assert "extra_stiffness_n_per_m" in err[0] and not (tmp_path / "r.h5").exists()
    assert time.monotonic() - started < 60  # a bound for a hang, not a speed test
