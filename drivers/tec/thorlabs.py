"""Thorlabs TED4015 TEC controller (4000-series SCPI over USB-TMC).

Sources, each checked where the command is used:

* A burn-in station driver for the TED4015 (SolveWare): ``*IDN?``, ``SYST:ERR?`` (-> ``<code>,
  "<text>"``), ``OUTP ON|OFF``, ``SOUR:CURR:LIM <A>``, ``SOUR:TEMP <t>C``, ``SOUR:TEMP?``,
  ``SENS:TEMP:THER:EXP:R0 <ohm>;T0 <C>;BETA <K>``.
* A bench report on a TED4015 (Horizon, 2026): ``OUTP:STAT``, ``SOUR:TEMP``, ``MEAS:TEMP?``,
  and ``MEAS:TEMP?`` answering the SCPI not-a-number 9.9E37 with no thermistor attached.
* Thorlabs' CLD1010 (same 4000-series SCPI firmware) as emulated by a checked driver:
  ``SOUR2:FUNC:MODE?`` -> ``TEMP``, ``STAT:MEAS:COND?``, ``SYST:ERR?`` -> ``+0,"No error"``,
  ``*IDN?`` -> ``Thorlabs,<model>,<serial>,<firmware>``; SCPI: ``SOURce:FUNCtion[:MODE]``.

NOT checked against a TED4015 manual: the temperature-limit queries ``SOUR:TEMP:LIM:LOW`` /
``SOUR:TEMP:LIM:UPP`` (inferred from the CLD1015/ITC4000 tree), ``MEAS:VOLT?``, and the
bits of ``STAT:MEAS:COND?``, which this driver therefore does not decode (the raw value is
kept; the sensor fault is recognised from the 9.9E37 reading). The TED4015 has no
heat-only mode and a symmetric current limit, so it refuses to drive a resistive heater.
Assumption: setpoint resolution 0.001 C.

Note on scope: the Thorlabs TC200 (``tset=``, ``tact?``, ``ens`` toggle; InstrumentKit's
``TC200``) is a heater controller limited to 205 C and without a current reading, so it
cannot serve the 315 C hot end and is not implemented.
"""

from __future__ import annotations

from drivers.tec.dialect import Dialect, SensorSetup

HEATER_REFUSAL = (
    "the Thorlabs TED4015 drives a bipolar output with a symmetric current limit "
    "(SOUR:CURR:LIM) and has no heat-only mode, so a resistive heater on it heats when the "
    "loop asks for cooling and runs away: use an Arroyo TECSource (TEC:HEATCOOL HEAT) for "
    "the heater, or set tec.load: peltier for a Peltier module"
)


def _sensor_setup(sensor) -> SensorSetup:
    return SensorSetup(note="the TED4015's sensor constants cannot be read back through this "
                            "driver (no verified query): check them on the instrument")


def _serial(identity: str) -> str:
    parts = [p.strip() for p in identity.split(",")]
    return parts[2] if len(parts) > 2 else ""


def _scpi_error_ok(reply: str) -> bool:
    try:
        return int(reply.split(",")[0]) == 0
    except ValueError:
        return False


THORLABS = Dialect(
    name="thorlabs",
    manual="Thorlabs TED4015 SCPI as used by checked drivers (see module docstring)",
    identify="*IDN?",
    identity_pattern=r"thorlabs\s*,\s*ted40\d\d",
    model_hint="THORLABS,TED4015,<serial>,<firmware>",
    set_setpoint="SOUR:TEMP {value}C",
    get_setpoint="SOUR:TEMP?",
    measure_temperature="MEAS:TEMP?",
    measure_current="MEAS:CURR?",
    measure_voltage="MEAS:VOLT?",
    output_on="OUTP 1",
    output_off="OUTP 0",
    get_output="OUTP?",
    set_mode="SOUR:FUNC TEMP",
    get_mode="SOUR:FUNC?",
    mode_reply="TEMP",
    set_low_limit="SOUR:TEMP:LIM:LOW {value}C",
    get_low_limit="SOUR:TEMP:LIM:LOW?",
    set_high_limit="SOUR:TEMP:LIM:UPP {value}C",
    get_high_limit="SOUR:TEMP:LIM:UPP?",
    set_current_limit="SOUR:CURR:LIM {value}",
    get_current_limit="SOUR:CURR:LIM?",
    get_condition="STAT:MEAS:COND?",
    condition_bits={},
    heat_only_refusal=HEATER_REFUSAL,
    error_query=":SYST:ERR?",
    error_ok=_scpi_error_ok,
    sensor_setup=_sensor_setup,
    serial_number=_serial,
    resolution_c=0.001,
    reply_format="{:+.6E}",
    identity_example="THORLABS,TED4015,M00463911,2.0.0",
    read_termination="\n",
    write_termination="\n",
    setup=("UNIT:TEMP C",),
)
