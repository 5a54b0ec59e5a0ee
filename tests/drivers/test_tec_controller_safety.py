"""TECController properties that keep the heater safe: every argument and limit edge, each
readback tolerance from both sides, the judgement of a reading, the rise-rate window, the
output switched off and checked, make_safe's schedule, retries counted (issue 11)."""

import dataclasses
import math

import pytest
from tec_doubles import RecordingTransport, make_controller

from drivers.errors import CommError, ConfigError, DriverError, IdentityError, LimitError, TecFault
from drivers.tec import ARROYO, ILX, TECController, TECEmulator, TECState
from drivers.tec.sim import GARBLE, SEMITEC_104GT2
from drivers.tec.sim import TECEmulator as E
from drivers.tec.thermistor import PT100_IEC60751

HEATER = {"load": "heater", "current_limit_a": 4.0, "sensor": PT100_IEC60751}
OUT_OFF = "TEC:OUT 0;ERRSTR?"  # an Arroyo command is sent with its error query


def rewrite(emulator, query, change):
    """Pass the emulator's reply to ``query`` through ``change`` (a unit that reads back otherwise)."""
    handle = emulator.handle

    def handled(message):
        reply = handle(message)
        return change(reply) if message == query and reply is not None else reply

    emulator.handle = handled


def deaf(emulator, handler):
    """The emulator accepts the command ``handler`` serves but does nothing."""
    emulator._table = [(p, q, E.s_ignore if h is handler else h) for p, q, h in emulator._table]


def scripted(tec, readings):
    """Make ``tec.read()`` return the given readings in turn (to judge readings in ``state``)."""
    readings = iter(readings)
    tec.read = lambda: next(readings)


# -- arguments and limits -----------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"min_c": math.nan}, "min_c must be a finite temperature in C, got nan"),
    ({"max_c": math.nan}, "max_c must be a finite temperature in C, got nan"),
    ({"max_c": math.inf}, "max_c must be a finite temperature in C, got inf"),
    ({"min_c": 100.0, "max_c": 100.0}, "min_c = 100.0 C is not below max_c = 100.0 C"),
    ({"setpoint_margin_c": -0.1}, "setpoint_margin_c must be finite and >= 0 C, got -0.1"),
    ({"setpoint_margin_c": math.inf}, "setpoint_margin_c must be finite and >= 0 C, got inf"),
    ({"max_rise_c_per_min": 0.0}, "max_rise_c_per_min must be finite and > 0, got 0.0"),
    ({"max_rise_c_per_min": math.inf}, "max_rise_c_per_min must be finite and > 0, got inf"),
    ({"retries": -1}, "retries must be an integer >= 0, got -1"),
    ({"retries": 1.5}, "retries must be an integer >= 0, got 1.5"),
    ({"retries": True}, "retries must be an integer >= 0, got True"),
])
def test_each_bad_argument_alone_is_refused_naming_it_and_its_value(kwargs, message):
    with pytest.raises(ConfigError) as err:
        TECController(ARROYO, None, **kwargs)
    assert str(err.value) == message


def test_arguments_on_their_edges_are_accepted():
    tec = TECController(ARROYO, None, min_c=99.99, max_c=100.0, setpoint_margin_c=0.0, max_rise_c_per_min=0.5,
                        retries=0)
    assert (tec.min_c, tec.max_c, tec.setpoint_margin_c, tec.max_rise_c_per_min, tec.retries) == (
        99.99, 100.0, 0.0, 0.5, 0)


def test_setpoints_on_every_limit_edge_are_allowed_and_just_beyond_refused(clock):
    # the setup's bounds (written into the unit as its trips), margin 0 so max_c itself is an edge
    tec, _, _ = make_controller(ARROYO, clock, controller_kw={"min_c": 20.0, "max_c": 320.0, "setpoint_margin_c": 0.0},
                                configure=HEATER)
    assert tec.set_setpoint_c(20.0) == 20.0 and tec.set_setpoint_c(320.0) == 320.0
    for outside in (19.99, 320.01):
        with pytest.raises(LimitError, match="the setup's"):
            tec.set_setpoint_c(outside)
    # the instrument's own limits alone (no setup bounds)
    tec, transport, _ = make_controller(ARROYO, clock, low_limit_c=10.0, high_limit_c=330.0,
                                        controller_kw={"setpoint_margin_c": 0.0})
    assert tec.set_setpoint_c(10.0) == 10.0 and tec.set_setpoint_c(330.0) == 330.0
    sent = len(transport.sent)
    for outside, words in ((9.99, "below the controller's low"), (330.01, "above the controller's high")):
        with pytest.raises(LimitError, match=words):
            tec.set_setpoint_c(outside)
    assert not any(m.startswith("TEC:T ") for m in transport.sent[sent:])  # refused before sending


def test_setpoint_readback_within_one_resolution_step_is_accepted_beyond_it_refused(clock):
    for offset, ok in ((0.01, True), (-0.01, True), (0.015, False)):
        tec, _, emulator = make_controller(ARROYO, clock)
        rewrite(emulator, "TEC:SET:T?", lambda reply, d=offset: f"{float(reply) + d:.3f}")
        if ok:
            assert tec.set_setpoint_c(300.0) == pytest.approx(300.0 + offset)
        else:
            with pytest.raises(DriverError, match=r"readback 300.015 C differs from the requested 300 C by more "
                                                  r"than the resolution 0.01 C"):
                tec.set_setpoint_c(300.0)


@pytest.mark.parametrize("what, query, value, unit, ok, bad", [
    ("low temperature limit", "TEC:LIM:TLO?", 10.0, "C", 0.010, 0.012),
    ("high temperature limit", "TEC:LIM:THI?", 340.0, "C", 0.030, 0.040),  # 1e-4 relative: 0.034 C at 340 C
    ("current limit", "TEC:LIM:ITE?", 4.0, "A", 0.010, 0.020),
])
def test_each_limit_reads_back_within_its_tolerance_or_is_an_error_naming_it(clock, what, query, value, unit, ok, bad):
    kw = {"controller_kw": {"min_c": 10.0, "max_c": 340.0}}
    tec, _, emulator = make_controller(ARROYO, clock, **kw)
    rewrite(emulator, query, lambda reply: f"{float(reply) + ok:.3f}")
    tec.configure(**HEATER)  # within the tolerance: accepted
    tec, _, emulator = make_controller(ARROYO, clock, **kw)
    rewrite(emulator, query, lambda reply: f"{float(reply) + bad:.3f}")
    with pytest.raises(DriverError) as err:
        tec.configure(**HEATER)
    assert str(err.value) == f"arroyo: {what}: wrote {value:g} {unit} but {query!r} reads {value + bad:g} {unit}"
    with pytest.raises(DriverError, match="refusing to switch the TEC output on"):
        tec.output(True)  # a configure that failed never counts as verified


def test_sensor_constants_within_the_tolerance_are_accepted_beyond_it_refused(clock):
    # Arroyo, Pt100: TEC:CONST reads A*1e3, B*1e6, C*1e12, R0 = 3.90830,-0.57750,-4.18300,100.000 (rtol 2e-5)
    tec, _, emulator = make_controller(ARROYO, clock)
    rewrite(emulator, "TEC:CONST?", lambda reply: reply.replace("3.90830", "3.90835"))  # 1.3e-5 relative
    tec.configure(**HEATER)
    tec, _, emulator = make_controller(ARROYO, clock)
    rewrite(emulator, "TEC:CONST?", lambda reply: reply.replace("-0.57750", "-0.57752"))  # 3.5e-5 relative
    with pytest.raises(ConfigError) as err:
        tec.configure(**HEATER)
    assert str(err.value) == ("arroyo: sensor constants mismatch: TEC:CONST? reads 3.9083, -0.57752, -4.183, 100 "
                              "but the setup's PlatinumRTD needs 3.9083, -0.5775, -4.183, 100")
    # a dialect whose constants are only compared says what to do about them
    ilx, _, emulator = make_controller(ILX, clock)
    rewrite(emulator, "CONST:RTD?", lambda reply: reply.replace("3.9083", "3.9183"))
    hint = ILX.sensor_setup(PT100_IEC60751).hint
    with pytest.raises(ConfigError) as err:
        ilx.configure(load="peltier", sensor=PT100_IEC60751)
    assert str(err.value).endswith(f"needs 3.9083, -5.775, -4.183, 100 ({hint})")


def test_a_sensor_the_driver_cannot_verify_is_recorded_as_an_incident(clock):
    tec, _, _ = make_controller(ARROYO, clock, firmware_sensor=SEMITEC_104GT2, sensor=SEMITEC_104GT2)
    tec.configure(load="heater", sensor=SEMITEC_104GT2)
    note = ARROYO.sensor_setup(SEMITEC_104GT2).note
    assert note and tec.take_incidents() == [("tec_unverified", {"what": "sensor", "note": note})]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_current_limit_must_be_finite_and_positive(clock, bad):
    tec, transport, emulator = make_controller(ARROYO, clock)
    with pytest.raises(ConfigError) as err:
        tec.configure(load="heater", current_limit_a=bad)
    assert str(err.value) == f"current_limit_a must be finite and > 0 A, got {bad!r}" and transport.sent == []
    tec.configure(load="heater", current_limit_a=0.5)
    assert emulator.current_limit_a == 0.5


def test_configure_drives_a_heater_unless_told_otherwise(clock):
    tec, _, emulator = make_controller(ARROYO, clock, heatcool="BOTH")
    tec.configure()
    assert emulator.heatcool == "HEAT"


@pytest.mark.parametrize("load, before, want", [("heater", "BOTH", "HEAT"), ("peltier", "HEAT", "BOTH")])
def test_a_drive_that_does_not_take_is_an_error_naming_it(clock, load, before, want):
    tec, _, emulator = make_controller(ARROYO, clock, heatcool=before)
    deaf(emulator, E.s_heatcool)
    with pytest.raises(DriverError) as err:
        tec.configure(load=load)
    drive = "heat-only drive" if load == "heater" else "heat/cool drive"
    assert str(err.value) == (f"arroyo: {drive}: sent 'TEC:HEATCOOL {want}' but 'TEC:HEATCOOL?' reads {before!r}, "
                              f"expected {want!r}")


def test_configure_switches_a_running_output_off_once_to_change_mode_and_drive(clock):
    tec, transport, emulator = make_controller(ARROYO, clock, heatcool="BOTH")
    emulator.output_enabled, emulator.mode = True, "ITE"  # left running in current mode from the front panel
    tec.configure(**HEATER)
    assert (emulator.mode, emulator.heatcool, emulator.output_enabled) == ("T", "HEAT", False)
    assert transport.sent.count(OUT_OFF) == 1
    assert transport.sent.index(OUT_OFF) < transport.sent.index("TEC:MODE:T;ERRSTR?")
    assert tec.take_incidents() == [("tec_output_off", {"reason": "switched off to set constant-temperature mode"})]
    assert not tec.state().output_on  # switched off on purpose: not a trip
    # an output that does not switch off: nothing is changed under it
    tec, _, emulator = make_controller(ARROYO, clock)
    emulator.output_enabled, emulator.mode = True, "ITE"
    deaf(emulator, E.s_output)
    with pytest.raises(DriverError) as err:
        tec.configure(**HEATER)
    assert str(err.value) == "arroyo: the output does not switch off, so constant-temperature mode cannot be set"
    assert emulator.mode == "ITE"


def test_identity_of_an_instrument_that_is_no_tec_controller(clock):
    emulator = TECEmulator(ARROYO, clock, identity="KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20")
    tec = TECController(ARROYO, RecordingTransport(emulator), resource="GPIB0::16")
    with pytest.raises(IdentityError, match=r"'KEITHLEY .*' \(not a known TEC controller\), but tec.dialect"):
        tec.connect()
    assert tec.identify() == "KEITHLEY INSTRUMENTS INC.,MODEL 2000,1234567,A20"


# -- judging a reading ---------------------------------------------------------------------

def reading(temperature_c=50.0, output_on=False, condition=()):
    return TECState(temperature_c, 50.0, 1.0 if output_on else 0.0, output_on, 4.0, "T", condition)


@pytest.mark.parametrize("state, message, flags", [
    (reading(output_on=True, condition=("tec_open", "output_on")),
     "arroyo: TEC fault: tec_open (output on)", ("tec_open", "output_on")),
    (reading(condition=("temperature_high_limit", "out_of_tolerance")),
     "arroyo: TEC fault: temperature_high_limit (output off)", ("temperature_high_limit", "out_of_tolerance")),
    (reading(condition=("temperature_high_limit", "tec_open")),
     "arroyo: TEC fault: temperature_high_limit, tec_open (output off)", ("temperature_high_limit", "tec_open")),
    (reading(math.nan, condition=("sensor_open",)),
     "arroyo: the temperature reading is the instrument's sensor-fault value (condition: sensor_open)",
     ("sensor_open",)),
    (reading(math.nan, condition=("sensor_short",)),
     "arroyo: the temperature reading is the instrument's sensor-fault value (condition: sensor_short)",
     ("sensor_short",)),
    (reading(math.nan, condition=("out_of_tolerance",)),
     "arroyo: the temperature reading is the instrument's sensor-fault value (condition: out_of_tolerance, "
     "sensor_open)", ("out_of_tolerance", "sensor_open")),
])
def test_a_reading_with_a_fault_is_a_fault_naming_each_flag_once(clock, state, message, flags):
    tec, _, _ = make_controller(ARROYO, clock)
    scripted(tec, [state])
    with pytest.raises(TecFault) as err:
        tec.state()
    assert (str(err.value), err.value.flags) == (message, flags)


def test_an_idle_controller_reads_without_a_fault_and_a_trip_is_reported_once(clock):
    tec, _, _ = make_controller(ARROYO, clock, configure=HEATER)
    idle = reading(condition=("out_of_tolerance",))
    scripted(tec, [idle])
    assert tec.state() == idle  # connected to a unit whose output is off: nothing to report
    tec.output(True)
    scripted(tec, [reading(), reading()])  # the output went off by itself, no flag says why
    with pytest.raises(TecFault) as err:
        tec.state()
    assert str(err.value) == "arroyo: the output switched itself off while it should be on (condition: none)"
    assert err.value.flags == ()
    assert tec.state() == reading()  # reported once; it is off now
    tec.output(True)
    flags = ("voltage_limit", "out_of_tolerance")
    scripted(tec, [reading(condition=flags)])
    with pytest.raises(TecFault) as err:
        tec.state()
    assert str(err.value).endswith("(condition: voltage_limit, out_of_tolerance)") and err.value.flags == flags


def rising(tec, clock, temperatures, poll_s=0.5):
    """Feed ``state`` readings with the output on, ``poll_s`` apart; the time of the fault (or None)."""
    for k, t_c in enumerate(temperatures):
        clock.t = 1000.0 + k * poll_s  # an arbitrary origin: the rate uses differences only
        scripted(tec, [reading(t_c, output_on=True, condition=("output_on",))])
        try:
            tec.state()
        except TecFault as err:
            return clock.t, err
    return None, None


def test_the_rise_rate_is_measured_over_the_last_ten_seconds(clock):
    def controller(limit=60.0):
        tec, _, _ = make_controller(ARROYO, clock, controller_kw={"max_rise_c_per_min": limit}, configure=HEATER)
        tec.output(True)
        return tec

    # exactly at the limit (1 C/s) for a minute: allowed
    assert rising(controller(), clock, [100.0 + 0.5 * k for k in range(121)]) == (None, None)
    # one noisy reading is not a runaway: 1 C in one poll, but 6 C/min over the window
    assert rising(controller(), clock, [100.0] * 30 + [101.0] * 30) == (None, None)
    # no limit: nothing is checked
    assert rising(controller(None), clock, [100.0 + 5 * k for k in range(60)]) == (None, None)
    # flat for 20 s, then 3 C/s: 63 C/min over exactly the last 10 s, 3.5 s into the ramp
    when, err = rising(controller(), clock, [100.0] * 41 + [100.0 + 1.5 * k for k in range(1, 40)])
    assert when == 1000.0 + 0.5 * (40 + 7)
    assert str(err) == ("arroyo: the temperature rises at 63 C/min (100.00 -> 110.50 C in 10 s), faster than "
                              "tec.max_rise_c_per_min = 60: thermal runaway")
    assert err.flags == ("output_on", "thermal_runaway")
    # polls as far apart as the window: the rate is that of the last window, not of everything seen
    when, err = rising(controller(), clock, [100.0, 100.0, 115.0], poll_s=10.0)
    assert when == 1020.0 and "rises at 90 C/min (100.00 -> 115.00 C in 10 s)" in str(err)


# -- switching off -------------------------------------------------------------------------

def test_output_off_sends_off_and_checks_it(clock):
    tec, transport, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    tec.output(False)
    assert not emulator.output_enabled and transport.sent[-2:] == [OUT_OFF, "TEC:OUT?"]
    tec.output(True)
    deaf(emulator, E.s_output)
    with pytest.raises(DriverError) as err:
        tec.output(False)
    assert str(err.value) == "arroyo: output was switched off but reads back otherwise"


def test_an_off_request_whose_check_failed_is_never_reported_as_a_trip(clock):
    tec, _, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    garbled = [3]  # the readback of the off command is noise, every attempt

    def noise(reply):
        if garbled[0]:
            garbled[0] -= 1
            return GARBLE
        return reply

    rewrite(emulator, "TEC:OUT?", noise)
    with pytest.raises(CommError):
        tec.output(False)
    assert not emulator.output_enabled  # the unit did switch off
    assert not tec.state().output_on  # and that is what was asked for, not a fault


def test_make_safe_says_true_once_off_and_a_later_reading_is_no_fault(clock):
    tec, _, emulator = make_controller(ARROYO, clock, configure=HEATER)
    tec.output(True)
    assert tec.make_safe() is True and not emulator.output_enabled
    assert tec.take_incidents() == []  # first attempt: nothing to report
    assert not tec.state().output_on


class FlakyTransport(RecordingTransport):
    """Raises ``error`` on the first ``n`` writes of ``message`` (a link that comes back)."""

    def __init__(self, emulator, message, n, error):
        super().__init__(emulator)
        self.message, self.n, self.error = message, n, error

    def write(self, message):
        if message == self.message and self.n:
            self.n -= 1
            self.sent.append(message)
            raise self.error
        super().write(message)


def flaky_controller(clock, n, error):
    emulator = TECEmulator(ARROYO, clock)
    transport = FlakyTransport(emulator, OUT_OFF, n, error)
    sleeps = []
    tec = TECController(ARROYO, transport, clock=clock, sleep=sleeps.append)
    tec.connect()
    tec.configure(**HEATER)
    tec.output(True)
    return tec, transport, emulator, sleeps


def test_make_safe_retries_with_back_off_and_reports_how_many_attempts_it_took(clock):
    tec, transport, emulator, sleeps = flaky_controller(clock, 1, DriverError("timeout"))
    assert tec.make_safe() is True and not emulator.output_enabled
    assert sleeps == [0.1] and transport.sent.count(OUT_OFF) == 2
    assert tec.take_incidents() == [("tec_safe_retry", {"attempts": 2})]
    # never reachable: five attempts, 0.1 + 0.2 + 0.4 + 0.8 s apart, then False
    tec, transport, emulator, sleeps = flaky_controller(clock, 99, DriverError("timeout"))
    assert tec.make_safe() is False and emulator.output_enabled
    assert sleeps == [0.1, 0.2, 0.4, 0.8] and transport.sent.count(OUT_OFF) == 5


def test_a_ctrl_c_during_an_off_attempt_is_held_until_the_output_is_off(clock):
    tec, transport, emulator, _ = flaky_controller(clock, 1, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        tec.make_safe()
    assert not emulator.output_enabled and transport.sent.count(OUT_OFF) == 2


# -- the link ------------------------------------------------------------------------------

def test_a_dead_link_is_tried_retries_plus_one_times_with_a_resync_between(clock):
    tec, transport, emulator = make_controller(ILX, clock, controller_kw={"retries": 3}, configure={"load": "peltier"})
    emulator._silent_until = math.inf  # the cable is pulled
    with pytest.raises(CommError, match=r"no valid reply to 'OUTPUT 1' after 4 attempts"):
        tec.output(True)
    assert transport.sent.count("OUTPUT 1") == 4 and transport.sent.count("*IDN?") == 3


def test_a_survived_retry_is_recorded_with_what_went_wrong(clock):
    tec, _, _ = make_controller(ILX, clock, faults=[(1.0, "garbled_reply")])
    clock.t = 1.0
    assert tec.output_on() is False
    (kind, detail), = tec.take_incidents()
    assert kind == "tec_retry" and detail["command"] == "OUTPUT?" and detail["attempts"] == 2
    assert repr(GARBLE) in detail["error"]


def test_a_resync_stops_reading_once_the_identity_is_back(clock):
    tec, transport, _ = make_controller(ARROYO, clock, faults=[(1.0, "late_reply")])
    reads = []
    real_read = transport.read
    transport.read = lambda: reads.append(1) or real_read()
    clock.t = 1.0
    assert tec.setpoint_c() == 25.0
    assert len(reads) == 4  # the timed-out query, the late reply and the identity, the retry


def test_queued_instrument_errors_are_drained_and_recorded(clock):
    tec, _, emulator = make_controller(ARROYO, clock)
    emulator.error_queue.append("E-402")  # a trip queued an error by itself
    tec.set_setpoint_c(40.0)
    assert tec.take_incidents() == [("tec_instrument_error", {"error_query": "ERRSTR?", "reply": "E-402"})]


def test_a_dialect_without_acknowledgement_or_error_query_writes_plain_commands(clock):
    gpib = dataclasses.replace(ILX, ack=None)
    tec, transport, emulator = make_controller(gpib, clock)
    tec.configure(load="peltier", current_limit_a=2.5)
    assert emulator.current_limit_a == 2.5 and "LIMIT:ITE:HIGH 2.5000" in transport.sent
