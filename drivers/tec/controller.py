"""A TEC temperature controller: one driver for every dialect and every transport.

Safe by construction (issue 7):

* ``connect()`` asks ``*IDN?`` and refuses an instrument that is not the dialect's (the error
  names both); the identity and serial number are kept for the run file.
* ``configure()`` puts the controller in constant-temperature mode, selects heat-only drive
  for a resistive heater (or refuses, saying why, where the instrument has no such mode),
  writes the temperature and current limits into the instrument and reads them back, and
  writes (or compares) the sensor constants. Every setting is read back; a disagreement is an
  error. ``output(True)`` is refused until ``configure()`` has succeeded.
* A setpoint outside the setup's ``[min_c, max_c]``, outside the instrument's limits, or
  closer than ``setpoint_margin_c`` to the high-temperature trip raises `LimitError` naming
  the value and the limit, and nothing is sent (InstrumentKit's TC200 checks a setpoint
  against the device's limit before sending it; PyMeasure's strict validators never clip).
* ``state()`` polls the condition register with every reading and raises `TecFault` on a
  fault flag, a fault reading (-273.15 C, 9.9E37), an output that switched itself off, or a
  temperature rising faster than ``max_rise_c_per_min``. ``read()`` is the same reading
  without the checks (what ``fpse-lab tec read`` prints).
* Every exchange stays in step: after a timeout or a garbled reply the input is flushed and
  the link resynchronised with ``*IDN?`` (replies are read and dropped until the identity
  comes back, so a late reply is never taken as the answer to the next query), then the
  command is retried, ``retries`` times at most, then `CommError`. Survived retries are kept
  as incidents (`take_incidents`).
* ``make_safe()`` turns the output off and checks it, retrying with back-off; it never
  raises (a Ctrl-C during it is deferred until it is done) and returns whether the output
  reads back off. ``close()`` returns an Arroyo to front-panel control (``LOCAL``).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

from drivers.errors import CommError, ConfigError, DriverError, IdentityError, LimitError, TecFault
from drivers.tec.dialect import FAULT_FLAGS, Dialect, is_fault_reading, parse_floats, parse_register
from drivers.tec.transport import Transport

log = logging.getLogger(__name__)

LOADS = ("heater", "peltier")
RISE_WINDOW_S = 10.0  # the rise rate is measured over this long (noise / window is small)


@dataclass(frozen=True)
class TECState:
    """One reading of the controller.

    ``temperature_c`` is NaN when the instrument printed a fault value instead of a
    temperature; ``condition`` holds the decoded flags (`drivers.tec.dialect.FLAGS`).
    """

    temperature_c: float
    setpoint_c: float
    current_a: float
    output_on: bool
    voltage_v: float = math.nan
    mode: str = ""
    condition: tuple[str, ...] = ()


class TECController:
    """Drive a TEC controller speaking ``dialect`` over ``transport``.

    Parameters
    ----------
    dialect, transport
        The command table and the message transport.
    min_c, max_c
        The setup's temperature limits, C: written into the instrument by `configure` and
        enforced on every setpoint (None: no extra bound).
    setpoint_margin_c
        How far below the high-temperature trip a setpoint must stay, C.
    max_rise_c_per_min
        `state` raises `TecFault` ("thermal_runaway") when the temperature rises faster
        than this while the output is on (None: not checked).
    retries
        How often a command is retried after a timeout or garbled reply.
    clock, sleep
        Time source (s) for the rise rate, and the back-off of `make_safe`.
    resource
        The instrument's address, for messages.
    """

    def __init__(
        self,
        dialect: Dialect,
        transport: Transport,
        min_c: float | None = None,
        max_c: float | None = None,
        *,
        setpoint_margin_c: float = 5.0,
        max_rise_c_per_min: float | None = None,
        retries: int = 2,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        resource: str = "",
    ) -> None:
        for name, bound in (("min_c", min_c), ("max_c", max_c)):
            if bound is not None and not math.isfinite(bound):
                raise ConfigError(f"{name} must be a finite temperature in C, got {bound!r}")
        if min_c is not None and max_c is not None and min_c >= max_c:
            raise ConfigError(f"min_c = {min_c!r} C is not below max_c = {max_c!r} C")
        if not (math.isfinite(setpoint_margin_c) and setpoint_margin_c >= 0):
            raise ConfigError(f"setpoint_margin_c must be finite and >= 0 C, got {setpoint_margin_c!r}")
        if max_rise_c_per_min is not None and not (math.isfinite(max_rise_c_per_min) and max_rise_c_per_min > 0):
            raise ConfigError(f"max_rise_c_per_min must be finite and > 0, got {max_rise_c_per_min!r}")
        if isinstance(retries, bool) or int(retries) != retries or retries < 0:
            raise ConfigError(f"retries must be an integer >= 0, got {retries!r}")
        self.dialect, self.transport = dialect, transport
        self.min_c, self.max_c = min_c, max_c
        self.setpoint_margin_c = float(setpoint_margin_c)
        self.max_rise_c_per_min = max_rise_c_per_min
        self.retries = int(retries)
        self.clock, self.sleep = clock, sleep
        self.resource = resource or dialect.name
        self.identity: str | None = None
        self.serial_number = ""
        self._configured = False
        self._output_expected = False
        self._incidents: list[tuple[str, dict]] = []
        self._history: deque[tuple[float, float]] = deque()

    # -- connection ----------------------------------------------------------------------
    def connect(self) -> dict:
        """Ask ``*IDN?``, check it against the dialect, send the dialect's setup commands.

        Returns the identity record (`identity_info`). Raises `IdentityError` naming both
        the instrument that answered and the one the dialect expects.
        """
        reply = self._query(self.dialect.identify, str.strip)
        if not self.dialect.identity_matches(reply):
            from drivers.tec import DIALECTS  # the other dialects, to name what answered

            other = next((d.name for d in DIALECTS.values() if d.identity_matches(reply)), None)
            what = f"an {other!r}-dialect instrument" if other else "not a known TEC controller"
            raise IdentityError(
                f"{self.resource}: the instrument identifies as {reply!r} ({what}), but "
                f"tec.dialect is {self.dialect.name!r}, which expects {self.dialect.model_hint}"
            )
        self.identity = reply
        self.serial_number = self.dialect.serial_number(reply)
        for command in self.dialect.setup:
            self._send(command)
        return self.identity_info

    @property
    def identity_info(self) -> dict:
        """Identity, serial number, dialect and address (for the run file's metadata)."""
        return {"identity": self.identity, "serial": self.serial_number,
                "dialect": self.dialect.name, "resource": self.resource}

    def identify(self) -> str:
        """The instrument's identity string (``*IDN?``)."""
        return self._query(self.dialect.identify, str.strip)

    # -- configuration -------------------------------------------------------------------
    def configure(self, *, load: str = "heater", current_limit_a: float | None = None, sensor=None) -> None:
        """Mode, drive, limits and sensor constants, each written (where needed) and read back.

        ``load`` is what the output drives: ``"heater"`` (a resistive heater: heat-only
        drive, refused where the instrument has none, before anything is sent) or
        ``"peltier"``. ``min_c``/``max_c`` (constructor) and ``current_limit_a`` are written
        as the instrument's own trips; ``sensor`` (a `drivers.tec.thermistor` model) has its
        constants written or compared. A setting that must change while the output is on
        (mode, drive) switches the output off first.
        """
        d = self.dialect
        if load not in LOADS:
            raise ConfigError(f"tec.load must be one of {list(LOADS)}, got {load!r}")
        if load == "heater" and d.heat_only is None:
            raise ConfigError(f"tec.load is 'heater' and the {d.name} dialect cannot drive it safely: "
                              f"{d.heat_only_refusal}")
        if current_limit_a is not None and not (math.isfinite(current_limit_a) and current_limit_a > 0):
            raise ConfigError(f"current_limit_a must be finite and > 0 A, got {current_limit_a!r}")
        self._configured = False
        output_on = self.output_on()

        def ensure(what: str, query: str, want: str, command: str) -> None:
            nonlocal output_on
            if self._ask_text(query) == want:
                return
            if output_on:
                self._switch_off_before(what)
                output_on = False
            self._send(command)
            got = self._ask_text(query)
            if got != want:
                raise DriverError(f"{self.resource}: {what}: sent {command!r} but {query!r} reads {got!r}, "
                                  f"expected {want!r}")

        ensure("constant-temperature mode", d.get_mode, d.mode_reply.upper(), d.set_mode)
        drive = d.heat_only if load == "heater" else d.heat_cool
        if drive is not None:
            ensure("heat-only drive" if load == "heater" else "heat/cool drive", drive[1], drive[2].upper(), drive[0])
        if self.min_c is not None:
            self._write_limit("low temperature limit", d.set_low_limit, d.get_low_limit, self.min_c, "C")
        if self.max_c is not None:
            self._write_limit("high temperature limit", d.set_high_limit, d.get_high_limit, self.max_c, "C")
        if current_limit_a is not None:
            self._write_limit("current limit", d.set_current_limit, d.get_current_limit, current_limit_a, "A")
        if sensor is not None:
            self._configure_sensor(sensor)
        self._configured = True

    def _write_limit(self, what: str, template: str, query: str, value: float, unit: str) -> None:
        self._send(self.dialect.command(template, value))
        got = self._query(query, self.dialect.parse_number)
        if abs(got - value) > max(0.011, 1e-4 * abs(value)):
            raise DriverError(f"{self.resource}: {what}: wrote {value:g} {unit} but {query!r} reads {got:g} {unit}")

    def _configure_sensor(self, sensor) -> None:
        setup = self.dialect.sensor_setup(sensor)
        if setup.sensor_query is not None:
            got = self._ask_text(setup.sensor_query)
            if got != setup.sensor_expected:
                raise ConfigError(
                    f"{self.resource}: the controller's sensor type ({setup.sensor_query} -> {got!r}) is not "
                    f"the setup's {type(sensor).__name__} (expects {setup.sensor_expected!r}): select the "
                    f"sensor on the front panel")
        for command in setup.write:
            self._send(command)
        if setup.query is not None:
            got = self._query(setup.query, parse_floats)
            want = setup.expected
            if len(got) != len(want) or any(abs(g - w) > setup.rtol * max(abs(w), 1e-3) for g, w in zip(got, want)):
                shown = ", ".join(f"{w:.6g}" for w in want)
                raise ConfigError(
                    f"{self.resource}: sensor constants mismatch: {setup.query} reads "
                    f"{', '.join(f'{g:.6g}' for g in got)} but the setup's {type(sensor).__name__} needs {shown}"
                    + (f" ({setup.hint})" if setup.hint else ""))
        if setup.note:
            self._incident("tec_unverified", {"what": "sensor", "note": setup.note})

    def _switch_off_before(self, what: str) -> None:
        self._send(self.dialect.output_off)
        self._output_expected = False
        if self.output_on():
            raise DriverError(f"{self.resource}: the output does not switch off, so {what} cannot be set")
        self._incident("tec_output_off", {"reason": f"switched off to set {what}"})

    # -- readings ------------------------------------------------------------------------
    def setpoint_c(self) -> float:
        """The temperature setpoint held by the instrument, C."""
        return self._query(self.dialect.get_setpoint, self.dialect.parse_number)

    def temperature_c(self) -> float:
        """The measured temperature, C; NaN when the instrument prints a fault value."""
        value = self._query(self.dialect.measure_temperature, self.dialect.parse_number)
        return math.nan if is_fault_reading(value) else value

    def current_a(self) -> float:
        """The measured TEC (heater) current, A."""
        return self._query(self.dialect.measure_current, self.dialect.parse_number)

    def voltage_v(self) -> float:
        """The measured output voltage, V."""
        return self._query(self.dialect.measure_voltage, self.dialect.parse_number)

    def output_on(self) -> bool:
        """Whether the output is on."""
        return self._query(self.dialect.get_output, self.dialect.parse_bool)

    def mode(self) -> str:
        """The control mode as the instrument prints it (``T`` / ``TEMP`` in temperature mode)."""
        return self._ask_text(self.dialect.get_mode)

    def condition(self) -> tuple[str, ...]:
        """The condition register, decoded into flags."""
        return self.dialect.decode_condition(self._query(self.dialect.get_condition, parse_register))

    def temperature_limits_c(self) -> tuple[float, float]:
        """The instrument's (low, high) temperature limits, C."""
        parse = self.dialect.parse_number
        return self._query(self.dialect.get_low_limit, parse), self._query(self.dialect.get_high_limit, parse)

    def current_limit_a(self) -> float:
        """The instrument's TEC current limit, A."""
        return self._query(self.dialect.get_current_limit, self.dialect.parse_number)

    def read(self) -> TECState:
        """One reading of everything, without judging it (see `state`)."""
        condition = self.condition()
        return TECState(self.temperature_c(), self.setpoint_c(), self.current_a(), self.output_on(),
                        self.voltage_v(), self.mode(), condition)

    def state(self) -> TECState:
        """One reading; raises `TecFault` if it shows a fault (see the module docstring)."""
        state = self.read()
        flags = state.condition
        faults = tuple(f for f in flags if f in FAULT_FLAGS)
        if math.isnan(state.temperature_c):
            if not {"sensor_open", "sensor_short"} & set(flags):
                flags = (*flags, "sensor_open")
            raise TecFault(f"{self.resource}: the temperature reading is the instrument's sensor-fault value "
                           f"(condition: {', '.join(flags)})", flags)
        if faults:
            raise TecFault(f"{self.resource}: TEC fault: {', '.join(faults)} (output "
                           f"{'on' if state.output_on else 'off'})", flags)
        if self._output_expected and not state.output_on:
            self._output_expected = False
            raise TecFault(f"{self.resource}: the output switched itself off while it should be on "
                           f"(condition: {', '.join(flags) or 'none'})", flags)
        self._check_rise(state)
        return state

    def _check_rise(self, state: TECState) -> None:
        if self.max_rise_c_per_min is None or not state.output_on:
            self._history.clear()
            return
        now = self.clock()
        self._history.append((now, state.temperature_c))
        while len(self._history) > 2 and now - self._history[1][0] >= RISE_WINDOW_S:
            self._history.popleft()
        t0, temp0 = self._history[0]
        if now - t0 >= RISE_WINDOW_S:
            rate = (state.temperature_c - temp0) / (now - t0) * 60.0
            if rate > self.max_rise_c_per_min:
                raise TecFault(f"{self.resource}: the temperature rises at {rate:.3g} C/min "
                               f"({temp0:.2f} -> {state.temperature_c:.2f} C in {now - t0:.3g} s), faster than "
                               f"tec.max_rise_c_per_min = {self.max_rise_c_per_min:g}: thermal runaway",
                               (*state.condition, "thermal_runaway"))

    # -- settings (validated, read back) -------------------------------------------------
    def check_setpoint(self, temperature_c: float) -> float:
        """The setup-level checks of a setpoint (bounds, margin); nothing is sent."""
        t = float(temperature_c)
        if not math.isfinite(t):
            raise LimitError(f"setpoint {temperature_c!r} C is not a finite temperature")
        if self.min_c is not None and t < self.min_c:
            raise LimitError(f"setpoint {t:g} C is below the setup's min_c {self.min_c:g} C")
        if self.max_c is not None and t > self.max_c:
            raise LimitError(f"setpoint {t:g} C is above the setup's max_c {self.max_c:g} C")
        if self.max_c is not None and t > self.max_c - self.setpoint_margin_c:
            raise LimitError(f"setpoint {t:g} C is within {self.setpoint_margin_c:g} C "
                             f"(tec.setpoint_margin_c) of the high-temperature trip max_c = {self.max_c:g} C")
        return t

    def set_setpoint_c(self, temperature_c: float) -> float:
        """Set the temperature setpoint; returns the value read back from the instrument."""
        t = self.check_setpoint(temperature_c)
        low, high = self.temperature_limits_c()
        if t < low:
            raise LimitError(f"setpoint {t:g} C is below the controller's low temperature limit "
                             f"{low:g} C ({self.dialect.get_low_limit})")
        if t > high:
            raise LimitError(f"setpoint {t:g} C is above the controller's high temperature limit "
                             f"{high:g} C ({self.dialect.get_high_limit})")
        if t > high - self.setpoint_margin_c:
            raise LimitError(f"setpoint {t:g} C is within {self.setpoint_margin_c:g} C (tec.setpoint_margin_c) of "
                             f"the controller's high-temperature trip {high:g} C ({self.dialect.get_high_limit})")
        self._send(self.dialect.set_setpoint_command(t))
        readback = self.setpoint_c()
        if abs(readback - t) > self.dialect.resolution_c * 1.0001:
            raise DriverError(
                f"setpoint readback {readback:g} C differs from the requested {t:g} C "
                f"by more than the resolution {self.dialect.resolution_c:g} C"
            )
        return readback

    def output(self, on: bool) -> None:
        """Turn the output on or off, and check that it did.

        Switching on is refused until `configure` has verified mode, drive and limits.
        """
        if on and not self._configured:
            raise DriverError(f"{self.resource}: refusing to switch the TEC output on before its mode, drive "
                              f"and limits are configured and verified (configure())")
        if not on:
            self._output_expected = False
        self._send(self.dialect.output_on if on else self.dialect.output_off)
        if self.output_on() != bool(on):
            state = "on" if on else "off"
            raise DriverError(f"{self.resource}: output was switched {state} but reads back otherwise")
        self._output_expected = bool(on)
        self._history.clear()

    def make_safe(self, attempts: int = 5, backoff_s: float = 0.1) -> bool:
        """Turn the output off and check it; True if it reads back off. Never raises.

        Each attempt flushes the link, sends the off command and reads the output state;
        failures are logged and retried after ``backoff_s``, doubling. A KeyboardInterrupt
        during it is held back until it is done, then raised.
        """
        self._output_expected = False
        interrupted: BaseException | None = None
        delay = backoff_s
        try:
            for attempt in range(1, attempts + 1):
                try:
                    self._flush()
                    self._send_once(self.dialect.output_off)
                    if not self.dialect.parse_bool(self.transport.query(self.dialect.get_output)):
                        if attempt > 1:
                            self._incident("tec_safe_retry", {"attempts": attempt})
                        return True
                    log.warning("make_safe: %s: output still reads on (attempt %d)", self.resource, attempt)
                except KeyboardInterrupt as exc:
                    interrupted = exc
                except Exception as exc:  # a safety path must survive any failure below it
                    log.warning("make_safe: could not turn the TEC output off (attempt %d): %s", attempt, exc)
                if attempt < attempts:
                    try:
                        self.sleep(delay)
                    except KeyboardInterrupt as exc:
                        interrupted = exc
                    delay *= 2
            log.error("make_safe: %s: the TEC output could not be verified off: the heater may still be on",
                      self.resource)
            return False
        finally:
            if interrupted is not None:
                raise interrupted

    def close(self) -> None:
        """Return the instrument to front-panel control (if the dialect can) and close."""
        try:
            if self.dialect.local is not None:
                self.transport.write(self.dialect.local)
        except Exception as exc:
            log.warning("close: %s: %s failed: %s", self.resource, self.dialect.local, exc)
        finally:
            self.transport.close()

    def __enter__(self) -> TECController:
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.make_safe()
        finally:
            self.close()

    def take_incidents(self) -> list[tuple[str, dict]]:
        """Retries, resyncs and unverifiable settings survived since the last call."""
        out, self._incidents = self._incidents, []
        return out

    # -- protocol ------------------------------------------------------------------------
    def _incident(self, kind: str, detail: dict) -> None:
        log.info("%s: %s %s", self.resource, kind, detail)
        self._incidents.append((kind, detail))

    def _ask_text(self, command: str) -> str:
        return self._query(command, lambda reply: reply.strip().upper())

    def _query(self, command: str, parse):
        return self._exchange(command, lambda: parse(self.transport.query(command)))

    def _send(self, command: str) -> None:
        self._exchange(command, lambda: self._send_once(command))

    def _drain_errors(self, max_reads: int = 10) -> None:
        """Read the instrument's error queue until it is empty, so that the check after the
        next write reports that write's error only (a trip queues one by itself)."""
        d = self.dialect
        for _ in range(max_reads):
            reply = self.transport.query(d.error_query)
            if d.error_ok(reply):
                return
            self._incident("tec_instrument_error", {"error_query": d.error_query, "reply": reply})

    def _send_once(self, command: str) -> None:
        d = self.dialect
        if d.error_query is not None:
            self._drain_errors()
            reply = self.transport.query(f"{command};{d.error_query}")
            if not d.error_ok(reply):
                raise _Refused(f"{self.resource}: {command!r} was refused: {d.error_query} -> {reply!r}")
        elif d.ack is not None:
            reply = self.transport.query(command)
            if reply != d.ack:
                raise DriverError(f"{command!r} was answered {reply!r}, expected {d.ack!r}")
        else:
            self.transport.write(command)

    def _exchange(self, command: str, once):
        last: DriverError | None = None
        for attempt in range(self.retries + 1):
            try:
                result = once()
            except _Refused as exc:
                raise DriverError(str(exc)) from None
            except DriverError as exc:
                last = exc
                if attempt < self.retries:
                    self._resync()
                continue
            if attempt:
                self._incident("tec_retry", {"command": command, "attempts": attempt + 1, "error": str(last)})
            return result
        raise CommError(f"{self.resource}: no valid reply to {command!r} after {self.retries + 1} attempts "
                        f"(resynchronised in between): {last}")

    def _flush(self) -> None:
        try:
            self.transport.flush()
        except DriverError as exc:
            log.warning("%s: flush failed: %s", self.resource, exc)

    def _resync(self, max_reads: int = 8) -> bool:
        """Flush, then ``*IDN?`` and drop replies until the identity comes back."""
        self._flush()
        try:
            self.transport.write(self.dialect.identify)
            for _ in range(max_reads):
                reply = self.transport.read().strip()
                if reply == self.identity or (self.identity is None and self.dialect.identity_matches(reply)):
                    return True
        except DriverError as exc:
            log.warning("%s: resync failed: %s", self.resource, exc)
        return False


class _Refused(DriverError):
    """The instrument understood a command and refused it: not retried."""
