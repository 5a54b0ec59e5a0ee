"""Message transports for instrument dialects: VISA, a serial port, an in-process emulator.

A transport moves whole messages (strings without terminators); it knows nothing of the
instrument. ``write`` sends, ``read`` returns the next reply, ``query`` is write then read,
``flush`` discards whatever input is waiting (stale or late replies) so that the next read
is the answer to the next query. Every failure (timeout, closed port, VISA error) is raised
as `DriverError` naming the resource, so callers handle one exception type whatever the
backend.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Protocol

from drivers.errors import ConfigError, DriverError

SIMS_DIR = Path(__file__).resolve().parent.parent / "sims"


class Transport(Protocol):
    def write(self, message: str) -> None: ...

    def read(self) -> str: ...

    def query(self, message: str) -> str: ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


class Emulator(Protocol):
    """An in-process instrument: ``handle(message)`` returns its replies (None: no reply;
    a list: several, e.g. a late reply followed by the current one)."""

    def handle(self, command: str) -> str | list[str] | None: ...


def pyvisa_sim_library(name: str) -> str:
    """The ``visa_library`` string for a device file in ``drivers/sims`` (e.g. ``"arroyo"``)."""
    path = SIMS_DIR / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in SIMS_DIR.glob("*.yaml"))
        raise ConfigError(f"no pyvisa-sim device file {path.name!r}; known: {known}")
    return f"{path}@sim"


class _QueryMixin:
    def query(self, message: str) -> str:
        self.write(message)
        return self.read()


class VisaTransport(_QueryMixin):
    """A pyvisa resource (GPIB, USB-TMC, ASRL, TCPIP).

    ``visa_library`` selects the VISA backend: None for the system default (NI-VISA or
    pyvisa-py), ``"path/to/device.yaml@sim"`` for pyvisa-sim (see `pyvisa_sim_library`).
    ``baud_rate`` applies to serial (ASRL) resources only.
    """

    def __init__(
        self,
        resource_name: str,
        visa_library: str | None = None,
        baud_rate: int | None = None,
        read_termination: str = "\n",
        write_termination: str = "\n",
        timeout_ms: int = 2000,
    ) -> None:
        import pyvisa

        self.resource_name = resource_name
        self.timeout_ms = int(timeout_ms)
        self._errors = (pyvisa.errors.Error, OSError, ValueError, NotImplementedError)
        try:
            self._rm = pyvisa.ResourceManager(visa_library or "")
            self._res = self._rm.open_resource(
                resource_name,
                read_termination=read_termination,
                write_termination=write_termination,
                timeout=timeout_ms,
            )
            if baud_rate is not None:
                self._res.baud_rate = baud_rate
        except self._errors as exc:
            raise DriverError(f"cannot open VISA resource {resource_name!r}: {exc}") from exc

    def write(self, message: str) -> None:
        try:
            self._res.write(message)
        except self._errors as exc:
            raise DriverError(f"{self.resource_name}: writing {message!r} failed: {exc}") from exc

    def read(self) -> str:
        try:
            return self._res.read().strip()
        except self._errors as exc:
            raise DriverError(f"{self.resource_name}: no reply ({exc})") from exc

    def flush(self, max_messages: int = 16) -> None:
        """Read and drop waiting replies (short timeout), at most ``max_messages``."""
        try:
            self._res.timeout = min(self.timeout_ms, 50)
            for _ in range(max_messages):
                self._res.read()
        except self._errors:
            pass
        finally:
            try:
                self._res.timeout = self.timeout_ms
            except self._errors:
                pass

    def close(self) -> None:
        try:
            self._res.close()
            self._rm.close()
        except self._errors as exc:
            raise DriverError(f"{self.resource_name}: close failed: {exc}") from exc


class SerialTransport(_QueryMixin):
    """A pyserial port; ``port`` may be a device name or a ``serial_for_url`` URL."""

    def __init__(
        self,
        port: str,
        baud_rate: int = 9600,
        read_termination: str = "\n",
        write_termination: str = "\n",
        timeout_s: float = 2.0,
        encoding: str = "ascii",
    ) -> None:
        import serial

        if not read_termination:
            raise ConfigError("read_termination must not be empty")
        self.port = port
        self._read_eol = read_termination.encode(encoding)
        self._write_eol = write_termination.encode(encoding)
        self._encoding = encoding
        self._errors = (serial.SerialException, OSError)
        try:
            self.serial = serial.serial_for_url(port, baudrate=baud_rate, timeout=timeout_s)
        except (serial.SerialException, ValueError) as exc:
            raise DriverError(f"cannot open serial port {port!r}: {exc}") from exc

    def write(self, message: str) -> None:
        try:
            self.serial.write(message.encode(self._encoding) + self._write_eol)
            self.serial.flush()
        except self._errors as exc:
            raise DriverError(f"{self.port}: writing {message!r} failed: {exc}") from exc

    def read(self) -> str:
        try:
            line = self.serial.read_until(self._read_eol)
        except self._errors as exc:
            raise DriverError(f"{self.port}: read failed: {exc}") from exc
        if not line.endswith(self._read_eol):
            raise DriverError(f"{self.port}: no reply (timed out, got {line!r})")
        try:
            return line[: -len(self._read_eol)].decode(self._encoding).strip()
        except UnicodeDecodeError:
            raise DriverError(f"{self.port}: garbled reply {line!r}") from None

    def flush(self) -> None:
        """Drop whatever input is waiting."""
        try:
            self.serial.reset_input_buffer()
        except self._errors as exc:
            raise DriverError(f"{self.port}: flush failed: {exc}") from exc

    def close(self) -> None:
        self.serial.close()


class LoopbackTransport(_QueryMixin):
    """Messages go straight to an in-process emulator's ``handle`` and back.

    Replies queue up as they would in an instrument's output buffer; ``read`` with nothing
    queued behaves like a timeout. After ``close`` every call fails, as on a dead port.
    """

    def __init__(self, emulator: Emulator) -> None:
        self.emulator = emulator
        self._replies: deque[str] = deque()
        self._closed = False

    def write(self, message: str) -> None:
        self._check_open()
        reply = self.emulator.handle(message)
        if isinstance(reply, str):
            self._replies.append(reply)
        elif reply is not None:
            self._replies.extend(reply)

    def read(self) -> str:
        self._check_open()
        if not self._replies:
            raise DriverError("emulator: no reply (timed out)")
        return self._replies.popleft()

    def flush(self) -> None:
        self._check_open()
        self._replies.clear()

    def close(self) -> None:
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise DriverError("emulator transport is closed")
