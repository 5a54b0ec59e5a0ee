"""Write the oscilloscope / DAQ CSV exports of tests/data/, each after its vendor's documented
format, all holding the same known free decay (so each must identify to it within its noise).

Run ``python tests/data/make_scope_files.py`` to regenerate them (fixed seeds: the same bytes).

The decay: a piston held at 1.0 V above its 2.5 V rest is released at t = 0 (the trigger):
x(t) = 2.5 + exp(-zeta w_n t) (cos(w_d t) + zeta w_n / w_d sin(w_d t)), zeta = 0.04,
f_n = 25 Hz, sampled at 5 kHz, 10 % of the record before the trigger, white noise of 3 mV
(and each scope's own quantisation of the printed values).

Sources of the formats (searched through the project's reference tool):
- Tektronix TDS/TPS: metadata name/value pairs in columns 1-2, samples in columns 4-5 of
  every row, a trailing comma: kevinpt/ripyl docs "Reading oscilloscope data" (TDS2000 example:
  sample interval in cell B2, samples in column E after "Firmware Version") and TDS-format CSV
  writers reproducing it row by row (Record Length, Sample Interval, Trigger Point, 3 blank,
  Source, Vertical Units, Vertical Scale, Vertical Offset, Horizontal Units, Horizontal Scale,
  Pt Fmt, Yzero, Probe Atten, Model Number, Serial Number, Firmware Version).
- Tektronix MSO/DPO/MDO header block: a real MDO3014 export quoted in a CTF write-up (Model,
  Firmware Version, blank, Waveform Type, Point Format, Horizontal Units/Scale/Delay, Sample
  Interval, Record Length, Gating, Probe Attenuation, Vertical Units/Offset/Scale/Position, three
  comma rows, Label, then TIME,CH1).
- Rigol DS1000Z: "X,CH1,CH2,Start,Increment," / "Sequence,Volt,Volt,-5.999998e-02,2.000000e-05"
  / "0,3.28,0.16," (a DS1054Z parser's documented header, PowerContract's Rigol notes).
- Rigol MSO5000/DHO "save memory": "CH1(V),t0 = -25s, tInc = 2e-06s," then only the samples
  (t[i] = t0 + i tInc), from a documented MSO5074 analysis script.
- Keysight/Agilent InfiniiVision: "x-axis,1" / "second,Volt" / "-84.48E-06,0.0E+00"
  (InfiniiVision 2000 X-Series User's Guide, "CSV and ASCII XY file structure"; exports quoted
  by users of DSO-X scopes).
- Teledyne LeCroy: "LECROYWR6100,10048,Waveform" / "Segments,1,SegmentSize,10002" /
  "Segment,TrigTime,TimeSinceSegment1" / "#1,12-Nov-2006 11:51:58,0" / "Time,Ampl" (headers of
  real WaveRunner / HDO exports quoted in analysis code).
- PicoScope 6/7: "Time,Channel A" / "(ms),(V)" / a blank row, then the samples; ∞ marks an
  over-range sample (PicoScope CSV writers and readers); localised exports translate the
  header and use ';' with a decimal comma ("Zeit;Kanal A;Kanal B" read with sep=';', decimal=',').
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ZETA, FN_HZ, FS_HZ, N = 0.04, 25.0, 5000.0, 2500
OFFSET_V, HOLD_V, NOISE_V = 2.5, 1.0, 0.003
PRE = N // 10


def decay(seed: int, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], x [V]) of the known decay with its own noise."""
    t = (np.arange(n) - PRE) / FS_HZ
    wn = 2 * math.pi * FN_HZ
    s, wd = ZETA * wn, wn * math.sqrt(1 - ZETA**2)
    tt = np.clip(t, 0.0, None)
    x = OFFSET_V + HOLD_V * np.exp(-s * tt) * (np.cos(wd * tt) + s / wd * np.sin(wd * tt))
    return t, x + NOISE_V * np.random.default_rng(seed).standard_normal(n)


def tektronix_tds() -> str:
    t, x = decay(1)
    meta = [("Record Length", f"{N:.6e}"), ("Sample Interval", f"{1 / FS_HZ:.6e}"),
            ("Trigger Point", f"{PRE:.12e}"), ("", ""), ("", ""), ("", ""), ("Source", "CH1"),
            ("Vertical Units", "V"), ("Vertical Scale", "5.000000e-01"), ("Vertical Offset", "0.000000e+00"),
            ("Horizontal Units", "s"), ("Horizontal Scale", "5.000000e-02"), ("Pt Fmt", "Y"),
            ("Yzero", "0.000000e+00"), ("Probe Atten", "1.000000e+00"), ("Model Number", "TDS2012B"),
            ("Serial Number", "C051234"), ("Firmware Version", "FV:v22.11")]
    rows = []
    for i in range(N):
        a, b = meta[i] if i < len(meta) else ("", "")
        rows.append(f"{a},{b},,{t[i]:.12f},{x[i]:.5f},")
    return "\r\n".join(rows) + "\r\n"


def tektronix_block() -> str:
    t, x = decay(2)
    head = ["Model,MSO44", "Firmware Version,1.34.2", "", "Waveform Type,ANALOG", "Point Format,Y",
            "Horizontal Units,s", "Horizontal Scale,0.05", "Horizontal Delay,0.2", f"Sample Interval,{1 / FS_HZ:g}",
            f"Record Length,{N}", "Gating,0.0% to 100.0%", "Probe Attenuation,10", "Vertical Units,V",
            "Vertical Offset,0", "Vertical Scale,0.5", "Vertical Position,-2", ",", ",", ",", "Label,", "TIME,CH1"]
    return "\r\n".join(head + [f"{a:.6e},{b:.5g}" for a, b in zip(t, x)]) + "\r\n"


def rigol_sequence() -> str:
    t, x = decay(3)
    head = ["X,CH1,Start,Increment,", f"Sequence,Volt,{t[0]:.6e},{1 / FS_HZ:.6e}"]
    return "\n".join(head + [f"{i},{v:.2e}," for i, v in enumerate(x)]) + "\n"


def rigol_timeless() -> str:
    t, x = decay(4)
    head = [f"CH1(V),t0 = {t[0]:g}s, tInc = {1 / FS_HZ:g}s,"]
    return "\n".join(head + [f"{v:.4e}," for v in x]) + "\n"


def keysight() -> str:
    t, x = decay(5)
    _, y = decay(55)
    y = 0.0 * y + 1e-3 * np.random.default_rng(56).standard_normal(N)  # channel 2: nothing connected
    head = ["x-axis,1,2", "second,Volt,Volt"]
    return "\n".join(head + [f"{a:+.7E},{b:+.5E},{c:+.5E}" for a, b, c in zip(t, x, y)]) + "\n"


def lecroy() -> str:
    t, x = decay(6)
    head = ["LECROYWR6100,10048,Waveform", f"Segments,1,SegmentSize,{N}", "Segment,TrigTime,TimeSinceSegment1",
            "#1,12-Nov-2006 11:51:58,0                 ", "Time,Ampl"]
    return "\n".join(head + [f"{a:.5e},{b:.6g}" for a, b in zip(t, x)]) + "\n"


def picoscope() -> str:
    t, x = decay(7)
    cells = [f"{v:.8f}" for v in x]
    cells[N // 2] = "∞"  # an over-range sample
    head = ["Time,Channel A", "(ms),(V)", ""]
    return "\r\n".join(head + [f"{a * 1e3:.8f},{c}" for a, c in zip(t, cells)]) + "\r\n"


def picoscope_localised() -> str:
    t, x = decay(8)
    head = ["Zeit;Kanal A", "(ms);(mV)", ""]
    rows = [f"{a * 1e3:.8f};{b * 1e3:.6f}".replace(".", ",") for a, b in zip(t, x)]
    return "\r\n".join(head + rows) + "\r\n"


def daq_tab() -> str:
    """A DAQ program's tab-separated export: time in ms, displacement in mm, the hot end in °C."""
    t, x = decay(9)
    temp = 180.0 + 0.05 * np.random.default_rng(10).standard_normal(N)
    head = ["time [ms]\tx_p [mm]\thot_end [degC]"]
    return "\n".join(head + [f"{a * 1e3:.3f}\t{b:.6f}\t{c:.3f}" for a, b, c in zip(t, x, temp)]) + "\n"


def with_holes() -> tuple[str, str]:
    """The same record twice, generic CSV: as recorded, and with NaN holes and empty cells."""
    t, x = decay(11)
    clean = ["time [s],x_p [mm]"] + [f"{a:.6f},{b:.6f}" for a, b in zip(t, x)]
    holed = list(clean)
    for i in (700, 701, 702, 1500, 1501, 1502, 1503, 2100):  # short holes
        holed[i + 1] = f"{t[i]:.6f},"
    holed[1800 + 1] = f"{t[1800]:.6f},NaN"
    return "\n".join(clean) + "\n", "\n".join(holed) + "\n"


FILES = {
    "tektronix_tds2012b.csv": tektronix_tds,
    "tektronix_mso44.csv": tektronix_block,
    "rigol_ds1054z.csv": rigol_sequence,
    "rigol_mso5074_memory.csv": rigol_timeless,
    "keysight_dsox2002a.csv": keysight,
    "lecroy_wr6100.csv": lecroy,
    "picoscope.csv": picoscope,
    "picoscope_de.csv": picoscope_localised,
    "daq_tab.tsv": daq_tab,
}


def main() -> None:
    for name, make in FILES.items():
        (HERE / name).write_bytes(make().encode("utf-8"))
    clean, holed = with_holes()
    (HERE / "decay_clean.csv").write_text(clean)
    (HERE / "decay_holes.csv").write_text(holed)


if __name__ == "__main__":
    main()
