"""Tests against real instruments: skipped unless pytest is given their addresses (see tests/conftest.py).

They only read and never heat: the identity is checked, the setpoint is written back
unchanged, and the output state is left as found (the controller is never configured, so
it cannot be switched on from here).
"""

import numpy as np
import pytest

pytestmark = pytest.mark.hardware


@pytest.fixture
def tec(request):
    resource = request.config.getoption("--tec-resource")
    if resource is None:
        pytest.skip("no --tec-resource given")
    from drivers.tec import DIALECTS
    from drivers.tec.controller import TECController
    from drivers.tec.transport import VisaTransport

    dialect = DIALECTS[request.config.getoption("--tec-dialect")]
    baud = request.config.getoption("--tec-baud") or dialect.baud_rate
    transport = VisaTransport(resource, baud_rate=baud if resource.upper().startswith("ASRL") else None,
                              read_termination=dialect.read_termination, write_termination=dialect.write_termination)
    controller = TECController(dialect, transport, resource=resource)
    controller.connect()
    yield controller
    controller.close()  # returns an Arroyo to front-panel control; the output is left as it was


def test_tec_identity_reading_and_setpoint_round_trip(tec):
    assert tec.identity_info["identity"] and tec.dialect.identity_matches(tec.identity_info["identity"])
    low, high = tec.temperature_limits_c()
    assert low < high
    state = tec.read()
    assert state.mode and isinstance(state.output_on, bool) and isinstance(state.condition, tuple)
    assert np.isfinite(state.temperature_c) or "sensor_open" in state.condition or "sensor_short" in state.condition
    setpoint = tec.setpoint_c()
    tec.setpoint_margin_c = 0.0  # rewriting the unit's own setpoint, whatever its margin to the trip
    assert tec.set_setpoint_c(setpoint) == pytest.approx(setpoint, abs=tec.dialect.resolution_c)


def test_nidaqmx_reads_a_block_at_the_coerced_rate(request):
    channel = request.config.getoption("--daq-channel")
    if channel is None:
        pytest.skip("no --daq-channel given")
    from drivers.daq.nidaqmx import NIDAQAnalogInput

    with NIDAQAnalogInput(channel, 1000.0) as ai:
        v = ai.read(1000)
    assert v.shape == (1000,) and np.all(np.isfinite(v)) and ai.sample_rate_hz == pytest.approx(1000.0, rel=0.01)
