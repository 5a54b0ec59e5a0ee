"""The rig from a setup, end to end: injected TEC faults through ``record_run`` (status,
events, heater off, data kept), survived retries as incidents, a failed build made safe,
identities and the coerced sample rate."""

from pathlib import Path

import json

import h5py
import numpy as np
import pytest

from drivers.errors import ConfigError, DriverError
from fpse_lab.acquire import rig as rigmod
from fpse_lab.acquire import session
from fpse_lab.acquire.rig import build_rig
from fpse_lab.setupfile import parse_setup

CONFIG2 = (Path(__file__).parents[2] / "configs" / "config2.yaml").read_text()
FAULT_AT_S, DURATION_S = 3.0, 5.0


def setup_text(faults: str = "", tec: dict | None = None) -> str:
    text = CONFIG2.replace("sim:\n  seed: 2\n", f"sim:\n  seed: 2\n  tec_faults: [{faults}]\n")
    for key, value in (tec or {}).items():
        text = text.replace("tec:\n  backend: sim\n", f"tec:\n  backend: sim\n  {key}: {value}\n", 1)
    return text


@pytest.fixture
def captured(monkeypatch):
    """The rigs record_run builds, so a test can look at the simulated instruments afterwards."""
    rigs = []

    def build(*args, **kwargs):
        rigs.append(build_rig(*args, **kwargs))
        return rigs[-1]

    monkeypatch.setattr(session, "build_rig", build)
    return rigs


@pytest.mark.parametrize("kind, status", [
    ("sensor_open", "failed"), ("sensor_short", "failed"), ("output_trip", "failed"), ("comm_loss", "failed"),
    ("garbled_reply", "complete"), ("late_reply", "complete"),
])
def test_injected_tec_fault_through_a_recording(kind, status, tmp_path, captured):
    text = setup_text(f"{{time_s: {FAULT_AT_S}, kind: {kind}}}")
    path = tmp_path / f"{kind}.h5"
    got, reason = session.record_run(parse_setup(text, "x"), text, "x", path, DURATION_S, pace=False)
    assert got == status
    emulator = captured[0].sim_tec
    assert emulator.output_enabled is False and emulator.current_a == 0.0  # the heater is off
    with h5py.File(path, "r") as f:
        kinds = [k.decode() for k in f["events"]["kind"]]
        times = f["events"]["time_s"][:]
        x, temperature = f["channels/x_p"][:], f["tec/temperature_c"][:]
        safe = f["events"]["detail"][kinds.index("safe")].decode()
    assert '"tec_output_off": true' in safe
    if status == "failed":
        assert "error" in kinds and times[kinds.index("error")] == pytest.approx(FAULT_AT_S + 0.1, abs=0.15)
        assert {"sensor_open": "TecFault", "sensor_short": "TecFault", "output_trip": "TecFault",
                "comm_loss": "CommError"}[kind] in reason
        assert x.size >= FAULT_AT_S * 1000 and np.all(np.isfinite(x[:2900]))  # recorded before the fault: kept
    else:
        assert "error" not in kinds and x.size == DURATION_S * 1000
        retry = kinds.index("tec_retry")  # the survived retry is an event of the run, at the fault
        assert times[retry] == pytest.approx(FAULT_AT_S, abs=0.6)
    assert np.all(np.abs(temperature - 315.0) < 0.5)  # no fault value was ever recorded as a temperature
    with h5py.File(path, "r") as f:
        instruments = json.loads(f.attrs["metadata_json"])["instruments"]
    assert instruments["tec"]["serial"] == "052518" and instruments["daq"]["sample_rate_hz"] == 1000.0


def test_survived_retries_are_incidents(tmp_path):
    text = setup_text("{time_s: 0.05, kind: late_reply}, {time_s: 0.05, kind: garbled_reply}")
    rig = build_rig(parse_setup(text, "x"), pace=False)
    assert [kind for kind, _ in rig.take_incidents()] == []
    rig.start()
    rig.probe.read(100)  # the simulated clock passes the faults' time
    state = rig.tec.state()
    assert abs(state.temperature_c - 315.0) < 0.5
    kinds = [kind for kind, _ in rig.take_incidents()]
    assert kinds.count("tec_retry") >= 1
    rig.close()


def test_rig_identity_rate_and_output_off():
    rig = build_rig(parse_setup(CONFIG2, "x"), pace=False)
    assert rig.identity["tec"] == {"identity": "Arroyo 5305 052518 v1.60", "serial": "052518", "dialect": "arroyo",
                                   "resource": "sim", "emulated": True}
    assert rig.identity["daq"]["backend"] == "sim" and rig.sample_rate_hz == 1000.0
    assert rig.sim_tec.output_enabled is False and rig.sim_tec.heatcool == "HEAT" and rig.sim_tec.mode == "T"
    assert rig.sim_tec.high_limit_c == 350.0 and rig.sim_tec.current_limit_a == 8.0
    rig.close()


def test_a_failed_build_is_made_safe_and_closed(monkeypatch):
    emulators = []
    real = rigmod._emulator

    def keep(*args, **kwargs):
        emulators.append(real(*args, **kwargs))
        return emulators[-1]

    monkeypatch.setattr(rigmod, "_emulator", keep)
    text = CONFIG2.replace("dialect: arroyo", "dialect: thorlabs")  # a heater on a TED4015: refused
    with pytest.raises(ConfigError, match="cannot drive it safely: the Thorlabs TED4015"):
        build_rig(parse_setup(text, "x"), pace=False)
    assert emulators[0].output_enabled is False  # it was on (settled) and was switched off
    text = CONFIG2.replace("standoff_m: 0.006", "standoff_m: 0.00201")  # inside the far side, at the optical peak
    text = text.replace("amplitude_m: 0.002}", "amplitude_m: -0.002}")  # plucked away from the probe: on the chart
    with pytest.raises(DriverError, match="too close to the optical peak"):
        build_rig(parse_setup(text, "x"), pace=False)
    assert emulators[1].output_enabled is False


def test_calibration_file_and_peak_voltage(tmp_path):
    sheet = tmp_path / "sheet.csv"
    sheet.write_text("gap_mm,volts\n" + "\n".join(f"{g},{v}" for g, v in (
        (0.5, 0.6226), (1.0, 2.3529), (1.5, 4.273), (2.0, 5.0), (2.5, 4.5403), (3.0, 3.7113), (4.0, 2.3529),
        (5.0, 1.5601), (6.0, 1.0976), (7.0, 0.8109), (8.0, 0.6226), (10.0, 0.3994), (16.0, 0.1562))))
    start = CONFIG2.index("  calibration:")
    end = CONFIG2.index("\ntec:")
    text = CONFIG2[:start] + "  calibration: {side: far, file: sheet.csv, peak_v: 4.5}\n" + CONFIG2[end:]
    setup = parse_setup(text, "x")
    cal = rigmod.calibration(setup, tmp_path)
    assert cal.peak_v == pytest.approx(4.5) and cal.gap_m[3] == pytest.approx(2.0e-3)
    assert cal.volts_from_gap(6.0e-3) == pytest.approx(1.0976 * 4.5 / 5.0)
    with pytest.raises(Exception, match="either file or gap_m/volts"):
        parse_setup(CONFIG2.replace("    side: far\n", "    side: far\n    file: sheet.csv\n"), "x")
