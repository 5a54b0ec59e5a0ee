"""CSV exports: the generic form (channels, units, sample rate) and every bad file as a UserError
naming the file, row and column."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpse_lab.errors import UserError
from fpse_lab.runs.csvfile import read_csv


def _write(tmp_path, text, name="scope.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _good(n=50, dt=1e-3, t0=-0.01):
    rows = [f"{t0 + i * dt:.6f},{np.sin(i / 5):.6f},{i}" for i in range(n)]
    return "time [s],x_p [mm],probe\n" + "\n".join(rows) + "\n"


def test_channels_units_rate_and_start(tmp_path):
    run = read_csv(_write(tmp_path, _good()))
    assert set(run.channels) == {"x_p", "probe"}
    x = run.channels["x_p"]
    assert x.units == "mm" and run.channels["probe"].units == ""
    assert x.sample_rate_hz == pytest.approx(1000.0, rel=1e-9)
    assert x.t0_s == pytest.approx(-0.01)
    assert x.read(0, 3) == pytest.approx([0.0, np.sin(0.2), np.sin(0.4)], abs=1e-6)
    assert run.events == [] and run.source.endswith("scope.csv")
    assert run.format.startswith("CSV (header row")


def test_empty_and_nan_cells_are_holes(tmp_path):
    lines = _good().splitlines()
    for row, cell in ((5, ""), (6, "NaN")):
        time, _, probe = lines[row].split(",")
        lines[row] = f"{time},{cell},{probe}"
    x = read_csv(_write(tmp_path, "\n".join(lines) + "\n")).channels["x_p"].read()
    assert np.flatnonzero(np.isnan(x)).tolist() == [4, 5]


@pytest.mark.parametrize("header, factor", [("time [ms]", 1e-3), ("Time (us)", 1e-6), ("t_ns", 1e-9), ("time", 1.0)])
def test_time_units_are_converted_to_seconds(tmp_path, header, factor):
    text = f"{header},x [mm]\n" + "\n".join(f"{i * 2},{i % 3}" for i in range(20)) + "\n"
    run = read_csv(_write(tmp_path, text))
    assert run.channels["x"].sample_rate_hz == pytest.approx(1 / (2 * factor))


def test_semicolon_tab_and_decimal_comma(tmp_path):
    rows = [f"{i * 0.001:.3f};{0.5 + i / 100:.4f};{i * 10}" for i in range(20)]
    text = "Zeit [s];x [mV];n\n" + "\n".join(r.replace(".", ",") for r in rows) + "\n"
    run = read_csv(_write(tmp_path, text))
    assert "delimiter ';'" in run.format and "decimal comma" in run.format
    assert run.channels["x"].units == "V" and run.channels["x"].read(0, 2) == pytest.approx([5e-4, 5.1e-4])
    assert run.channels["x"].sample_rate_hz == pytest.approx(1000.0)
    tab = read_csv(_write(tmp_path, "time\tx\n" + "\n".join(f"{i}\t{i * 2}" for i in range(5)), "t.tsv"))
    assert "tab" in tab.format and tab.channels["x"].read().tolist() == [0, 2, 4, 6, 8]


@pytest.mark.parametrize("text, message", [
    ("", "empty"),
    ("time [s],x_p [mm]\n", "0 data row"),
    ("time [s],x_p [mm]\n0.0,1.0\n", "1 data row"),
    ("time [s],x_p [mm]\n0.000,1.0\n0.001,abc\n0.002,1.0\n", "row 3, column 'x_p': 'abc' is not a number"),
    ("time [s],x_p [mm]\n0.000,1.0\n0.002,1.0\n0.001,1.0\n", "row 4: time 0.001 s does not increase"),
    ("time [s],x_p [mm]\n0.000,1\n0.001,1\n0.002,1\n0.004,1\n0.005,1\n", "row 5: time step 0.002 s differs"),
    ("time [s],x_p [mm]\n0.000,1\n,1\n0.002,1\n", "row 3, column 'time': time '' is not a finite number"),
    ("time [fortnights],x_p [mm]\n0,1\n1,1\n2,1\n", "'fortnights' is not a unit of time"),
    ("time [s]\n0\n1\n", "need time and at least one channel"),
    ("time [s],x,x\n0,1,1\n1,1,1\n", "appears twice"),
    ("time [s],x_p\n0,1\n1,2,3\n", "row 3: 3 columns"),
    ("0.0,1.0\n0.001,2.0\n", "holds numbers, not column names"),
    ("LECROYWR6100,1,Waveform\nSegments,4,SegmentSize,2\nTime,Ampl\n0,1\n1,2\n", "4 segments"),
    ("X,CH1,Start,Increment,\nSequence,Volt,0,0\n0,1,\n1,2,\n", "Start/Increment"),
])
def test_bad_files_name_file_row_and_value(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(UserError, match=message) as err:
        read_csv(path)
    assert str(path) in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        read_csv(tmp_path / "nope.csv")


def test_binary_file(tmp_path):
    path = tmp_path / "run.csv"
    path.write_bytes(b"\x89HDF\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(UserError, match="not a text CSV file"):
        read_csv(path)


_CELLS = st.one_of(st.sampled_from(["", "nan", "∞", "x", "1,5", "-0", "1e400", "Time", "(ms)", "t0 = 1s"]),
                   st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-5, 5).map(str))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.lists(_CELLS, min_size=1, max_size=4), min_size=0, max_size=8),
       delimiter=st.sampled_from([",", ";", "\t"]))
def test_any_file_is_read_or_refused_in_one_line(tmp_path, rows, delimiter):
    """Whatever the cells, read_csv returns channels or raises UserError naming the file."""
    path = _write(tmp_path, "\n".join(delimiter.join(r) for r in rows) + "\n", "fuzz.csv")
    try:
        run = read_csv(path)
    except UserError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return
    for ch in run.channels.values():
        assert ch.sample_rate_hz > 0 and np.isfinite(ch.sample_rate_hz) and len(ch) >= 2
