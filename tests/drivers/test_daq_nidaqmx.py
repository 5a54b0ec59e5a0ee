"""NIDAQAnalogInput against a fake ``nidaqmx`` that fails the ways the real library does:
``Task()`` raising (DaqNotFoundError when the driver is missing), coerced sample rates,
-200279 (the reader fell behind: samples overwritten) and -200284 (read timeout)."""

import enum
import sys
import types

import numpy as np
import pytest

from drivers.daq.nidaqmx import NIDAQAnalogInput
from drivers.errors import ConfigError, DriverError


def make_fake_nidaqmx(calls, terminal_names=("RSE", "NRSE", "DIFF", "PSEUDO_DIFF", "DEFAULT"), *,
                      timebase_hz=20e6, buffer_samples=None):
    """A fake nidaqmx: the error classes and behaviour of nidaqmx-python's.

    The sample clock divides ``timebase_hz``
    by an integer (rates are coerced, as on M/X-series). Reads come from a clock the test
    advances (``fake.now``): asking for more than has been acquired waits ``timeout`` and
    raises -200284; falling more than ``buffer_samples`` behind raises -200279.
    """
    errors = types.ModuleType("nidaqmx.errors")

    class Error(Exception):
        pass

    class DaqNotFoundError(Error):
        pass

    class DaqError(Error):
        def __init__(self, message, error_code):
            super().__init__(message)
            self.error_code = error_code

    class DaqReadError(DaqError):
        pass

    errors.Error, errors.DaqError, errors.DaqReadError, errors.DaqNotFoundError = Error, DaqError, DaqReadError, DaqNotFoundError
    constants = types.ModuleType("nidaqmx.constants")
    constants.AcquisitionType = enum.Enum("AcquisitionType", {"FINITE": 10178, "CONTINUOUS": 10123})
    constants.TerminalConfiguration = enum.Enum("TerminalConfiguration",
                                                {name: i for i, name in enumerate(terminal_names)})
    state = types.SimpleNamespace(now=0.0, rate=None, buffer=None, read=0)

    class Channels:
        def add_ai_voltage_chan(self, *args, **kwargs):
            calls.append(("add_ai_voltage_chan", args, kwargs))
            if not str(args[0]).startswith("Dev1/"):
                raise DaqError(f"Device identifier is invalid: {args[0]}", -200220)

    class Timing:
        def cfg_samp_clk_timing(self, rate, **kwargs):
            calls.append(("cfg_samp_clk_timing", (rate,), kwargs))
            state.rate = timebase_hz / round(timebase_hz / rate)
            state.buffer = buffer_samples or kwargs["samps_per_chan"]

        @property
        def samp_clk_rate(self):
            return state.rate

    class Task:
        def __init__(self):
            calls.append(("Task",))
            self.ai_channels, self.timing, self.in_stream = Channels(), Timing(), object()

        def start(self):
            calls.append(("start",))

        def stop(self):
            calls.append(("stop",))

        def close(self):
            calls.append(("close",))

    class AnalogSingleChannelReader:
        def __init__(self, stream):
            calls.append(("reader", stream))

        def read_many_sample(self, data, number_of_samples_per_channel, timeout):
            n = number_of_samples_per_channel
            calls.append(("read_many_sample", n, timeout))
            acquired = int(state.now * state.rate)
            if acquired - state.read > state.buffer:
                raise DaqReadError("The application is not able to keep up with the hardware acquisition.", -200279)
            if state.read + n > acquired + timeout * state.rate:
                raise DaqReadError("Some or all of the samples requested have not yet been acquired.", -200284)
            data[:] = state.read + np.arange(n)
            state.read += n
            return n

    readers = types.ModuleType("nidaqmx.stream_readers")
    readers.AnalogSingleChannelReader = AnalogSingleChannelReader
    root = types.ModuleType("nidaqmx")
    root.Task, root.constants, root.stream_readers, root.errors = Task, constants, readers, errors
    modules = {"nidaqmx": root, "nidaqmx.constants": constants, "nidaqmx.stream_readers": readers,
               "nidaqmx.errors": errors}
    return modules, state


def install(monkeypatch, **kw):
    calls = []
    modules, state = make_fake_nidaqmx(calls, **kw)
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    return calls, state, modules


def test_continuous_task_configuration_coerced_rate_and_reads(monkeypatch):
    calls, state, modules = install(monkeypatch)
    constants = modules["nidaqmx.constants"]
    ai = NIDAQAnalogInput("Dev1/ai3", 3000.0, terminal_config="differential", buffer_s=10.0, timeout_s=3.0)
    assert calls[0] == ("Task",)
    assert calls[1] == ("add_ai_voltage_chan", ("Dev1/ai3",),
                        {"terminal_config": constants.TerminalConfiguration.DIFF, "min_val": 0.0, "max_val": 5.0})
    assert calls[2] == ("cfg_samp_clk_timing", (3000.0,),
                        {"sample_mode": constants.AcquisitionType.CONTINUOUS, "samps_per_chan": 30000})
    assert ai.requested_rate_hz == 3000.0 and ai.sample_rate_hz == pytest.approx(20e6 / 6667)  # 2999.85 Hz
    assert ai.identity["sample_rate_hz"] == ai.sample_rate_hz and ai.identity["terminal_config"] == "differential"
    ai.start()
    state.now = 1.0
    first, second = ai.read(5), ai.read(3)
    assert first.dtype == np.float64
    np.testing.assert_array_equal(np.concatenate([first, second]), np.arange(8))
    assert calls[-1] == ("read_many_sample", 3, 3.0)
    ai.close()
    assert calls[-2:] == [("stop",), ("close",)]
    ai.close()  # idempotent


def test_falling_behind_is_the_overflow_error_and_a_late_device_a_timeout(monkeypatch):
    _, state, _ = install(monkeypatch, buffer_samples=1000)
    with NIDAQAnalogInput("Dev1/ai0", 1000.0, timeout_s=0.5) as ai:
        with pytest.raises(DriverError, match=r"Dev1/ai0: cannot read 1000 samples: the requested samples did not "
                                              r"arrive within the read timeout \(DAQmx -200284\)"):
            ai.read(1000)
        state.now = 2.5  # 2500 samples acquired, 1000 fit in the buffer
        with pytest.raises(DriverError, match=r"fell behind .* overwritten in the buffer \(overflow\) \(DAQmx -200279\)"):
            ai.read(100)


def test_every_call_is_mapped_task_included(monkeypatch):
    install(monkeypatch)
    with pytest.raises(DriverError, match=r"NI-DAQmx Dev2/ai0: cannot add the voltage channel: Device identifier is "
                                          r"invalid: Dev2/ai0 \(DAQmx -200220\)"):
        NIDAQAnalogInput("Dev2/ai0", 1000.0)
    _, _, modules = install(monkeypatch)
    not_found = modules["nidaqmx.errors"].DaqNotFoundError("NI-DAQmx not installed")
    monkeypatch.setattr(modules["nidaqmx"], "Task", lambda: (_ for _ in ()).throw(not_found))
    with pytest.raises(DriverError, match="cannot create the task: NI-DAQmx not installed"):
        NIDAQAnalogInput("Dev1/ai0", 1000.0)


def test_old_nidaqmx_enum_names(monkeypatch):
    calls, _, _ = install(monkeypatch, terminal_names=("RSE", "NRSE", "DIFFERENTIAL", "PSEUDODIFFERENTIAL", "DEFAULT"))
    NIDAQAnalogInput("Dev1/ai0", 1000.0, terminal_config="pseudo_differential")
    assert calls[1][2]["terminal_config"].name == "PSEUDODIFFERENTIAL"


def test_missing_nidaqmx_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # makes `import nidaqmx` fail
    with pytest.raises(DriverError) as err:
        NIDAQAnalogInput("Dev1/ai0", 1000.0)
    assert str(err.value) == "nidaqmx is not installed: pip install 'fpse-lab[hardware]'"


def test_argument_validation(monkeypatch):
    install(monkeypatch)
    with pytest.raises(ConfigError, match="terminal_config must be one of"):
        NIDAQAnalogInput("Dev1/ai0", 1000.0, terminal_config="SINGLE")
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        NIDAQAnalogInput("Dev1/ai0", 0.0)
    with pytest.raises(DriverError, match="before start"):
        NIDAQAnalogInput("Dev1/ai0", 1000.0).read(1)
