"""``fpse-lab tec read|set|off|list`` against pyvisa-sim Arroyo and ILX instruments, and the
simulated rig's controller (faults); refusals are one line, exit 2, nothing sent."""

import json
from pathlib import Path

import pytest

from fpse_lab.cli import main

CONFIG2 = (Path(__file__).parents[2] / "configs" / "config2.yaml").read_text()
SIMS = Path(__file__).parents[2] / "drivers" / "sims"
KEYS = {"temperature_c", "setpoint_c", "output_on", "current_a", "voltage_v", "mode", "condition", "identity"}


def write_setup(tmp_path, dialect="arroyo", backend="visa", load="heater", faults=""):
    tec = (f"tec:\n  backend: {backend}\n  dialect: {dialect}\n  resource: ASRL1::INSTR\n"
           f"  visa_library: {SIMS / (dialect + '.yaml')}@sim\n")
    text = CONFIG2.replace("tec:\n  backend: sim\n  dialect: arroyo\n  resource: sim\n", tec)
    text = text.replace("  load: heater ", f"  load: {load} ")
    text = text.replace("sim:\n  seed: 2\n", f"sim:\n  seed: 2\n  tec_faults: [{faults}]\n")
    path = tmp_path / f"{dialect}-{backend}.yaml"
    path.write_text(text)
    return str(path)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("dialect, load", [("arroyo", "heater"), ("ilx", "peltier")])
def test_read_set_off_against_pyvisa_sim(dialect, load, tmp_path, capsys):
    setup = write_setup(tmp_path, dialect, load=load)
    code, out, err = run(capsys, "tec", "read", "--setup", setup, "--json")
    assert code == 0 and err == ""
    reading = json.loads(out)
    assert KEYS <= set(reading)
    assert reading["identity"].startswith({"arroyo": "Arroyo 5305", "ilx": "ILX Lightwave,LDT-5948"}[dialect])
    assert reading["mode"] == "T" and reading["condition"] == ["out_of_tolerance"] and reading["output_on"] is False
    assert 24.9 < reading["temperature_c"] < 25.0
    code, out, err = run(capsys, "tec", "set", "300", "--setup", setup, "--on", "--json")
    assert code == 0, err
    after = json.loads(out)
    assert after["setpoint_c"] == 300.0 and after["output_on"] is True
    code, out, err = run(capsys, "tec", "off", "--setup", setup)
    assert code == 0 and "output       off" in out
    code, out, err = run(capsys, "tec", "read", "--setup", setup)  # (a new pyvisa-sim session: settings reset)
    assert code == 0 and "temperature  24.99 C" in out and "condition: out_of_tolerance" in out


def test_refusals_are_one_line_exit_2_before_anything_is_sent(tmp_path, capsys, monkeypatch):
    sent = []
    from drivers.tec import transport

    real_write = transport.VisaTransport.write
    monkeypatch.setattr(transport.VisaTransport, "write", lambda self, m: (sent.append(m), real_write(self, m)))
    setup = write_setup(tmp_path)
    for temperature, message in (("346", "within 5 C (tec.setpoint_margin_c) of the high-temperature trip"),
                                 ("351", "above the setup's max_c 350 C"), ("-5", "below the setup's min_c 0 C"),
                                 ("nan", "not a finite temperature")):
        code, out, err = run(capsys, "tec", "set", temperature, "--setup", setup)
        assert code == 2 and out == "" and err.count("\n") == 1 and message in err
    heater_on_ilx = write_setup(tmp_path, "ilx")
    code, out, err = run(capsys, "tec", "set", "300", "--setup", heater_on_ilx)
    assert code == 2 and err.startswith("error: ") and "cannot drive it safely" in err and err.count("\n") == 1
    assert sent == []


def test_faulted_sensor_reads_null_and_set_is_refused_with_its_flags(tmp_path, capsys):
    setup = write_setup(tmp_path, backend="sim", faults="{time_s: 0.0, kind: sensor_open}")
    code, out, err = run(capsys, "tec", "read", "--setup", setup, "--json")
    reading = json.loads(out)
    assert code == 0 and reading["temperature_c"] is None and "sensor_open" in reading["condition"]
    code, out, err = run(capsys, "tec", "set", "300", "--setup", setup)
    assert code == 2 and "refused: the controller reports sensor_open" in err


def test_wrong_instrument_and_list(tmp_path, capsys):
    text = Path(write_setup(tmp_path)).read_text().replace("resource: ASRL1::INSTR", "resource: ASRL3::INSTR")
    (tmp_path / "wrong.yaml").write_text(text)
    code, out, err = run(capsys, "tec", "read", "--setup", str(tmp_path / "wrong.yaml"))
    assert code == 2 and "identifies as 'ILX Lightwave,LDT-5948,59481287,01.02.06'" in err and "'arroyo'" in err
    code, out, err = run(capsys, "tec", "list", "--visa-library", f"{SIMS / 'ilx.yaml'}@sim", "--json")
    assert code == 0
    assert json.loads(out) == [{"resource": "ASRL1::INSTR", "identity": "ILX Lightwave,LDT-5948,59481287,01.02.06",
                                "dialect": "ilx", "via": "visa"}]
