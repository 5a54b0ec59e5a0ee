"""Protocol tests per dialect: the exact command strings the driver sends (through the
emulator, then through pyvisa-sim device files) and an emulator as forgiving as the units."""

import dataclasses

import pytest
from tec_doubles import make_controller

from drivers.errors import DriverError
from drivers.tec import ARROYO, DIALECTS, ILX, THORLABS, TECController, TECEmulator
from drivers.tec.thermistor import PT100_IEC60751
from drivers.tec.transport import VisaTransport, pyvisa_sim_library

LOAD = {"arroyo": "heater", "ilx": "peltier", "thorlabs": "peltier"}
# dialect -> what connect + configure + set 300 C + output on send, in order
EXPECTED = {
    "arroyo": [
        "*IDN?", "TEC:OUT?", "TEC:MODE?", "TEC:HEATCOOL?", "ERRSTR?", "TEC:HEATCOOL HEAT;ERRSTR?", "TEC:HEATCOOL?",
        "ERRSTR?", "TEC:LIM:TLO 0.0000;ERRSTR?", "TEC:LIM:TLO?", "ERRSTR?", "TEC:LIM:THI 320.0000;ERRSTR?",
        "TEC:LIM:THI?", "ERRSTR?", "TEC:LIM:ITE 4.0000;ERRSTR?", "TEC:LIM:ITE?", "TEC:SEN?", "ERRSTR?",
        "TEC:CONST 3.90830,-0.57750,-4.18300,100.000;ERRSTR?", "TEC:CONST?",
        "TEC:LIM:TLO?", "TEC:LIM:THI?", "ERRSTR?", "TEC:T 300.00;ERRSTR?", "TEC:SET:T?",
        "ERRSTR?", "TEC:OUT 1;ERRSTR?", "TEC:OUT?"],
    "ilx": [
        "*IDN?", "OUTPUT?", "MODE?", "LIMIT:TEMP:LOW 0.0000", "LIMIT:TEMP:LOW?", "LIMIT:TEMP:HIGH 320.0000",
        "LIMIT:TEMP:HIGH?", "LIMIT:ITE:HIGH 4.0000", "LIMIT:ITE:HIGH?", "CONST:RTD?",
        "LIMIT:TEMP:LOW?", "LIMIT:TEMP:HIGH?", "SET:T 300.000", "SET:T?", "OUTPUT 1", "OUTPUT?"],
    "thorlabs": [
        "*IDN?", ":SYST:ERR?", "UNIT:TEMP C;:SYST:ERR?", "OUTP?", "SOUR:FUNC?", ":SYST:ERR?",
        "SOUR:TEMP:LIM:LOW 0.0000C;:SYST:ERR?", "SOUR:TEMP:LIM:LOW?", ":SYST:ERR?",
        "SOUR:TEMP:LIM:UPP 320.0000C;:SYST:ERR?", "SOUR:TEMP:LIM:UPP?", ":SYST:ERR?",
        "SOUR:CURR:LIM 4.0000;:SYST:ERR?", "SOUR:CURR:LIM?", "SOUR:TEMP:LIM:LOW?", "SOUR:TEMP:LIM:UPP?",
        ":SYST:ERR?", "SOUR:TEMP 300.000C;:SYST:ERR?", "SOUR:TEMP?", ":SYST:ERR?", "OUTP 1;:SYST:ERR?", "OUTP?"],
}
SIM_RESOURCES = {
    "arroyo": "ASRL1::INSTR",
    "ilx": "ASRL1::INSTR",
    "thorlabs": "USB0::0x1313::0x8048::M00463911::INSTR",
}


def _session(tec):
    tec.connect()
    tec.configure(load=LOAD[tec.dialect.name], current_limit_a=4.0, sensor=PT100_IEC60751)
    assert tec.set_setpoint_c(300.0) == 300.0
    tec.output(True)


@pytest.mark.parametrize("name", sorted(DIALECTS))
def test_command_strings_through_the_emulator(name, clock):
    dialect = DIALECTS[name]
    tec, transport, emulator = make_controller(dialect, clock, connect=False, heatcool="BOTH",
                                               controller_kw={"min_c": 0.0, "max_c": 320.0})
    _session(tec)
    assert transport.sent == EXPECTED[name]
    assert emulator.errors == [] and emulator.output_enabled and emulator.setpoint_c == 300.0


@pytest.mark.parametrize("name", sorted(DIALECTS))
def test_protocol_against_pyvisa_sim(name):
    dialect = DIALECTS[name]
    resource = SIM_RESOURCES[name]
    transport = VisaTransport(resource, visa_library=pyvisa_sim_library(name),
                              baud_rate=dialect.baud_rate if resource.startswith("ASRL") else None,
                              read_termination=dialect.read_termination, write_termination=dialect.write_termination,
                              timeout_ms=200)
    with TECController(dialect, transport, min_c=0.0, max_c=320.0, resource=resource) as tec:
        _session(tec)
        assert tec.identity_info["serial"] == {"arroyo": "052518", "ilx": "59481287", "thorlabs": "M00463911"}[name]
        state = tec.read()
        assert state.setpoint_c == 300.0 and state.output_on is True and state.mode in ("T", "TEMP")
        assert 24.9 < state.temperature_c < 25.0 and state.current_a > 0 and state.voltage_v > 0
        assert tec.temperature_limits_c() == (0.0, 320.0) and tec.current_limit_a() == 4.0
    # leaving the with-block turned the output off (make_safe) and closed


def test_pyvisa_sim_faulty_unit_and_wrong_identity():
    stuck = VisaTransport("ASRL2::INSTR", visa_library=pyvisa_sim_library("arroyo"), write_termination="\r\n",
                          timeout_ms=200)
    tec = TECController(ARROYO, stuck)
    tec.connect()
    with pytest.raises(DriverError, match="readback 25 C differs from the requested 100 C"):
        tec.set_setpoint_c(100.0)
    wrong = VisaTransport("ASRL3::INSTR", visa_library=pyvisa_sim_library("arroyo"), write_termination="\r\n",
                          timeout_ms=200)
    with pytest.raises(DriverError, match="identifies as 'ILX Lightwave,LDT-5948,59481287,01.02.06' .*'ilx'"):
        TECController(ARROYO, wrong).connect()


@pytest.mark.parametrize(
    "dialect, message, reply",
    [
        (ARROYO, "tec:set:t?", "25.000"),  # any case
        (ARROYO, "TEC:OUTPUT?", "0"),  # long form
        (ARROYO, "TEC:LIMIT:ITE?", "4.500"),
        (ARROYO, "TEC:T 40.5", None),  # Arroyo set commands are silent
        (ARROYO, "TEC:T 40.5;TEC:SET:T?", "40.500"),  # ';'-separated
        (ARROYO, "TEC:FOO?", None),  # silent on an unknown command ...
        (ILX, "SET:T 40.5", "Ready"),  # LDT-5900 on RS-232 acknowledges
        (ILX, "MEAS:FOO?", "Ready"),  # ... and answers a query it does not know "Ready"
        (ILX, "LIMIT:TEMP:HIGH?", "350.000"),
        (ILX, "lim:t:hi?", "350.000"),
        (ILX, "MODE?", "T"),
        (THORLABS, "SOURce:TEMPerature:SPOint?", "+2.500000E+01"),  # optional node, long form
        (THORLABS, "sour:temp?", "+2.500000E+01"),
        (THORLABS, "OUTPut:STATe ON;OUTP?", "1"),
        (THORLABS, "SOUR:FUNC?", "TEMP"),
        (THORLABS, "*IDN?", "THORLABS,TED4015,M00463911,2.0.0"),
    ],
)
def test_emulator_is_as_forgiving_as_the_instrument(dialect, message, reply, clock):
    assert TECEmulator(dialect, clock).handle(message) == reply


def test_emulator_error_queues(clock):
    arroyo = TECEmulator(ARROYO, clock)
    arroyo.handle("TEC:FOO 1")
    assert arroyo.handle("ERRSTR?") == "E-123" and arroyo.handle("ERRSTR?") == "0"
    thorlabs = TECEmulator(THORLABS, clock)
    assert thorlabs.handle("SOUR:FOO?") is None
    assert thorlabs.handle("SYST:ERR?") == '-113,"Undefined header"'
    assert thorlabs.handle("SYSTem:ERRor:NEXT?") == '+0,"No error"'
    assert thorlabs.handle("SENS:TEMP:THER:EXP:R0 1e4;T0 25") is None  # relative SCPI path (unknown here)
    ilx = TECEmulator(ILX, clock)
    assert ilx.handle("MEAS:T?;MEAS:ITE?").count(";") == 1


def test_setpoint_formatting_rounds_to_resolution():
    assert ARROYO.set_setpoint_command(314.996) == "TEC:T 315.00"
    assert ILX.set_setpoint_command(-5.25) == "SET:T -5.250"
    assert THORLABS.set_setpoint_command(80.0) == "SOUR:TEMP 80.000C"
    gpib = dataclasses.replace(ILX, ack=None)
    assert gpib.ack is None and gpib.set_setpoint == ILX.set_setpoint
