"""TEC temperature controllers: dialects (Arroyo, ILX, Thorlabs), transports, emulator.

    from drivers.tec import TECController, ARROYO, VisaTransport
    tec = TECController(ARROYO, VisaTransport("ASRL3::INSTR", baud_rate=ARROYO.baud_rate,
                                              write_termination=ARROYO.write_termination),
                        min_c=0.0, max_c=350.0)
    tec.connect(); tec.configure(load="heater", current_limit_a=8.0, sensor=PT100_IEC60751)

See docs/drivers.md for what each step sends and checks.
"""

from drivers.tec.arroyo import ARROYO
from drivers.tec.controller import TECController, TECState
from drivers.tec.dialect import Dialect
from drivers.tec.ilx import ILX
from drivers.tec.sim import HotEndPlant, TECEmulator
from drivers.tec.thermistor import PT100_IEC60751, BetaThermistor, PlatinumRTD, SteinhartHart
from drivers.tec.thorlabs import THORLABS
from drivers.tec.transport import (
    LoopbackTransport,
    SerialTransport,
    Transport,
    VisaTransport,
    pyvisa_sim_library,
)

DIALECTS = {d.name: d for d in (ARROYO, ILX, THORLABS)}

__all__ = [
    "ARROYO", "ILX", "THORLABS", "DIALECTS", "Dialect", "TECController", "TECState",
    "TECEmulator", "HotEndPlant", "SteinhartHart", "BetaThermistor", "PlatinumRTD", "PT100_IEC60751", "Transport",
    "VisaTransport", "SerialTransport", "LoopbackTransport", "pyvisa_sim_library",
]
