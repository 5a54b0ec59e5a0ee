"""The TEC controller from the command line: read it, set it, switch it off, find it.

``tec_read`` / ``tec_set`` / ``tec_off`` open the controller a setup names (the lab's, or the
simulated one for ``tec.backend: sim``), check its identity, and return a `TecReading`;
``tec_list`` lists the VISA resources and serial ports with their ``*IDN?``. Every refusal
(a setpoint outside the setup's limits or within the margin of the trip, a heater on a
controller without heat-only drive) is raised before anything is sent to the instrument.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

from drivers.errors import DriverError, TecFault
from drivers.tec import DIALECTS
from drivers.tec.dialect import FAULT_FLAGS
from drivers.tec.transport import LoopbackTransport

from ..acquire.rig import _emulator, configure_tec, tec_controller, tec_transport, visa_library
from ..errors import UserError
from ..setupfile import load_setup


@dataclass(frozen=True)
class TecReading:
    """One reading of a TEC controller, as ``fpse-lab tec read`` prints it.

    Attributes
    ----------
    temperature_c : float or None
        The hot end, C; None when the sensor is faulted (its flag is in ``condition``).
    setpoint_c : float
    output_on : bool
    current_a, voltage_v : float
        The output's current (A) and voltage (V).
    mode : str
        The control mode (``T``: constant temperature).
    condition : tuple of str
        The condition register decoded (``sensor_open``, ``output_on``, ...).
    identity, serial, dialect, resource : str
        ``*IDN?``, the serial number in it, the command set, where it was reached.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> r = fl.tec_read("configs/config2.yaml")
    >>> r.dialect, r.mode, round(r.temperature_c), "output_on" in r.condition
    ('arroyo', 'T', 315, True)
    """

    temperature_c: float | None
    setpoint_c: float
    output_on: bool
    current_a: float
    voltage_v: float
    mode: str
    condition: tuple[str, ...]
    identity: str
    serial: str
    dialect: str
    resource: str

    def to_dict(self) -> dict:
        return {"temperature_c": self.temperature_c, "setpoint_c": self.setpoint_c, "output_on": self.output_on,
                "current_a": self.current_a, "voltage_v": self.voltage_v, "mode": self.mode,
                "condition": list(self.condition), "identity": self.identity, "serial": self.serial,
                "dialect": self.dialect, "resource": self.resource}

    def text(self) -> str:
        temperature = "FAULT (no reading)" if self.temperature_c is None else f"{self.temperature_c:.2f} C"
        return "\n".join([
            f"{self.identity} (serial {self.serial or '?'}, {self.dialect} at {self.resource})",
            f"temperature  {temperature}    setpoint {self.setpoint_c:.2f} C",
            f"output       {'on' if self.output_on else 'off'}    current {self.current_a:.3f} A    "
            f"voltage {self.voltage_v:.3f} V",
            f"mode         {self.mode}    condition: {', '.join(self.condition) or 'none'}",
        ])


def _open(setup_path: str | Path, setpoint_c: float | None = None, drive: bool = False):
    setup, _ = load_setup(setup_path)
    base_dir = Path(setup_path).parent
    tec = setup.tec
    if setpoint_c is not None:  # refused before anything is opened or sent
        tec_controller(setup, None).check_setpoint(setpoint_c)
    if drive and tec.load == "heater" and DIALECTS[tec.dialect].heat_only is None:
        raise UserError(f"{setup_path}: tec.load is 'heater' and the {tec.dialect} dialect cannot drive it "
                        f"safely: {DIALECTS[tec.dialect].heat_only_refusal}")
    transport = LoopbackTransport(_emulator(setup, time.monotonic)) if tec.backend == "sim" \
        else tec_transport(setup, base_dir)
    controller = tec_controller(setup, transport)
    try:
        controller.connect()
    except BaseException:
        controller.close()
        raise
    return setup, controller


def _reading(tec) -> TecReading:
    state = tec.read()
    info = tec.identity_info
    return TecReading(None if math.isnan(state.temperature_c) else state.temperature_c, state.setpoint_c,
                      state.output_on, state.current_a, state.voltage_v, state.mode, state.condition,
                      info["identity"], info["serial"], info["dialect"], info["resource"])


def tec_read(setup_path: str | Path) -> TecReading:
    """Read the TEC controller a setup names; nothing is changed on it.

    Parameters
    ----------
    setup_path : str or Path
        The setup file.

    Returns
    -------
    TecReading

    Raises
    ------
    UserError
        A bad setup. DriverError: the instrument cannot be reached, or is not the setup's.

    Examples
    --------
    >>> import fpse_lab as fl                                   # doctest: +SKIP
    >>> fl.tec_read("configs/config2.yaml").temperature_c        # doctest: +SKIP
    315.01
    """
    _, tec = _open(setup_path)
    try:
        return _reading(tec)
    finally:
        tec.close()


def tec_set(setup_path: str | Path, temperature_c: float, on: bool = False) -> TecReading:
    """Program mode, drive, limits, sensor constants and the setpoint, and verify them.

    Parameters
    ----------
    setup_path : str or Path
        The setup file.
    temperature_c : float
        The new setpoint, C: refused (nothing sent) outside the setup's limits or within
        ``tec.setpoint_margin_c`` of ``limits.max_c``.
    on : bool
        Switch the output on afterwards (otherwise its state is left as it was).

    Returns
    -------
    TecReading
        A reading after the change.

    Raises
    ------
    LimitError
        The setpoint is refused. TecFault: the instrument reports a fault (its flags).
        DriverError: a setting did not read back. UserError: a bad setup.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> fl.tec_set("configs/config2.yaml", 300.0).setpoint_c
    300.0
    >>> fl.tec_set("configs/config2.yaml", 348.0)
    Traceback (most recent call last):
    ...
    drivers.errors.LimitError: setpoint 348 C is within 5 C (tec.setpoint_margin_c) of the high-temperature trip max_c = 350 C
    """
    setup, tec = _open(setup_path, setpoint_c=temperature_c, drive=True)
    try:
        before = tec.read()
        faults = [f for f in before.condition if f in FAULT_FLAGS]
        if math.isnan(before.temperature_c) and not faults:
            faults = ["sensor_open"]
        if faults:
            raise TecFault(f"{tec.resource}: refused: the controller reports {', '.join(faults)}", tuple(faults))
        configure_tec(setup, tec)
        tec.set_setpoint_c(temperature_c)
        if on:
            tec.output(True)
        return _reading(tec)
    finally:
        tec.close()


def tec_off(setup_path: str | Path) -> TecReading:
    """Switch the TEC output off and check that it reads back off.

    Parameters
    ----------
    setup_path : str or Path
        The setup file naming the controller.

    Returns
    -------
    TecReading
        A reading after switching off.

    Raises
    ------
    DriverError
        The output could not be verified off: the heater may still be on.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> fl.tec_off("configs/config2.yaml").output_on
    False
    """
    _, tec = _open(setup_path)
    try:
        if not tec.make_safe():
            raise DriverError(f"{tec.resource}: the TEC output could not be verified off: the heater may still be on")
        return _reading(tec)
    finally:
        tec.close()


def tec_list(visa_library_spec: str | None = None, timeout_ms: int = 300) -> list[dict]:
    """The VISA resources and serial ports found, with their ``*IDN?`` where they answer.

    Without a VISA library (neither NI-VISA nor pyvisa-py installed, and none given) the
    serial ports are asked directly, with each dialect's baud rate and terminators.

    Parameters
    ----------
    visa_library_spec : str, optional
        The VISA backend (``"@py"``, ``"file.yaml@sim"``); default: the system's, if any.
    timeout_ms : int
        How long each resource may take to answer.

    Returns
    -------
    list of dict
        ``{"resource", "identity", "dialect", "via"}`` each (``identity`` None when it did not
        answer; ``dialect`` the dialect whose identity pattern it matches, or None; ``via``
        ``"visa"`` or ``"serial"``).

    Raises
    ------
    DriverError
        ``visa_library_spec`` was given and cannot be opened.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> from drivers.tec.transport import pyvisa_sim_library
    >>> [(r["resource"], r["dialect"]) for r in fl.tec_list(pyvisa_sim_library("arroyo"))][:2]
    [('ASRL1::INSTR', 'arroyo'), ('ASRL2::INSTR', 'arroyo')]
    """
    import pyvisa
    from serial.tools import list_ports

    found: list[dict] = []
    try:
        rm = pyvisa.ResourceManager(visa_library(visa_library_spec) or "")
    except (OSError, ValueError, pyvisa.errors.Error) as exc:
        if visa_library_spec:
            raise DriverError(f"cannot open the VISA library {visa_library_spec!r}: {exc}") from exc
        rm = None  # no VISA on this machine: ask the serial ports directly
    names: list[str] = []
    if rm is not None:
        try:
            names = list(rm.list_resources())
        except pyvisa.errors.Error:
            names = []
    ports = [] if visa_library_spec and visa_library_spec.endswith("@sim") else [p.device for p in list_ports.comports()]
    for name in names:
        found.append({**_probe_visa(rm, name, timeout_ms), "via": "visa"})
    for port in ports:
        if not any(port in item["resource"] for item in found):
            found.append({**_probe_serial(port, timeout_ms), "via": "serial"})
    if rm is not None:
        rm.close()
    return found


def _probe_serial(port: str, timeout_ms: int) -> dict:
    """``*IDN?`` on a serial port with each dialect's baud rate and terminators (no VISA)."""
    from drivers.tec.transport import SerialTransport

    last = None
    for dialect in DIALECTS.values():
        try:
            link = SerialTransport(port, baud_rate=dialect.baud_rate, read_termination=dialect.read_termination,
                                   write_termination=dialect.write_termination, timeout_s=timeout_ms / 1000)
        except DriverError:
            break  # the port cannot be opened at all
        try:
            identity = link.query("*IDN?").strip()
        except DriverError:
            continue
        finally:
            link.close()
        last = identity or last
        match = next((d.name for d in DIALECTS.values() if d.identity_matches(identity)), None)
        if match is not None:
            return {"resource": port, "identity": identity, "dialect": match}
    return {"resource": port, "identity": last, "dialect": None}


def _probe_visa(rm, name: str, timeout_ms: int) -> dict:
    """``*IDN?`` with each dialect's terminators (and baud rate, for a serial resource) until
    an identity a dialect recognises comes back; else the last reply, if any."""
    serial = name.upper().startswith("ASRL")
    last = None
    for dialect in DIALECTS.values():
        try:
            res = rm.open_resource(name, read_termination="\n", write_termination=dialect.write_termination,
                                   timeout=timeout_ms)
            try:
                if serial:
                    res.baud_rate = dialect.baud_rate
                identity = res.query("*IDN?").strip()
            finally:
                res.close()
        except Exception:
            continue
        last = identity or last
        match = next((d.name for d in DIALECTS.values() if d.identity_matches(identity)), None)
        if match is not None:
            return {"resource": name, "identity": identity, "dialect": match}
    return {"resource": name, "identity": last, "dialect": None}
