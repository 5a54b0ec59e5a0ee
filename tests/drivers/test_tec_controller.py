"""TECController: limits and margin, readbacks, safety interlocks, resync and retries,
make_safe, condition decoding and faults, rise rate."""

import dataclasses
import logging

import pytest
from tec_doubles import RecordingTransport, make_controller

from drivers.errors import CommError, ConfigError, DriverError, IdentityError, LimitError, TecFault
from drivers.tec import ARROYO, ILX, THORLABS, TECController, TECEmulator, TECState
from drivers.tec.thermistor import PT100_IEC60751, PlatinumRTD

HEATER = {"load": "heater", "current_limit_a": 4.0, "sensor": PT100_IEC60751}


def test_setup_limits_and_margin_refuse_and_send_nothing(clock):
    tec, transport, _ = make_controller(ARROYO, clock, controller_kw={"min_c": 20.0, "max_c": 320.0})
    with pytest.raises(LimitError, match=r"setpoint 321 C is above the setup's max_c 320 C"):
        tec.set_setpoint_c(321.0)
    with pytest.raises(LimitError, match=r"setpoint 10 C is below the setup's min_c 20 C"):
        tec.set_setpoint_c(10.0)
    with pytest.raises(LimitError, match="not a finite temperature"):
        tec.set_setpoint_c(float("nan"))
    with pytest.raises(LimitError, match=r"setpoint 315.01 C is within 5 C .* max_c = 320 C"):
        tec.set_setpoint_c(315.01)
    assert transport.sent == []
    assert tec.check_setpoint(315.0) == 315.0  # the margin's edge itself is allowed


def test_instrument_limit_and_its_margin_are_read_and_enforced(clock):
    tec, transport, _ = make_controller(ARROYO, clock, high_limit_c=330.0)
    with pytest.raises(LimitError) as err:
        tec.set_setpoint_c(331.0)
    assert "331 C is above the controller's high temperature limit 330 C (TEC:LIM:THI?)" in str(err.value)
    assert isinstance(err.value, ValueError)
    assert transport.sent == ["TEC:LIM:TLO?", "TEC:LIM:THI?"]  # no set command went out
    with pytest.raises(LimitError, match="within 5 C .* trip 330 C"):
        tec.set_setpoint_c(325.5)
    with pytest.raises(LimitError, match="below the controller's low temperature limit 0 C"):
        tec.set_setpoint_c(-1.0)
    assert tec.set_setpoint_c(325.0) == 325.0


def test_readback_beyond_resolution_is_an_error(clock):
    coarse = dataclasses.replace(ARROYO, resolution_c=1.0)  # the unit keeps whole degrees
    tec, _, _ = make_controller(ARROYO, clock, emulator_dialect=coarse)
    assert tec.set_setpoint_c(300.0) == 300.0
    with pytest.raises(DriverError, match="readback 300 C differs from the requested 300.37 C"):
        tec.set_setpoint_c(300.37)


def test_output_is_refused_until_configured_then_read_back(clock):
    tec, transport, emulator = make_controller(ARROYO, clock)
    with pytest.raises(DriverError, match="refusing to switch the TEC output on before"):
        tec.output(True)
    assert transport.sent == [] and not emulator.output_enabled
    tec.configure(**HEATER)
    tec.output(True)
    assert emulator.output_enabled


def test_output_readback_mismatch_and_unknown_commands(clock):
    from drivers.tec.sim import TECEmulator as E

    tec, _, emulator = make_controller(ARROYO, clock, configure=HEATER)
    emulator._table = [(p, q, E.s_ignore if h is E.s_output else h) for p, q, h in emulator._table]  # deaf output
    with pytest.raises(DriverError, match="output was switched on but reads back otherwise"):
        tec.output(True)
    emulator._table = [row for row in emulator._table if row[2] is not E.s_ignore]  # now unknown: E-123
    with pytest.raises(DriverError, match=r"'TEC:OUT 1' was refused: ERRSTR\? -> 'E-123'"):
        tec.output(True)


def test_configure_writes_reads_back_and_switches_off_only_to_change_drive(clock):
    tec, transport, emulator = make_controller(ARROYO, clock, mode="ITE", heatcool="BOTH",
                                               firmware_sensor=PlatinumRTD(100.0, 3.9848e-3, -5.87e-7, -4e-12),
                                               controller_kw={"min_c": 10.0, "max_c": 340.0})
    tec.configure(**HEATER)
    assert (emulator.mode, emulator.heatcool) == ("T", "HEAT")
    assert (emulator.low_limit_c, emulator.high_limit_c, emulator.current_limit_a) == (10.0, 340.0, 4.0)
    assert emulator.firmware_sensor.a == pytest.approx(3.9083e-3) and emulator.firmware_sensor.b == pytest.approx(-5.775e-7)
    writes = [m.split(";")[0] for m in transport.sent if m.endswith(";ERRSTR?")]
    assert writes == ["TEC:MODE:T", "TEC:HEATCOOL HEAT", "TEC:LIM:TLO 10.0000", "TEC:LIM:THI 340.0000",
                      "TEC:LIM:ITE 4.0000", "TEC:CONST 3.90830,-0.57750,-4.18300,100.000"]
    # configured again while heating: nothing needs to change, so the output stays on
    tec.output(True)
    tec.configure(**HEATER)
    assert emulator.output_enabled


def test_heater_on_a_controller_without_heat_only_drive_is_refused_before_anything_is_sent(clock):
    for dialect, words in ((ILX, "no heat-only mode"), (THORLABS, "symmetric current limit")):
        tec, transport, _ = make_controller(dialect, clock)
        with pytest.raises(ConfigError, match=f"tec.load is 'heater'.*{words}"):
            tec.configure(**HEATER)
        assert transport.sent == []
        tec.configure(load="peltier", current_limit_a=4.0, sensor=PT100_IEC60751)  # a Peltier is fine


def test_sensor_constants_mismatch_is_reported(clock):
    wrong = PlatinumRTD(100.0, 3.9848e-3, -5.87e-7, -4e-12)  # the unit holds another curve
    tec, _, _ = make_controller(ILX, clock, firmware_sensor=wrong)
    with pytest.raises(ConfigError, match=r"sensor constants mismatch: CONST:RTD\? reads 3.9848, -5.87, "
                                          r"-4, 100 but the setup's PlatinumRTD needs 3.9083, -5.775, -4.183, 100"):
        tec.configure(load="peltier", sensor=PT100_IEC60751)
    from drivers.tec.sim import SEMITEC_104GT2

    arroyo, _, _ = make_controller(ARROYO, clock, firmware_sensor=SEMITEC_104GT2)  # set up for a thermistor
    with pytest.raises(ConfigError, match=r"sensor type \(TEC:SEN\? -> '1'\) is not the setup's PlatinumRTD"):
        arroyo.configure(**HEATER)


def test_identity_is_checked_and_kept(clock):
    tec, _, _ = make_controller(ARROYO, clock)
    assert tec.identity_info == {"identity": "Arroyo 5305 052518 v1.60", "serial": "052518",
                                 "dialect": "arroyo", "resource": "arroyo"}
    for dialect, other in ((ARROYO, ILX), (ILX, THORLABS), (THORLABS, ARROYO)):
        wrong = TECController(dialect, RecordingTransport(TECEmulator(other, clock)), resource="COM3")
        with pytest.raises(IdentityError) as err:
            wrong.connect()
        message = str(err.value)
        assert other.identity_example in message and f"an {other.name!r}-dialect instrument" in message
        assert f"tec.dialect is {dialect.name!r}" in message and dialect.model_hint in message


def test_state_decodes_the_condition_register(clock):
    tec, _, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.set_setpoint_c(60.0)
    tec.output(True)
    clock.t = 30.0
    state = tec.state()
    assert isinstance(state, TECState) and state.output_on and state.setpoint_c == 60.0
    assert state.current_a == pytest.approx(emulator.current_a)
    assert state.voltage_v == pytest.approx(emulator.current_a * 4.0)
    assert state.mode == "T" and "output_on" in state.condition
    assert ("current_limit" in state.condition) == (emulator.current_a == 4.0)
    assert abs(state.temperature_c - emulator.true_temperature_c()) < 0.1
    assert ARROYO.decode_condition(1 | 8 | 64 | 1024 | 4096) == (
        "current_limit", "temperature_high_limit", "sensor_open", "output_on", "thermal_runaway")
    assert ARROYO.decode_condition(2 | 4 | 16 | 32 | 128 | 512) == (
        "voltage_limit", "resistance_limit", "temperature_low_limit", "sensor_short", "tec_open", "out_of_tolerance")
    assert THORLABS.decode_condition(0xFFFF) == ()  # not decoded: bits unverified


@pytest.mark.parametrize("dialect", [ARROYO, ILX, THORLABS], ids=lambda d: d.name)
@pytest.mark.parametrize("kind", ["sensor_open", "sensor_short"])
def test_fault_readings_are_faults_never_temperatures(dialect, kind, clock):
    load = "heater" if dialect is ARROYO else "peltier"
    tec, _, emulator = make_controller(dialect, clock, faults=[(1.0, kind)],
                                       configure={"load": load, "sensor": PT100_IEC60751})
    tec.set_setpoint_c(40.0)
    tec.output(True)
    clock.t = 2.0
    raw = emulator.handle(dialect.measure_temperature)
    assert raw == ("-273.150" if dialect is ARROYO else "9.9E+37")
    reading = tec.read()
    assert reading.temperature_c != reading.temperature_c  # NaN, not -273.15 or 9.9e37
    with pytest.raises(TecFault) as err:
        tec.state()
    expected = kind if dialect is not THORLABS else "sensor_open"  # the TED4015's register is not decoded
    assert expected in err.value.flags and not emulator.output_enabled


def test_output_switching_itself_off_is_a_fault(clock):
    tec, _, _ = make_controller(ARROYO, clock, faults=[(1.0, "output_trip")], configure=HEATER)
    tec.set_setpoint_c(40.0)
    tec.output(True)
    clock.t = 0.5
    tec.state()
    clock.t = 1.5
    with pytest.raises(TecFault, match="switched itself off"):
        tec.state()


def test_a_late_reply_is_never_taken_as_the_next_answer(clock):
    tec, transport, _ = make_controller(ARROYO, clock, faults=[(1.0, "late_reply")], configure=HEATER)
    tec.set_setpoint_c(123.45)
    clock.t = 1.0
    assert tec.setpoint_c() == 123.45  # timed out, resynced (the late reply dropped), retried
    assert tec.current_limit_a() == 4.0  # and the next query gets its own answer
    (kind, detail), = tec.take_incidents()
    assert kind == "tec_retry" and detail["command"] == "TEC:SET:T?" and detail["attempts"] == 2
    assert transport.sent[-4:] == ["TEC:SET:T?", "*IDN?", "TEC:SET:T?", "TEC:LIM:ITE?"]
    assert tec.take_incidents() == []


def test_garbled_reply_is_retried_and_a_dead_link_is_a_clear_error(clock):
    tec, _, _ = make_controller(ILX, clock, faults=[(1.0, "garbled_reply")])
    clock.t = 1.0
    assert tec.output_on() is False
    assert [kind for kind, _ in tec.take_incidents()] == ["tec_retry"]
    tec.transport.close()
    with pytest.raises(CommError, match=r"no valid reply to 'MEAS:T\?' after 3 attempts"):
        tec.temperature_c()


def test_ack_mismatch_is_retried_then_an_error(clock):
    tec, _, _ = make_controller(ILX, clock, emulator_dialect=dataclasses.replace(ILX, ack="OK"), connect=False)
    with pytest.raises(CommError, match="answered 'OK', expected 'Ready'"):
        tec.output(False)


def test_make_safe_turns_output_off_verifies_and_exit_always_does_it(clock):
    tec, transport, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    with tec:
        pass
    assert emulator.output_enabled is False
    assert transport.sent[-1] == "LOCAL"  # back to the front panel on close
    with pytest.raises(DriverError, match="closed"):
        tec.output_on()


def test_make_safe_never_raises_reports_and_defers_ctrl_c(clock, caplog):
    tec, transport, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    transport.close()  # the cable is pulled
    with caplog.at_level(logging.WARNING):
        assert tec.make_safe() is False
    assert "could not turn the TEC output off" in caplog.text and "heater may still be on" in caplog.text

    tec, transport, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    calls = []

    def sleep(s):
        calls.append(s)
        if len(calls) == 1:
            raise KeyboardInterrupt  # Ctrl-C while backing off

    tec.sleep = sleep
    emulator.comm_loss_s, emulator._silent_until = 0.0, float("inf")  # a dead link for the first attempts
    real = emulator.handle

    def recovering(message):
        if len(calls) >= 2:
            emulator._silent_until = float("-inf")
        return real(message)

    emulator.handle = recovering
    with pytest.raises(KeyboardInterrupt):
        tec.make_safe()
    assert emulator.output_enabled is False and len(calls) == 2  # finished first, then the Ctrl-C


def test_rise_faster_than_allowed_is_thermal_runaway(clock):
    # a heater on a bipolar (heat/cool) drive: above the setpoint the loop "cools", which heats
    tec, _, emulator = make_controller(ARROYO, clock, initial_c=200.0, controller_kw={"max_rise_c_per_min": 10.0},
                                       configure={"load": "peltier", "sensor": PT100_IEC60751})
    tec.set_setpoint_c(100.0)
    tec.output(True)
    with pytest.raises(TecFault, match="rises at .* faster than tec.max_rise_c_per_min = 10: thermal runaway") as err:
        for k in range(1, 200):
            clock.t = 0.5 * k
            tec.state()
    assert "thermal_runaway" in err.value.flags and emulator.current_a < 0  # "cooling", heating
    assert emulator.true_temperature_c() > 200.0


def test_bad_arguments():
    with pytest.raises(ConfigError, match="min_c = 300 C is not below max_c = 100"):
        TECController(ARROYO, None, min_c=300, max_c=100)
    with pytest.raises(ConfigError, match="max_rise_c_per_min"):
        TECController(ARROYO, None, max_rise_c_per_min=0.0)
    with pytest.raises(ConfigError, match="tec.load must be one of"):
        TECController(ARROYO, None).configure(load="kettle")
