"""A TEC controller dialect: the command table of one family's manual plus reply parsers.

Each dialect module (`arroyo`, `ilx`, `thorlabs`) declares one `Dialect`, one line per
command, in the words of its manual, and says where each command comes from.
`TECController` drives any of them over any transport; `TECEmulator` answers any of them.
Commands are canonical strings; set commands are templates whose ``{value}`` is the
number, formatted by `Dialect.command`.

The condition register of every dialect is decoded into one vocabulary, `FLAGS`;
`FAULT_FLAGS` are the ones that mean the heater must be made safe.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Callable, Mapping

from drivers.errors import DriverError

#: the condition flags every dialect decodes into (issue 7's vocabulary)
FLAGS = (
    "current_limit", "voltage_limit", "resistance_limit", "temperature_high_limit",
    "temperature_low_limit", "sensor_short", "sensor_open", "tec_open", "out_of_tolerance",
    "output_on", "thermal_runaway",
)
#: flags that are faults: the output is (or must be) off and the run cannot go on
FAULT_FLAGS = frozenset({
    "resistance_limit", "temperature_high_limit", "temperature_low_limit", "sensor_short",
    "sensor_open", "tec_open", "thermal_runaway",
})

#: the TEC condition register of Arroyo TECSources (Computer Interfacing Manual, "TEC
#: Condition Status Register", as decoded by MSL's msl-equipment ComboSource 6305 driver),
#: which the ILX LDT-5900 series shares
ARROYO_ILX_CONDITION_BITS: Mapping[int, str] = {
    0: "current_limit", 1: "voltage_limit", 2: "resistance_limit", 3: "temperature_high_limit",
    4: "temperature_low_limit", 5: "sensor_short", 6: "sensor_open", 7: "tec_open",
    9: "out_of_tolerance", 10: "output_on", 12: "thermal_runaway",
}


def parse_float(reply: str) -> float:
    """A numeric reply (NR1/NR2/NR3: ``25``, ``25.000``, ``+2.50000E+01``)."""
    try:
        value = float(reply)
    except ValueError:
        raise DriverError(f"expected a number, got {reply!r}") from None
    if not math.isfinite(value):
        raise DriverError(f"expected a finite number, got {reply!r}")
    return value


def parse_floats(reply: str) -> tuple[float, ...]:
    """A comma-separated list of numbers (``1.12500,2.34700,0.85500``)."""
    return tuple(parse_float(part.strip()) for part in reply.split(","))


def parse_bool01(reply: str) -> bool:
    """An IEEE 488.2 boolean reply, ``1`` or ``0`` (``ON``/``OFF`` accepted too)."""
    text = reply.strip().upper()
    if text in ("1", "ON"):
        return True
    if text in ("0", "OFF"):
        return False
    raise DriverError(f"expected 1 or 0, got {reply!r}")


def parse_register(reply: str) -> int:
    """A condition register printed as a decimal integer (``1024``, ``+1024``, ``1.024E+3``)."""
    value = parse_float(reply)
    if value != int(value) or not 0 <= value < 2**32:
        raise DriverError(f"expected a register value 0 .. 2**32 - 1, got {reply!r}")
    return int(value)


def is_fault_reading(temperature_c: float) -> bool:
    """True for the values instruments print instead of a temperature they cannot measure.

    Arroyo prints -273.15 C for an open or shorted sensor; SCPI instruments (Thorlabs
    TED4000, and the ILX LDT-5948 per F. Schotte's driver) print 9.9E37 ("not a number").
    Anything at or below absolute zero, or above 9.8E37, is a fault, never a temperature.
    """
    return not math.isfinite(temperature_c) or temperature_c <= -273.0 or abs(temperature_c) >= 9.8e37


@dataclass(frozen=True)
class SensorSetup:
    """How a dialect programs and checks one temperature sensor's constants.

    ``write`` commands are sent (empty: the driver never writes them); ``query`` reads the
    constants back as numbers to compare with ``expected`` (relative tolerance ``rtol``);
    ``sensor_query``/``sensor_expected`` check the sensor type; ``note`` says what cannot
    be checked and why (recorded as an incident); ``hint`` is added to a mismatch error.
    """

    write: tuple[str, ...] = ()
    query: str | None = None
    expected: tuple[float, ...] = ()
    rtol: float = 1e-4
    sensor_query: str | None = None
    sensor_expected: str | None = None
    note: str = ""
    hint: str = ""


@dataclass(frozen=True)
class Dialect:
    """One controller family's command table (temperatures C, currents A, voltages V)."""

    name: str
    manual: str  # the documents (and sections) the commands come from
    identify: str
    identity_pattern: str  # regex (case-insensitive) the identity must match
    model_hint: str  # what the identity should look like, for error messages
    set_setpoint: str  # template with {value}
    get_setpoint: str
    measure_temperature: str
    measure_current: str
    measure_voltage: str
    output_on: str
    output_off: str
    get_output: str
    set_mode: str  # constant-temperature mode
    get_mode: str
    mode_reply: str  # what get_mode answers in constant-temperature mode
    set_low_limit: str  # templates with {value}
    get_low_limit: str
    set_high_limit: str
    get_high_limit: str
    set_current_limit: str
    get_current_limit: str
    get_condition: str
    resolution_c: float  # setpoint resolution: readback must agree within this
    reply_format: str  # how the instrument prints numbers (used by the emulator)
    identity_example: str
    condition_bits: Mapping[int, str] = field(default_factory=dict)
    heat_only: tuple[str, str, str] | None = None  # (command, query, reply) for a heater
    heat_cool: tuple[str, str, str] | None = None  # (command, query, reply) for a Peltier
    heat_only_refusal: str = ""  # why a heater cannot be driven safely, when heat_only is None
    local: str | None = None  # returns the front panel to the user on close
    error_query: str | None = None  # appended to each write as "<cmd>;<error_query>"
    error_ok: Callable[[str], bool] = field(default=lambda reply: reply.strip() == "0")
    sensor_setup: Callable[[object], SensorSetup] = field(default=lambda sensor: SensorSetup())
    serial_number: Callable[[str], str] = field(default=lambda identity: "")
    read_termination: str = "\n"
    write_termination: str = "\n"
    baud_rate: int = 9600
    setup: tuple[str, ...] = ()  # sent once after the identity check
    ack: str | None = None  # reply that every non-query command produces, if any
    parse_number: Callable[[str], float] = field(default=parse_float)
    parse_bool: Callable[[str], bool] = field(default=parse_bool01)

    @property
    def decimals(self) -> int:
        return max(0, math.ceil(-math.log10(self.resolution_c) - 1e-9))

    def set_setpoint_command(self, temperature_c: float) -> str:
        """The set-setpoint command for ``temperature_c``, rounded to the resolution."""
        return self.set_setpoint.format(value=f"{temperature_c:.{self.decimals}f}")

    def command(self, template: str, value: float) -> str:
        """A set command from its template, the number printed to 4 decimals."""
        return template.format(value=f"{value:.4f}")

    def identity_matches(self, identity: str) -> bool:
        return re.match(self.identity_pattern, identity.strip(), re.IGNORECASE) is not None

    def decode_condition(self, register: int) -> tuple[str, ...]:
        """The flags set in a condition register value, in `FLAGS` order."""
        names = {name for bit, name in self.condition_bits.items() if register >> bit & 1}
        return tuple(name for name in FLAGS if name in names)

    def encode_condition(self, flags) -> int:
        """The register value with ``flags`` set (what an emulator prints)."""
        bits = {name: bit for bit, name in self.condition_bits.items()}
        return sum(1 << bits[name] for name in flags if name in bits)
