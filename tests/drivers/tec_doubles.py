"""Test doubles for the TEC driver tests: a fake clock, a transport that records what was sent,
and a controller wired to an emulator."""

"""Shared helpers for the driver tests: a settable clock, a recording transport, a controller."""

from drivers.tec import TECController, TECEmulator
from drivers.tec.transport import LoopbackTransport


class FakeClock:
    """Simulated time in seconds; tests move it forward explicitly."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class RecordingTransport(LoopbackTransport):
    """A loopback transport that keeps every message sent, in order."""

    def __init__(self, emulator) -> None:
        super().__init__(emulator)
        self.sent: list[str] = []

    def write(self, message: str) -> None:
        self.sent.append(message)
        super().write(message)


def make_controller(dialect, clock, emulator_dialect=None, connect=True, configure=None, controller_kw=None, **emu_kw):
    """An emulator, a recording transport and a controller on it (connected; configured if
    ``configure`` is a dict of `TECController.configure` arguments)."""
    emulator = TECEmulator(emulator_dialect or dialect, clock, **emu_kw)
    transport = RecordingTransport(emulator)
    tec = TECController(dialect, transport, clock=clock, sleep=lambda s: None, **(controller_kw or {}))
    if connect:
        tec.connect()
    if configure is not None:
        tec.configure(**configure)
    transport.sent.clear()
    return tec, transport, emulator


