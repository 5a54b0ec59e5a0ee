"""NI-DAQmx analog input, continuous hardware-timed sampling, read through the stream reader.

Follows NI's nidaqmx-python examples ``examples/analog_in/cont_voltage_acq_int_clk.py``
(``Task``, ``ai_channels.add_ai_voltage_chan``, ``timing.cfg_samp_clk_timing`` with
``AcquisitionType.CONTINUOUS``) and reads with
``nidaqmx.stream_readers.AnalogSingleChannelReader.read_many_sample`` into a preallocated
float64 array, which avoids the list conversion of ``Task.read``.

What the real library does, and this class handles (nidaqmx-python ``nidaqmx/errors.py``):

* every call can raise; ``nidaqmx.errors.Error`` is the base of ``DaqError`` (with
  ``error_code``, e.g. ``DaqReadError``) and of ``DaqNotFoundError`` (the NI-DAQmx driver is
  not installed, raised by ``Task()`` itself). All of them, ``Task()`` included, become
  `DriverError` naming the channel (and the code);
* the device coerces the sample clock to a rate its timebase can divide: the rate actually
  used is read back from ``task.timing.samp_clk_rate`` and is what `sample_rate_hz` reports;
* a program that reads too slowly gets error -200279 (samples overwritten in the buffer:
  overflow) and a read that waits longer than ``timeout`` gets -200284: both end the
  acquisition with a message that says so.

The task is created and configured when the object is constructed (so a missing driver, a
wrong channel or a refused rate fails at rig build, before any run starts, and the coerced
rate is known before the run file is described); ``start()`` starts sampling.

``nidaqmx`` is an optional dependency (``pip install 'fpse-lab[hardware]'``), imported only
when an `NIDAQAnalogInput` is constructed, and the rest of the package works without it.
"""

from __future__ import annotations

import importlib

import numpy as np

from drivers.daq.base import AnalogInputBase, check_count, check_range, check_rate
from drivers.errors import ConfigError, DriverError

#: setup names -> names in ``nidaqmx.constants.TerminalConfiguration`` (nidaqmx >= 0.7 spells
#: them DIFF / PSEUDO_DIFF; older releases DIFFERENTIAL / PSEUDODIFFERENTIAL; both are tried)
TERMINAL_CONFIGS = {
    "rse": ("RSE",),
    "nrse": ("NRSE",),
    "differential": ("DIFF", "DIFFERENTIAL"),
    "pseudo_differential": ("PSEUDO_DIFF", "PSEUDODIFFERENTIAL"),
    "default": ("DEFAULT",),
}
#: DAQmx error codes with a message a user can act on
ERROR_HINTS = {
    -200279: "the program fell behind the device and samples were overwritten in the buffer (overflow)",
    -200284: "the requested samples did not arrive within the read timeout",
}


def _import_nidaqmx():
    try:
        nidaqmx = importlib.import_module("nidaqmx")
        constants = importlib.import_module("nidaqmx.constants")
        readers = importlib.import_module("nidaqmx.stream_readers")
        errors = importlib.import_module("nidaqmx.errors")
    except ImportError as exc:
        raise DriverError("nidaqmx is not installed: pip install 'fpse-lab[hardware]'") from exc
    return nidaqmx, constants, readers, errors


class NIDAQAnalogInput(AnalogInputBase):
    """One NI-DAQmx voltage channel sampled continuously by the device clock.

    Parameters
    ----------
    channel : str
        Physical channel, e.g. ``"Dev1/ai0"``.
    sample_rate_hz : float
        Requested sample clock rate; the device may coerce it (`sample_rate_hz` is the rate
        read back, `requested_rate_hz` the one asked for).
    range_v : (float, float)
        (min_val, max_val) passed to ``add_ai_voltage_chan``; the device picks the smallest
        gain range that covers it. Default 0-5 V, the Philtec probe's output.
    terminal_config : str
        ``"rse"``, ``"nrse"``, ``"differential"``, ``"pseudo_differential"`` or ``"default"``.
    buffer_s : float
        Host buffer length in seconds (``samps_per_chan`` of the continuous task).
    timeout_s : float
        How long ``read`` waits for the requested samples.

    Raises
    ------
    ConfigError
        A bad argument. DriverError: nidaqmx missing, or any NI-DAQmx error.
    """

    def __init__(
        self,
        channel: str,
        sample_rate_hz: float,
        range_v: tuple[float, float] = (0.0, 5.0),
        terminal_config: str = "differential",
        buffer_s: float = 10.0,
        timeout_s: float = 10.0,
    ) -> None:
        key = str(terminal_config).lower()
        if key not in TERMINAL_CONFIGS:
            raise ConfigError(f"terminal_config must be one of {list(TERMINAL_CONFIGS)}, got {terminal_config!r}")
        if not buffer_s > 0 or not timeout_s > 0:
            raise ConfigError(f"buffer_s and timeout_s must be > 0, got {buffer_s!r}, {timeout_s!r}")
        self.channel = str(channel)
        self.requested_rate_hz = check_rate(sample_rate_hz)
        self.sample_rate_hz = self.requested_rate_hz
        self.range_v = check_range(range_v)
        self.terminal_config = key
        self.buffer_samples = max(int(round(buffer_s * self.requested_rate_hz)), 2)
        self.timeout_s = float(timeout_s)
        nidaqmx, constants, readers, errors = _import_nidaqmx()
        self._error = getattr(errors, "Error", Exception)
        self._task = None
        self._reader = None
        self._running = False
        task = self._call("create the task", nidaqmx.Task)
        try:
            terminal = self._call("look up the terminal configuration",
                                  lambda: self._terminal(constants.TerminalConfiguration))
            self._call("add the voltage channel", lambda: task.ai_channels.add_ai_voltage_chan(
                self.channel, terminal_config=terminal, min_val=self.range_v[0], max_val=self.range_v[1]))
            self._call("configure the sample clock", lambda: task.timing.cfg_samp_clk_timing(
                self.requested_rate_hz, sample_mode=constants.AcquisitionType.CONTINUOUS,
                samps_per_chan=self.buffer_samples))
            actual = float(self._call("read back the sample clock rate", lambda: task.timing.samp_clk_rate))
            self.sample_rate_hz = check_rate(actual)
            self._reader = self._call("create the stream reader",
                                      lambda: readers.AnalogSingleChannelReader(task.in_stream))
        except BaseException:
            self._close_task(task)
            raise
        self._task = task

    @property
    def identity(self) -> dict:
        """What the run file records about this input."""
        return {"backend": "nidaqmx", "channel": self.channel, "requested_rate_hz": self.requested_rate_hz,
                "sample_rate_hz": self.sample_rate_hz, "range_v": list(self.range_v),
                "terminal_config": self.terminal_config}

    def start(self) -> None:
        """Start the continuous acquisition."""
        if self._task is None:
            raise DriverError(f"NI-DAQmx {self.channel}: start() after close()")
        self._call("start the task", self._task.start)
        self._running = True

    def read(self, n: int) -> np.ndarray:
        """The next ``n`` samples in volts; waits up to ``timeout_s`` for them."""
        n = check_count(n)
        if not self._running:
            raise DriverError(f"NI-DAQmx {self.channel}: read() before start()")
        data = np.zeros(n, dtype=np.float64)
        if n == 0:
            return data
        got = self._call(f"read {n} samples", lambda: self._reader.read_many_sample(
            data, number_of_samples_per_channel=n, timeout=self.timeout_s))
        if got is not None and got != n:
            raise DriverError(f"NI-DAQmx {self.channel}: asked for {n} samples, got {got}")
        return data

    def close(self) -> None:
        """Stop and release the task (safe to call twice)."""
        task, self._task, self._reader, self._running = self._task, None, None, False
        if task is not None:
            self._close_task(task)

    def _close_task(self, task) -> None:
        try:
            self._call("stop the task", task.stop)
        finally:
            self._call("close the task", task.close)

    def _call(self, what: str, fn):
        try:
            return fn()
        except DriverError:
            raise
        except self._error as exc:
            code = getattr(exc, "error_code", None)
            hint = ERROR_HINTS.get(code)
            tag = f" (DAQmx {code})" if code is not None else ""
            text = f"{hint}{tag}: {exc}" if hint else f"{exc}{tag}"
            raise DriverError(f"NI-DAQmx {self.channel}: cannot {what}: {text}") from exc

    def _terminal(self, enum):
        for name in TERMINAL_CONFIGS[self.terminal_config]:
            if hasattr(enum, name):
                return getattr(enum, name)
        raise DriverError(f"this nidaqmx has no TerminalConfiguration for {self.terminal_config!r}")
