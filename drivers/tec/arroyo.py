"""Arroyo Instruments TECSource (5200/5300 series) and TECPak computer-interface commands.

Sources, each checked where the command is used:

* Arroyo's own Python class (github ArroyoInst/arroyo_tec, K. R. Williamson, NIST, tested on a
  5310 TECSource and 585/586 TECPaks; 38400 baud over USB): ``TEC:MODE:T`` / ``TEC:MODE?``
  (-> ``T`` | ``R`` | ``ITE``), ``TEC:HEATCOOL HEAT|COOL|BOTH`` / ``TEC:HEATCOOL?``,
  ``TEC:LIM:THI``, ``TEC:LIM:TLO``, ``TEC:LIM:ITE`` (set and query), ``TEC:CONST`` /
  ``TEC:CONST?``, ``TEC:T``, ``TEC:SET:T?``, ``TEC:T?``, ``TEC:ITE?``, ``TEC:V?``,
  ``TEC:OUT 1|0`` / ``TEC:OUT?``.
* MSL's msl-equipment driver for the Arroyo ComboSource 6305: the TEC condition register
  (``TEC:COND?``, bits in `drivers.tec.dialect.ARROYO_ILX_CONDITION_BITS`) and writes checked
  in one message as ``<command>;ERRSTR?`` (``0``: no error).
* A production program for an Arroyo 5305 (C, TEC_Setup): ``TEC:SENSOR 6`` then
  ``TEC:CONST 3.98480,-0.58700,-4.00000,100.000`` for an RTD (A*1e3, B*1e6, C*1e12, R0:
  Arroyo's default "laboratory" platinum curve, A = 3.9848e-3, B = -0.587e-6,
  C = -4.0e-12; the TECPak manual, "Working With RTDs"), ``ERRSTR?`` -> ``0``,
  ``*IDN?`` -> ``Arroyo 5305 ...``.
* Arroyo TECPak user's manual: "Resistive Heaters and Heat/Cool Only Modes" (TEC:HEATCOOL).
* ``LOCAL`` returns the unit to front-panel control (Arroyo interfacing manual; used on
  disconnect by several drivers).

Assumptions (not in the sources above; see docs/drivers.md): the thermistor form of
``TEC:CONST`` takes Steinhart-Hart A*1e3, B*1e4, C*1e7 (as the ILX LDT-5900 does; Arroyo's
factory default reads 1.125, 2.347, 0.855); sensor code 6 means RTD on models other than the
5305; setpoint resolution 0.01 C; replies printed with three decimals; an unknown command
gets no reply and queues E-123; ``*IDN?`` prints ``Arroyo <model> <serial> v<firmware>``.
"""

from __future__ import annotations

from drivers.tec.dialect import ARROYO_ILX_CONDITION_BITS, Dialect, SensorSetup
from drivers.tec.thermistor import BetaThermistor, PlatinumRTD, SteinhartHart


def _sensor_setup(sensor) -> SensorSetup:
    if isinstance(sensor, BetaThermistor):
        sensor = sensor.steinhart_hart()
    if isinstance(sensor, SteinhartHart):
        values = (sensor.a * 1e3, sensor.b * 1e4, sensor.c * 1e7)
        return SensorSetup(
            write=("TEC:CONST {:.5f},{:.5f},{:.5f}".format(*values),), query="TEC:CONST?",
            expected=values, rtol=2e-5,
            note="Arroyo thermistor sensor codes are not known to this driver: the sensor type "
                 "(10 uA / 100 uA thermistor) is not checked; set it on the front panel")
    if isinstance(sensor, PlatinumRTD):
        values = (sensor.a * 1e3, sensor.b * 1e6, sensor.c * 1e12, sensor.r0_ohm)
        return SensorSetup(
            write=("TEC:CONST {:.5f},{:.5f},{:.5f},{:.3f}".format(*values),), query="TEC:CONST?",
            expected=values, rtol=2e-5, sensor_query="TEC:SEN?", sensor_expected="6")
    return SensorSetup(note=f"no Arroyo sensor constants for {sensor!r}")


def _serial(identity: str) -> str:
    words = identity.split()
    return words[2] if len(words) > 2 else ""


ARROYO = Dialect(
    name="arroyo",
    manual="Arroyo TECSource Computer Interfacing Manual (TEC commands), as used by "
           "ArroyoInst/arroyo_tec and msl-equipment",
    identify="*IDN?",
    identity_pattern=r"arroyo\s+(5[23]\d\d|58\d)\b",
    model_hint="Arroyo 52xx/53xx TECSource or 58x TECPak",
    set_setpoint="TEC:T {value}",
    get_setpoint="TEC:SET:T?",
    measure_temperature="TEC:T?",
    measure_current="TEC:ITE?",
    measure_voltage="TEC:V?",
    output_on="TEC:OUT 1",
    output_off="TEC:OUT 0",
    get_output="TEC:OUT?",
    set_mode="TEC:MODE:T",
    get_mode="TEC:MODE?",
    mode_reply="T",
    set_low_limit="TEC:LIM:TLO {value}",
    get_low_limit="TEC:LIM:TLO?",
    set_high_limit="TEC:LIM:THI {value}",
    get_high_limit="TEC:LIM:THI?",
    set_current_limit="TEC:LIM:ITE {value}",
    get_current_limit="TEC:LIM:ITE?",
    get_condition="TEC:COND?",
    condition_bits=ARROYO_ILX_CONDITION_BITS,
    heat_only=("TEC:HEATCOOL HEAT", "TEC:HEATCOOL?", "HEAT"),
    heat_cool=("TEC:HEATCOOL BOTH", "TEC:HEATCOOL?", "BOTH"),
    local="LOCAL",
    error_query="ERRSTR?",
    sensor_setup=_sensor_setup,
    serial_number=_serial,
    resolution_c=0.01,
    reply_format="{:.3f}",
    identity_example="Arroyo 5305 052518 v1.60",
    read_termination="\n",
    write_termination="\r\n",
    baud_rate=38400,
)
