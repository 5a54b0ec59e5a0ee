"""ILX Lightwave (Newport) LDT-5900 series precision temperature controllers (LDT-5948/5980).

Sources, each checked where the command is used:

* "LDT-5900 Series Temperature Controllers User's Guide", ch. 3-4 (commands end with <NL>,
  ``MEAS:T?; output?``, ``set:T 35.450``, ``output ON``).
* F. Schotte's APS/BioCARS driver for the LDT-5948 (2009-2021): ``MEAS:T?``, ``SET:T``,
  ``SET:T?``, ``MEAS:ITE?``, ``MEASURE:VTE?``, ``OUTPUT?`` (-> 0 | 1), ``LIMIT:TEMP:LOW``,
  ``LIMIT:TEMP:HIGH``, ``LIMIT:ITE:HIGH``, ``LIMIT:ITE:LOW`` (set and query), ``ERRORS?``;
  over RS-232 (factory 9600 baud) every non-query command (and a query it does not
  understand) is answered ``Ready``; replies end CR LF; a reading of 9.9E37 is not a number.
* PTB's LDT-5948 driver and tests: ``MODE T`` / ``MODE?`` -> ``T``, ``*IDN?`` ->
  ``ILX Lightwave,LDT-5948,59481234,1.30``.
* opsys' LDT-5910C driver (same 5900 family): ``COND?`` (condition register),
  ``CONST:THERM?`` (Steinhart-Hart C1*1e3, C2*1e4, C3*1e7) and ``CONST:RTD?``
  (Callendar-Van Dusen A*1e3, B*1e7, C*1e12, R0).

The condition register is read with ``COND?`` and decoded with the Arroyo/ILX bit layout
(`ARROYO_ILX_CONDITION_BITS`): NOT checked against an LDT-5948 manual. The sensor constants
are only read back and compared, never written (the write form is documented for the
5910C only). Assumption: setpoint resolution 0.001 C. Over GPIB there is no ``Ready``:
use ``dataclasses.replace(ILX, ack=None)``.
"""

from __future__ import annotations

from drivers.tec.dialect import ARROYO_ILX_CONDITION_BITS, Dialect, SensorSetup
from drivers.tec.thermistor import BetaThermistor, PlatinumRTD, SteinhartHart

HEATER_REFUSAL = (
    "the ILX LDT-5900 command set has no heat-only mode; its signed current limits "
    "(LIMIT:ITE:LOW/HIGH) could clamp one polarity, but which polarity heats depends on the "
    "firmware's sign convention and the wiring, which this driver cannot check, and a "
    "resistive heater on a bipolar output heats on 'cooling' too and runs away: drive the "
    "heater from an Arroyo TECSource (TEC:HEATCOOL HEAT), or set tec.load: peltier for a "
    "Peltier module"
)


def _sensor_setup(sensor) -> SensorSetup:
    hint = ("ILX sensor constants are compared, not written: set them on the front panel "
            "(CONST menu) if they differ")
    if isinstance(sensor, BetaThermistor):
        sensor = sensor.steinhart_hart()
    if isinstance(sensor, SteinhartHart):
        return SensorSetup(query="CONST:THERM?", expected=(sensor.a * 1e3, sensor.b * 1e4, sensor.c * 1e7),
                           rtol=1e-3, hint=hint)
    if isinstance(sensor, PlatinumRTD):
        return SensorSetup(query="CONST:RTD?",
                           expected=(sensor.a * 1e3, sensor.b * 1e7, sensor.c * 1e12, sensor.r0_ohm),
                           rtol=1e-3, hint=hint)
    return SensorSetup(note=f"no ILX sensor constants for {sensor!r}")


def _serial(identity: str) -> str:
    parts = [p.strip() for p in identity.split(",")]
    return parts[2] if len(parts) > 2 else ""


ILX = Dialect(
    name="ilx",
    manual="ILX Lightwave LDT-5900 Series User's Guide ch. 3-4, as used by F. Schotte's "
           "LDT-5948 driver and PTB's",
    identify="*IDN?",
    identity_pattern=r"ilx lightwave\s*,\s*ldt-59\d\d",
    model_hint="ILX Lightwave,LDT-59xx,<serial>,<firmware>",
    set_setpoint="SET:T {value}",
    get_setpoint="SET:T?",
    measure_temperature="MEAS:T?",
    measure_current="MEAS:ITE?",
    measure_voltage="MEAS:VTE?",
    output_on="OUTPUT 1",
    output_off="OUTPUT 0",
    get_output="OUTPUT?",
    set_mode="MODE T",
    get_mode="MODE?",
    mode_reply="T",
    set_low_limit="LIMIT:TEMP:LOW {value}",
    get_low_limit="LIMIT:TEMP:LOW?",
    set_high_limit="LIMIT:TEMP:HIGH {value}",
    get_high_limit="LIMIT:TEMP:HIGH?",
    set_current_limit="LIMIT:ITE:HIGH {value}",
    get_current_limit="LIMIT:ITE:HIGH?",
    get_condition="COND?",
    condition_bits=ARROYO_ILX_CONDITION_BITS,
    heat_only_refusal=HEATER_REFUSAL,
    sensor_setup=_sensor_setup,
    serial_number=_serial,
    resolution_c=0.001,
    reply_format="{:.3f}",
    identity_example="ILX Lightwave,LDT-5948,59481287,01.02.06",
    read_termination="\n",
    write_termination="\n",
    baud_rate=9600,
    ack="Ready",
)
