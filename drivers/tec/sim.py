"""An emulated TEC controller heating the engine's hot end, with real physics behind it.

`TECEmulator` answers a chosen `Dialect` as forgivingly as the instrument does, so
`TECController` runs against it unchanged through `LoopbackTransport` (ophyd-async's "sim
backend with physics"). The front end accepts what the real units accept: commands in any
case, SCPI long and short forms (``OUTPut``, ``OUTP ON|OFF|1|0``; ``MEAS:T?`` and
``MEASURE:TEMP?``), optional nodes, several ``;``-separated commands in one message (answers
joined by ``;``), units after numbers (``315C``); an Arroyo stays silent on a command it does
not know and queues error E-123 (read with ``ERRSTR?``), an ILX answers ``Ready``, a
Thorlabs queues ``-113,"Undefined header"`` (``SYST:ERR?``). Mode, heat/cool drive,
limits, sensor constants and the condition register are all there.

Physics, all in SI units:

* **Plant**: the hot end is one lumped heat capacity ``C`` (J/K) coupled to ambient through a
  thermal resistance ``R_th`` (K/W):  ``C dT/dt = P - (T - T_amb) / R_th``.
* **Actuator**: a *resistive heater* of ``heater_resistance_ohm`` on the controller's bipolar
  current output, ``P = I**2 R_h`` whichever way the current flows. The firmware's current is
  limited to ``[-I_lim, I_lim]`` in heat/cool ("BOTH") drive, ``[0, I_lim]`` in heat-only
  drive: a heater on a bipolar output with heat/cool drive heats when the loop asks for
  cooling, and runs away once the temperature overshoots (the hazard issue 7 names). With
  the defaults (4.5 A, 4 ohm: 81 W; 5 K/W) the hottest reachable steady state is 430 C, and
  315 C needs 58 W (3.8 A).
* **Integration**: the firmware updates the current every ``control_period_s`` and holds it
  between updates (zero-order hold); for constant P the plant's solution is exact,
  ``T(t+h) = T_inf + (T - T_inf) exp(-h / (R_th C))`` with ``T_inf = T_amb + P R_th``, so the
  state is advanced exactly from tick to tick and to the instant of each query, however far
  the injected clock has jumped (simulations may run faster than real time).
* **Firmware**: a PID on the measured temperature (gains in A/K, A/(K s), A s/K; derivative
  on the measurement), output clamped to the drive's current range with anti-windup.
  Turning the output off zeroes the current and the integral. If the measured temperature
  leaves [low, high], or the sensor reads open or shorted, the output trips off, as real
  units do (Arroyo: "the temperature at which the output remains on").
* **Sensor**: ``sensor`` is the physical part (default: an IEC 60751 Pt100); the firmware
  measures its resistance with relative Gaussian noise ``resistance_noise_rel`` and converts
  it with *its own* constants (``firmware_sensor``, default the same part, i.e. a front panel
  set up correctly; ``TEC:CONST`` changes them), so wrong constants give wrong readings.

Faults (``faults``: ``(time_s, kind)`` pairs, time on the emulator's clock) are injected on
the real code path: ``sensor_open`` / ``sensor_short`` (the reading becomes the fault value,
the condition bit is set, the output trips), ``output_trip`` (the output switches itself
off, e.g. an interlock), ``comm_loss`` (the link goes silent for ``comm_loss_s`` of *wall*
time: longer than a query's retries, shorter than ``make_safe``'s back-off),
``garbled_reply`` (the next reply is noise), ``late_reply`` (the next reply is withheld and
arrives just before the answer to the following message).

``true_temperature_c()`` gives the noise-free hot-end temperature for the engine model.
"""

from __future__ import annotations

import math
import re
import threading
import time
from typing import Callable, Iterable

import numpy as np

from drivers.errors import ConfigError, DriverError
from drivers.tec.dialect import Dialect, parse_bool01
from drivers.tec.thermistor import PT100_IEC60751, BetaThermistor, PlatinumRTD, Sensor, SteinhartHart

#: ATC Semitec 104GT-2 Steinhart-Hart coefficients (Klipper, klippy/heater.py): 126.8 kOhm
#: at 20 C, 1.36 kOhm at 150 C, 80.65 ohm at 300 C (a 100 kOhm NTC rated to 300 C).
SEMITEC_104GT2 = SteinhartHart(
    a=0.000809651054275124, b=0.000211636030735685, c=7.07420883993973e-08
)

FAULT_KINDS = ("sensor_open", "sensor_short", "output_trip", "comm_loss", "garbled_reply", "late_reply")
GARBLE = "\x15?2#\x7f.9"
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _positive(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be finite and > 0, got {value!r}")


# -- SCPI-style header matching -------------------------------------------------------------
def _short(mnemonic: str) -> str:
    return "".join(c for c in mnemonic if not c.islower())


def _word_matches(word: str, mnemonic: str) -> bool:
    return word == mnemonic.upper() or word == _short(mnemonic)


def _match(words: list[str], pattern: list[tuple[str, bool]]) -> bool:
    """Do header ``words`` match ``pattern`` (mnemonic, optional) node by node?"""
    if not pattern:
        return not words
    (mnemonic, optional), rest = pattern[0], pattern[1:]
    if words and _word_matches(words[0], mnemonic) and _match(words[1:], rest):
        return True
    return optional and _match(words, rest)


def _compile(header: str) -> list[tuple[str, bool]]:
    """``"SOURce:TEMPerature[:SPOint]"`` -> [("SOURce", False), ("TEMPerature", False), ("SPOint", True)]."""
    out = []
    for part in re.findall(r"\[:?[^\]]+\]|[^:\[\]]+", header):
        if part.startswith("["):
            out.append((part.strip("[]:"), True))
        else:
            out.append((part, False))
    return out


def _number(args: str) -> float:
    match = _NUMBER.match(args.strip())
    if match is None:
        raise ValueError(f"not a number: {args!r}")
    return float(match.group())


def _numbers(args: str) -> tuple[float, ...]:
    return tuple(_number(part) for part in args.split(","))


def _boolean(args: str) -> bool:
    try:
        return parse_bool01(args)
    except DriverError:
        raise ValueError(f"not a boolean: {args!r}") from None


class HotEndPlant:
    """Lumped hot end heated by a resistive heater; `advance` is the exact solution."""

    def __init__(
        self,
        heat_capacity_j_per_k: float,
        thermal_resistance_k_per_w: float,
        ambient_c: float,
        initial_c: float,
        heater_resistance_ohm: float,
    ) -> None:
        _positive(
            heat_capacity_j_per_k=heat_capacity_j_per_k,
            thermal_resistance_k_per_w=thermal_resistance_k_per_w,
            heater_resistance_ohm=heater_resistance_ohm,
        )
        if not (math.isfinite(ambient_c) and math.isfinite(initial_c)):
            raise ConfigError(
                f"ambient_c and initial_c must be finite, got {ambient_c!r}, {initial_c!r}"
            )
        self.heat_capacity_j_per_k = float(heat_capacity_j_per_k)
        self.thermal_resistance_k_per_w = float(thermal_resistance_k_per_w)
        self.ambient_c = float(ambient_c)
        self.heater_resistance_ohm = float(heater_resistance_ohm)
        self.temperature_c = float(initial_c)

    @property
    def time_constant_s(self) -> float:
        return self.thermal_resistance_k_per_w * self.heat_capacity_j_per_k

    def power_w(self, current_a: float) -> float:
        return current_a * current_a * self.heater_resistance_ohm

    def steady_state_c(self, current_a: float) -> float:
        return self.ambient_c + self.power_w(current_a) * self.thermal_resistance_k_per_w

    def holding_current_a(self, temperature_c: float) -> float:
        """The heater current whose steady state is ``temperature_c`` (0 at or below ambient)."""
        excess = max(temperature_c - self.ambient_c, 0.0)
        return math.sqrt(excess / (self.thermal_resistance_k_per_w * self.heater_resistance_ohm))

    def advance(self, dt_s: float, current_a: float) -> None:
        """Hold ``current_a`` for ``dt_s`` seconds (exact first-order response)."""
        if dt_s > 0:
            t_inf = self.steady_state_c(current_a)
            decay = math.exp(-dt_s / self.time_constant_s)
            self.temperature_c = t_inf + (self.temperature_c - t_inf) * decay


class TECEmulator:
    """A TEC controller in a box: dialect front end, PID firmware, heater and hot end.

    Parameters (keyword-only after ``clock``; SI units in the names):
    dialect: the command set to answer.
    clock: callable returning seconds (default ``time.monotonic``); inject a simulated clock
        to run faster than real time. It must never go backwards.
    heat_capacity_j_per_k, thermal_resistance_k_per_w, ambient_c, initial_c (default:
        ambient), heater_resistance_ohm: the plant (see module docstring).
    current_limit_a: output current limit. kp_a_per_k, ki_a_per_k_s, kd_a_s_per_k: PID gains.
    control_period_s: firmware loop period.
    setpoint_c: initial setpoint. low_limit_c, high_limit_c: temperature limits (trips).
    sensor: the physical temperature sensor (`drivers.tec.thermistor` model; default Pt100).
    firmware_sensor: the constants the firmware converts with (default: ``sensor``).
    resistance_noise_rel: relative rms noise of each resistance measurement. seed: noise seed.
    identity: reply to ``*IDN?`` (default: the dialect's example).
    mode: initial control mode (``"T"``, ``"ITE"``, ``"R"``); heatcool: ``"BOTH"``, ``"HEAT"``,
        ``"COOL"``.
    settled: the controller has been holding the hot end at ``initial_c`` = ``setpoint_c``
        for a long time: the output starts on, and the first time it is switched on again
        (a rig is built with the output off, then the run switches it on in the same instant
        of simulated time) the PID resumes from the holding current. A real controller
        restarts its integral from zero; this is the simulated rig's "already at temperature".
    faults: ``(time_s, kind)`` pairs, kinds in `FAULT_KINDS`; comm_loss_s: wall-clock length of
        a ``comm_loss``.
    """

    def __init__(
        self,
        dialect: Dialect,
        clock: Callable[[], float] = time.monotonic,
        *,
        heat_capacity_j_per_k: float = 150.0,
        thermal_resistance_k_per_w: float = 5.0,
        ambient_c: float = 25.0,
        initial_c: float | None = None,
        heater_resistance_ohm: float = 4.0,
        current_limit_a: float = 4.5,
        kp_a_per_k: float = 0.5,
        ki_a_per_k_s: float = 0.005,
        kd_a_s_per_k: float = 0.0,
        control_period_s: float = 0.1,
        setpoint_c: float = 25.0,
        low_limit_c: float = 0.0,
        high_limit_c: float = 350.0,
        sensor: Sensor = PT100_IEC60751,
        firmware_sensor: Sensor | None = None,
        resistance_noise_rel: float = 1e-4,
        seed: int | None = None,
        identity: str | None = None,
        mode: str = "T",
        heatcool: str = "BOTH",
        settled: bool = False,
        faults: Iterable[tuple[float, str]] = (),
        comm_loss_s: float = 0.5,
    ) -> None:
        _positive(current_limit_a=current_limit_a, control_period_s=control_period_s, comm_loss_s=comm_loss_s)
        non_negative = {"kp_a_per_k": kp_a_per_k, "ki_a_per_k_s": ki_a_per_k_s,
                        "kd_a_s_per_k": kd_a_s_per_k, "resistance_noise_rel": resistance_noise_rel}
        for name, value in non_negative.items():
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {value!r}")
        if not low_limit_c < high_limit_c:
            raise ConfigError(f"low_limit_c {low_limit_c!r} must be below high_limit_c {high_limit_c!r}")
        if mode not in ("T", "ITE", "R") or heatcool not in ("BOTH", "HEAT", "COOL"):
            raise ConfigError(f"mode must be T, ITE or R and heatcool BOTH, HEAT or COOL, got {mode!r}, {heatcool!r}")
        self.faults = sorted((float(t), str(kind)) for t, kind in faults)
        for _, kind in self.faults:
            if kind not in FAULT_KINDS:
                raise ConfigError(f"fault kind must be one of {list(FAULT_KINDS)}, got {kind!r}")
        self.dialect = dialect
        self.clock = clock
        self.plant = HotEndPlant(heat_capacity_j_per_k, thermal_resistance_k_per_w, ambient_c,
                                 ambient_c if initial_c is None else initial_c, heater_resistance_ohm)
        self.current_limit_a = float(current_limit_a)
        self.kp, self.ki, self.kd = float(kp_a_per_k), float(ki_a_per_k_s), float(kd_a_s_per_k)
        self.control_period_s = float(control_period_s)
        self.low_limit_c, self.high_limit_c = float(low_limit_c), float(high_limit_c)
        self.setpoint_c = self._round(setpoint_c)
        self.sensor = sensor
        self.firmware_sensor = sensor if firmware_sensor is None else firmware_sensor
        self.resistance_noise_rel = float(resistance_noise_rel)
        self.identity = identity if identity is not None else dialect.identity_example
        self.mode, self.heatcool = mode, heatcool
        self.comm_loss_s = float(comm_loss_s)
        self.output_enabled = False
        self.current_a = 0.0
        self.sensor_fault: str | None = None  # "sensor_open" | "sensor_short"
        self.remote = False
        self.errors: list[str] = []  # what the instrument did not accept, and trips (for tests)
        self.error_queue: list[str] = []  # what the error query reports
        self._rng = np.random.default_rng(seed)
        self._integral = 0.0
        self._last_measured: float | None = None
        self._lock = threading.RLock()
        self._t0 = self._t = float(clock())
        self._ticks = 0
        self._pending = list(self.faults)
        self._garble = self._hold_late = False
        self._late: list[str] = []
        self._silent_until = -math.inf
        self._table = _TABLES[dialect.name]
        self._warm_start: float | None = None
        if settled:
            self.setpoint_c = self._round(self.plant.temperature_c)
            hold = min(self.plant.holding_current_a(self.setpoint_c), self.current_limit_a)
            self.output_enabled = True
            self._integral = self.current_a = self._warm_start = hold

    # -- what the engine model and tests read ------------------------------------------
    def true_temperature_c(self) -> float:
        """The hot-end temperature now (no sensor noise)."""
        with self._lock:
            self._advance(self.clock())
            return self.plant.temperature_c

    def heater_power_w(self) -> float:
        with self._lock:
            self._advance(self.clock())
            return self.plant.power_w(self.current_a)

    # -- the instrument's front end --------------------------------------------------------
    def handle(self, message: str) -> str | list[str] | None:
        """Answer one message as the instrument would (None: no reply; a list: several)."""
        with self._lock:
            self._advance(self.clock())
            if time.monotonic() < self._silent_until:
                return None  # the link is down: nothing arrives, nothing is answered
            replies, any_query, path = [], False, []
            for part in message.split(";"):
                part = part.strip()
                if not part:
                    continue
                header, _, args = part.partition(" ")
                is_query = header.endswith("?")
                any_query |= is_query
                words = [w for w in header.rstrip("?").upper().split(":") if w]
                handler = self._lookup(words, is_query, header.startswith((":", "*")), path)
                if handler is None:
                    self._unknown(part)
                    if is_query and self.dialect.ack is not None:
                        replies.append(self.dialect.ack)  # an ILX answers a query it does not know "Ready"
                    continue
                path = words[:-1]
                try:
                    reply = handler(self, args.strip())
                except (ValueError, IndexError):
                    self._refuse(part, "bad parameter")
                    continue
                if is_query and reply is not None:
                    replies.append(reply)
            if not any_query and self.dialect.ack is not None:
                replies = [self.dialect.ack]
            out = [";".join(replies)] if replies else []
            return self._deliver(out)

    def _lookup(self, words, is_query, absolute, path):
        for pattern, query, handler in self._table:
            if query == is_query and _match(words, pattern):
                return handler
        if not absolute and path and self.dialect.name == "thorlabs":  # SCPI: relative to the last node
            return self._lookup(path + words, is_query, True, [])
        return None

    def _deliver(self, out: list[str]) -> str | list[str] | None:
        if out and self._garble:
            self._garble = False
            out = [GARBLE]
        if out and self._hold_late:
            self._hold_late = False
            self._late = out
            return None
        if self._late:
            out, self._late = self._late + out, []
        if not out:
            return None
        return out[0] if len(out) == 1 else out

    def _unknown(self, command: str) -> None:
        self.errors.append(f"unknown command {command!r}")
        self.error_queue.append({"arroyo": "E-123", "ilx": "123", "thorlabs": '-113,"Undefined header"'}[self.dialect.name])

    def _refuse(self, command: str, why: str) -> None:
        self.errors.append(f"{why}: {command!r}")
        self.error_queue.append({"arroyo": "E-201", "ilx": "201", "thorlabs": '-222,"Data out of range"'}[self.dialect.name])

    # -- semantic operations the tables point to ---------------------------------------------
    def _format(self, value: float) -> str:
        return self.dialect.reply_format.format(value)

    def _round(self, t_c: float) -> float:
        res = self.dialect.resolution_c
        return round(round(t_c / res) * res, self.dialect.decimals)

    def q_identity(self, args):
        return self.identity

    def q_setpoint(self, args):
        return self._format(self.setpoint_c)

    def s_setpoint(self, args):
        t_c = _number(args)
        if not self.low_limit_c <= t_c <= self.high_limit_c:
            self._refuse(f"setpoint {t_c!r} C outside limits", "ignored")
            return
        self.setpoint_c = self._round(t_c)

    def q_temperature(self, args):
        measured = self._measure()
        if measured is None:
            return "-273.150" if self.dialect.name == "arroyo" else "9.9E+37"
        return self._format(measured)

    def q_current(self, args):
        return self._format(self.current_a)

    def q_voltage(self, args):
        return self._format(self.current_a * self.plant.heater_resistance_ohm)

    def q_output(self, args):
        return "1" if self.output_enabled else "0"

    def s_output(self, args):
        on = _boolean(args)
        if on and (self.sensor_fault is not None or self.mode != "T"):
            self._refuse("output on with a sensor fault or outside T mode", "refused")
            return
        self._set_output(on)

    def q_mode(self, args):
        return {"T": "TEMP", "ITE": "CURR", "R": "RES"}[self.mode] if self.dialect.name == "thorlabs" else self.mode

    def s_mode_t(self, args):
        self._set_mode("T")

    def s_mode_ite(self, args):
        self._set_mode("ITE")

    def s_mode_r(self, args):
        self._set_mode("R")

    def s_mode(self, args):
        word = args.strip().upper()
        mode = {"T": "T", "TEMP": "T", "TEMPERATURE": "T", "ITE": "ITE", "CURR": "ITE", "CURRENT": "ITE",
                "R": "R", "SENSOR": "R", "RES": "R"}[word]
        self._set_mode(mode)

    def _set_mode(self, mode: str) -> None:
        if mode != self.mode and self.output_enabled:
            self._refuse("mode change with the output on", "refused")
            return
        self.mode = mode

    def q_heatcool(self, args):
        return self.heatcool

    def s_heatcool(self, args):
        word = args.strip().upper()
        if word not in ("BOTH", "HEAT", "COOL"):
            raise ValueError(word)
        if word != self.heatcool and self.output_enabled:
            self._refuse("heat/cool change with the output on", "refused")
            return
        self.heatcool = word

    def q_low(self, args):
        return self._format(self.low_limit_c)

    def s_low(self, args):
        self.low_limit_c = _number(args)

    def q_high(self, args):
        return self._format(self.high_limit_c)

    def s_high(self, args):
        self.high_limit_c = _number(args)

    def q_ilim(self, args):
        return self._format(self.current_limit_a)

    def s_ilim(self, args):
        value = _number(args)
        if not value > 0:
            raise ValueError(args)
        self.current_limit_a = value

    def q_cond(self, args):
        return str(self.dialect.encode_condition(self.flags()))

    def q_const(self, args):  # Arroyo: the constants of the active sensor
        return _encode(self.firmware_sensor, "arroyo")

    def s_const(self, args):
        values = _numbers(args)
        self.firmware_sensor = _decode(values, "arroyo")

    def q_const_therm(self, args):  # ILX
        sensor = self.firmware_sensor if not isinstance(self.firmware_sensor, PlatinumRTD) else _ILX_DEFAULT_SH
        return _encode(sensor, "ilx")

    def q_const_rtd(self, args):
        sensor = self.firmware_sensor if isinstance(self.firmware_sensor, PlatinumRTD) else PlatinumRTD()
        return _encode(sensor, "ilx")

    def q_sensor(self, args):
        return "6" if isinstance(self.firmware_sensor, PlatinumRTD) else "1"

    def q_error(self, args):
        if not self.error_queue:
            return {"arroyo": "0", "ilx": "0", "thorlabs": '+0,"No error"'}[self.dialect.name]
        if self.dialect.name == "thorlabs":
            return self.error_queue.pop(0)
        out, self.error_queue = ",".join(self.error_queue), []
        return out

    def s_clear(self, args):
        self.error_queue.clear()

    def s_local(self, args):
        self.remote = False

    def s_ignore(self, args):
        return None

    def q_unit(self, args):
        return "CEL"

    # -- firmware and physics ----------------------------------------------------------------
    def flags(self) -> tuple[str, ...]:
        """The condition flags now (what the condition register shows)."""
        out = []
        if self.output_enabled and abs(self.current_a) >= self.current_limit_a * (1 - 1e-9):
            out.append("current_limit")
        measured = self._measure(noise=False)
        if measured is None:
            out.append(self.sensor_fault)
        else:
            if measured > self.high_limit_c:
                out.append("temperature_high_limit")
            if measured < self.low_limit_c:
                out.append("temperature_low_limit")
            if not self.output_enabled or abs(measured - self.setpoint_c) > 0.1:
                out.append("out_of_tolerance")
        if self.output_enabled:
            out.append("output_on")
        return tuple(out)

    def _set_output(self, on: bool) -> None:
        if on == self.output_enabled:
            return  # re-sending the same state changes nothing (no integral reset)
        self.output_enabled = on
        self._integral = 0.0
        self._last_measured = None
        if not on:
            self.current_a = 0.0
        elif self._warm_start is not None:  # a settled rig: the loop starts from the holding current, once
            self._integral = self.current_a = self._warm_start
            self._warm_start = None

    def _trip(self, why: str) -> None:
        if self.output_enabled:
            self.errors.append(f"{why}: output tripped off")
            self.error_queue.append({"arroyo": "E-402", "ilx": "402", "thorlabs": '-300,"Device-specific error"'}[self.dialect.name])
            self._set_output(False)

    def _measure(self, noise: bool = True) -> float | None:
        if self.sensor_fault is not None:
            return None
        r = self.sensor.resistance_ohm(self.plant.temperature_c)
        if noise:
            r *= 1.0 + self.resistance_noise_rel * self._rng.standard_normal()
        return self.firmware_sensor.temperature_c(r)

    def _fire(self, kind: str) -> None:
        if kind in ("sensor_open", "sensor_short"):
            self.sensor_fault = kind
            self._trip(kind.replace("_", " "))
        elif kind == "output_trip":
            self._trip("interlock opened")
        elif kind == "comm_loss":
            self._silent_until = time.monotonic() + self.comm_loss_s
        elif kind == "garbled_reply":
            self._garble = True
        elif kind == "late_reply":
            self._hold_late = True

    def _advance(self, now: float) -> None:
        if now < self._t:
            raise DriverError(f"emulator clock went backwards: {now!r} s after {self._t!r} s")
        while True:
            tick = self._t0 + (self._ticks + 1) * self.control_period_s
            if tick > now:
                break
            self.plant.advance(tick - self._t, self.current_a)
            self._t = tick
            self._ticks += 1
            self._control_step()
        self.plant.advance(now - self._t, self.current_a)
        self._t = now
        while self._pending and self._pending[0][0] <= now:
            self._fire(self._pending.pop(0)[1])

    def _current_range(self) -> tuple[float, float]:
        lim = self.current_limit_a
        return {"BOTH": (-lim, lim), "HEAT": (0.0, lim), "COOL": (-lim, 0.0)}[self.heatcool]

    def _control_step(self) -> None:
        if not self.output_enabled:
            return
        measured = self._measure()
        if measured is None:
            self._trip("sensor fault")
            return
        if not self.low_limit_c <= measured <= self.high_limit_c:
            self._trip(f"temperature {measured:.3f} C outside limits")
            return
        dt = self.control_period_s
        error = self.setpoint_c - measured
        slope = 0.0 if self._last_measured is None else (measured - self._last_measured) / dt
        self._last_measured = measured
        lo, hi = self._current_range()
        integral = self._integral + self.ki * error * dt
        u = self.kp * error + integral - self.kd * slope
        if u > hi:
            u = hi
            if error > 0:
                integral = self._integral
        elif u < lo:
            u = lo
            if error < 0:
                integral = self._integral
        self._integral = min(max(integral, lo), hi)
        self.current_a = u


_ILX_DEFAULT_SH = SteinhartHart(1.125e-3, 2.347e-4, 0.855e-7)  # LDT-5900 / Arroyo factory default


def _encode(sensor: Sensor, dialect: str) -> str:
    if isinstance(sensor, BetaThermistor):
        sensor = sensor.steinhart_hart()
    if isinstance(sensor, PlatinumRTD):
        b_scale = 1e6 if dialect == "arroyo" else 1e7
        return f"{sensor.a * 1e3:.5f},{sensor.b * b_scale:.5f},{sensor.c * 1e12:.5f},{sensor.r0_ohm:.3f}"
    return f"{sensor.a * 1e3:.5f},{sensor.b * 1e4:.5f},{sensor.c * 1e7:.5f}"


def _decode(values: tuple[float, ...], dialect: str) -> Sensor:
    if len(values) == 4:
        b_scale = 1e6 if dialect == "arroyo" else 1e7
        return PlatinumRTD(values[3], values[0] / 1e3, values[1] / b_scale, values[2] / 1e12)
    if len(values) == 3:
        return SteinhartHart(values[0] / 1e3, values[1] / 1e4, values[2] / 1e7)
    raise ValueError(values)


def _table(rows) -> list:
    return [(_compile(header.rstrip("?")), header.endswith("?"), getattr(TECEmulator, name)) for header, name in rows]


_TABLES = {
    "arroyo": _table([
        ("*IDN?", "q_identity"), ("*CLS", "s_clear"), ("ERRSTR?", "q_error"), ("ERR?", "q_error"),
        ("LOCAL", "s_local"), ("TEC:T?", "q_temperature"), ("TEC:T", "s_setpoint"),
        ("TEC:SET:T?", "q_setpoint"), ("TEC:ITE?", "q_current"), ("TEC:V?", "q_voltage"),
        ("TEC:OUTput?", "q_output"), ("TEC:OUTput", "s_output"), ("TEC:MODE?", "q_mode"),
        ("TEC:MODE:T", "s_mode_t"), ("TEC:MODE:ITE", "s_mode_ite"), ("TEC:MODE:R", "s_mode_r"),
        ("TEC:HEATCOOL?", "q_heatcool"), ("TEC:HEATCOOL", "s_heatcool"),
        ("TEC:LIMit:TLO?", "q_low"), ("TEC:LIMit:TLO", "s_low"), ("TEC:LIMit:THI?", "q_high"),
        ("TEC:LIMit:THI", "s_high"), ("TEC:LIMit:ITE?", "q_ilim"), ("TEC:LIMit:ITE", "s_ilim"),
        ("TEC:COND?", "q_cond"), ("TEC:CONST?", "q_const"), ("TEC:CONST", "s_const"),
        ("TEC:SENsor?", "q_sensor"),
    ]),
    "ilx": _table([
        ("*IDN?", "q_identity"), ("*CLS", "s_clear"), ("ERRors?", "q_error"),
        ("MEASure:Temp?", "q_temperature"), ("MEASure:ITE?", "q_current"), ("MEASure:VTE?", "q_voltage"),
        ("SET:Temp?", "q_setpoint"), ("SET:Temp", "s_setpoint"), ("OUTput?", "q_output"),
        ("OUTput", "s_output"), ("MODE?", "q_mode"), ("MODE", "s_mode"),
        ("LIMit:Temp:LOw?", "q_low"), ("LIMit:Temp:LOw", "s_low"), ("LIMit:Temp:HIgh?", "q_high"),
        ("LIMit:Temp:HIgh", "s_high"), ("LIMit:ITE:HIgh?", "q_ilim"), ("LIMit:ITE:HIgh", "s_ilim"),
        ("COND?", "q_cond"), ("CONST:THERMistor?", "q_const_therm"), ("CONST:RTD?", "q_const_rtd"),
    ]),
    "thorlabs": _table([
        ("*IDN?", "q_identity"), ("*CLS", "s_clear"), ("SYSTem:ERRor[:NEXT]?", "q_error"),
        ("UNIT:TEMPerature", "s_ignore"), ("UNIT:TEMPerature?", "q_unit"),
        ("SOURce:TEMPerature[:SPOint]?", "q_setpoint"), ("SOURce:TEMPerature[:SPOint]", "s_setpoint"),
        ("SOURce:TEMPerature:LIMit:LOW?", "q_low"), ("SOURce:TEMPerature:LIMit:LOW", "s_low"),
        ("SOURce:TEMPerature:LIMit:UPPer?", "q_high"), ("SOURce:TEMPerature:LIMit:UPPer", "s_high"),
        ("SOURce:CURRent:LIMit[:AMPLitude]?", "q_ilim"), ("SOURce:CURRent:LIMit[:AMPLitude]", "s_ilim"),
        ("SOURce:FUNCtion[:MODE]?", "q_mode"), ("SOURce:FUNCtion[:MODE]", "s_mode"),
        ("MEASure:TEMPerature?", "q_temperature"), ("MEASure:CURRent?", "q_current"),
        ("MEASure:VOLTage?", "q_voltage"), ("OUTPut[:STATe]?", "q_output"), ("OUTPut[:STATe]", "s_output"),
        ("STATus:MEASurement:CONDition?", "q_cond"),
    ]),
}
