"""Real oscilloscope and DAQ exports, read without editing, identify to their known decay.

The files in tests/data/ are written by tests/data/make_scope_files.py exactly after each
vendor's documented format (its docstring cites where each format is documented): Tektronix
TDS (metadata in columns 1-2, samples in 4-5) and MSO header block, Rigol DS1000Z
(Sequence/Start/Increment) and MSO5000/DHO time-less (t0/tInc), Keysight InfiniiVision
(x-axis,1 / second,Volt), LeCroy (header block, Time,Ampl), PicoScope (units in parentheses;
a localised export with ';' and a decimal comma) and a tab-separated DAQ export with the hot
end in °C. All hold one decay: zeta 0.04, f_n 25 Hz, 5 kHz, 3 mV noise.
"""

from pathlib import Path

import numpy as np
import pytest

import fpse_lab as fl

DATA = Path(__file__).parents[1] / "data"
ZETA, FN_HZ, FS_HZ, T0_S = 0.04, 25.0, 5000.0, -0.05

EXPORTS = [  # file, format said in the output, channel, units
    ("tektronix_tds2012b.csv", "Tektronix TDS2012B CSV export (metadata in columns 1-2, samples in 4-5)", "CH1", "V"),
    ("tektronix_mso44.csv", "Tektronix MSO44 CSV export (header block", "CH1", "V"),
    ("rigol_ds1054z.csv", "Rigol DS1000Z CSV export (sample numbers, time from Start/Increment)", "CH1", "V"),
    ("rigol_mso5074_memory.csv", "Rigol CSV export (samples only, time from t0/tInc)", "CH1", "V"),
    ("keysight_dsox2002a.csv", "Keysight/Agilent InfiniiVision CSV export", "CH1", "V"),
    ("lecroy_wr6100.csv", "LeCroy WR6100 CSV export", "Ampl", "V"),
    ("picoscope.csv", "PicoScope CSV export (units row in parentheses)", "Channel A", "V"),
    ("picoscope_de.csv", "PicoScope CSV export (units row in parentheses); delimiter ';', decimal comma", "Kanal A", "V"),
    ("daq_tab.tsv", "CSV (header row, time in the first column); delimiter tab", "x_p", "mm"),
]


@pytest.mark.parametrize("name, fmt, channel, units", EXPORTS)
def test_export_is_read_and_identifies_to_its_decay(name, fmt, channel, units):
    with fl.open_run(DATA / name) as run:
        assert run.format.startswith(fmt)
        ch = run.channels[channel]
        assert ch.units == units
        assert ch.sample_rate_hz == pytest.approx(FS_HZ, rel=1e-6)
        assert ch.t0_s == pytest.approx(T0_S, abs=1e-9)
        assert np.nanmedian(ch.read(0, 100)) == pytest.approx(3.5, abs=0.01)  # held at 1 V above 2.5 V
        result = fl.identify(run)
    d = result.channels[channel].decays[0]
    assert abs(d.zeta - ZETA) < 4 * d.zeta_stderr, (d.zeta, d.zeta_stderr)
    assert abs(d.fn_hz - FN_HZ) < 4 * d.fn_stderr_hz, (d.fn_hz, d.fn_stderr_hz)
    assert d.t_start_s == pytest.approx(0.0, abs=0.01)  # released at the trigger
    assert result.format == run.format


def test_vendor_details():
    with fl.open_run(DATA / "picoscope.csv") as run:
        assert "Channel A: 1 over-range sample(s) (∞ in the file) read as holes" in run.notes
        assert np.isnan(run.channels["Channel A"].read()).sum() == 1
    with fl.open_run(DATA / "picoscope_de.csv") as run:  # mV and ms converted
        assert "Kanal A: mV converted to V" in run.notes and "time in ms converted to s" in run.notes
    keysight = fl.identify(DATA / "keysight_dsox2002a.csv")  # channel 2 has nothing connected
    assert set(keysight.channels) == {"CH1", "CH2"} and keysight.channels["CH2"].regime == "none"
    assert keysight.failed == ()
    daq = fl.identify(DATA / "daq_tab.tsv")  # the °C column is the hot end, not a channel
    assert set(daq.channels) == {"x_p"} and daq.hot_end_source == "column 'hot_end'"
    assert daq.channels["x_p"].decays[0].hot_end_c == pytest.approx(180.0, abs=0.02)


def test_holes_are_read_as_nan():
    with fl.open_run(DATA / "decay_holes.csv") as run:
        x = run.channels["x_p"].read()
    assert np.flatnonzero(np.isnan(x)).tolist() == [700, 701, 702, 1500, 1501, 1502, 1503, 1800, 2100]


def test_holes_identify_the_same_decay():
    clean = fl.identify(DATA / "decay_clean.csv").channels["x_p"].decay
    holed = fl.identify(DATA / "decay_holes.csv").channels["x_p"].decay
    assert abs(holed.zeta - clean.zeta) < 2 * clean.zeta_stderr
    assert abs(holed.fn_hz - clean.fn_hz) < 2 * clean.fn_stderr_hz
