"""TECEmulator physics: exact first-order plant, PID settling with anti-windup, sensor noise,
limit trips, heat-only vs heat/cool drive of a heater, and a clock faster than real time."""

import math

import numpy as np
import pytest
from tec_doubles import FakeClock

from drivers.errors import ConfigError, DriverError
from drivers.tec import ARROYO, THORLABS, HotEndPlant, LoopbackTransport, TECController, TECEmulator
from drivers.tec.sim import SEMITEC_104GT2

C, R_TH, R_H, I_MAX, T_AMB = 150.0, 5.0, 4.0, 4.5, 25.0
TAU = C * R_TH  # 750 s


def test_plant_step_response_is_the_analytic_first_order_solution():
    plant = HotEndPlant(C, R_TH, T_AMB, T_AMB, R_H)
    assert plant.time_constant_s == TAU
    assert plant.steady_state_c(I_MAX) == pytest.approx(T_AMB + I_MAX**2 * R_H * R_TH)  # 430 C
    times, temps = np.arange(1, 1201) * 0.5, []
    for _ in times:
        plant.advance(0.5, 3.0)
        temps.append(plant.temperature_c)
    t_inf = T_AMB + 9.0 * R_H * R_TH
    expected = t_inf + (T_AMB - t_inf) * np.exp(-times / TAU)
    np.testing.assert_allclose(temps, expected, rtol=0, atol=1e-9)


def test_saturated_heating_follows_the_analytic_curve(clock):
    # far below the setpoint the PID sits at the current limit, so the hot end must follow
    # T(t) = T_inf + (T0 - T_inf) exp(-(t - t1)/tau), t1 = the first control tick (0.1 s)
    emu = TECEmulator(ARROYO, clock, setpoint_c=350.0, high_limit_c=400.0)
    emu.handle("TEC:OUT 1")
    t_inf = T_AMB + I_MAX**2 * R_H * R_TH
    for t in (0.05, 10.0, 100.0, 300.0, 600.0):
        clock.t = t
        expected = T_AMB if t < 0.1 else t_inf + (T_AMB - t_inf) * math.exp(-(t - 0.1) / TAU)
        assert emu.true_temperature_c() == pytest.approx(expected, abs=1e-6)
        assert emu.current_a == (0.0 if t < 0.1 else I_MAX)
    assert emu.heater_power_w() == pytest.approx(81.0)


def test_free_cooling_with_output_off(clock):
    emu = TECEmulator(ARROYO, clock, initial_c=300.0)
    clock.t = 1000.0
    expected = T_AMB + 275.0 * math.exp(-1000.0 / TAU)
    assert emu.true_temperature_c() == pytest.approx(expected, abs=1e-9)


def test_result_does_not_depend_on_how_often_it_is_queried():
    fine_clock, coarse_clock = FakeClock(), FakeClock()
    fine = TECEmulator(ARROYO, fine_clock, setpoint_c=200.0, seed=3)
    coarse = TECEmulator(ARROYO, coarse_clock, setpoint_c=200.0, seed=3)
    fine.handle("TEC:OUT 1")
    coarse.handle("TEC:OUT 1")
    for k in range(1, 4001):
        fine_clock.t = k * 0.137
        fine.true_temperature_c()
    coarse_clock.t = fine_clock.t  # one jump of 548 s
    assert coarse.true_temperature_c() == pytest.approx(fine.true_temperature_c(), abs=1e-9)


def test_pid_heats_to_315_and_holds_within_the_current_limit(clock):
    emu = TECEmulator(THORLABS, clock, seed=7)
    tec = TECController(THORLABS, LoopbackTransport(emu), max_c=330.0)
    tec.connect()
    tec.configure(load="peltier")  # the TED4015 refuses a heater; the emulated plant is one anyway
    tec.set_setpoint_c(315.0)
    tec.output(True)
    temps, currents = [], []
    for k in range(1, 3001):
        clock.t = float(k)
        temps.append(emu.true_temperature_c())
        currents.append(emu.current_a)
    temps, currents = np.array(temps), np.array(currents)
    assert currents.max() <= I_MAX and currents.min() >= 0.0
    assert temps.max() - 315.0 < 1.0  # anti-windup: no large overshoot after saturation
    assert np.all(np.abs(temps[2000:] - 315.0) < 0.1)  # settled after ~33 min
    hold = math.sqrt((315.0 - T_AMB) / R_TH / R_H)  # 3.81 A holds 315 C
    assert np.mean(currents[2500:]) == pytest.approx(hold, rel=0.01)
    assert tec.temperature_c() == pytest.approx(315.0, abs=0.1)


def test_measurement_noise_comes_from_sensor_resistance_noise(clock):
    emu = TECEmulator(ARROYO, clock, initial_c=315.0, resistance_noise_rel=1e-3, seed=11, sensor=SEMITEC_104GT2)
    readings = np.array([float(emu.handle("TEC:T?")) for _ in range(2000)])
    r = SEMITEC_104GT2.resistance_ohm(315.0)
    t_of = SEMITEC_104GT2.temperature_c
    dt_dlnr = (t_of(r * 1.0001) - t_of(r / 1.0001)) / 2e-4
    assert readings.std() == pytest.approx(1e-3 * abs(dt_dlnr), rel=0.1)  # ~0.18 C
    assert readings.mean() == pytest.approx(315.0, abs=0.03)


def test_over_temperature_trips_the_output(clock):
    emu = TECEmulator(ARROYO, clock, initial_c=120.0, high_limit_c=100.0)
    emu.handle("TEC:OUT 1")
    clock.t = 0.2
    assert emu.handle("TEC:OUT?") == "0"
    assert any("tripped" in e for e in emu.errors)


def test_setpoint_outside_instrument_limits_is_ignored(clock):
    emu = TECEmulator(ARROYO, clock, high_limit_c=300.0)
    emu.handle("TEC:T 315")
    assert emu.handle("TEC:SET:T?") == "25.000"
    assert emu.errors == ["ignored: 'setpoint 315.0 C outside limits'"]
    assert emu.handle("ERRSTR?") == "E-201"


def test_pt100_reading_at_315_c(clock):
    emu = TECEmulator(ARROYO, clock, initial_c=315.0, resistance_noise_rel=0.0)
    assert float(emu.handle("TEC:T?")) == pytest.approx(315.0, abs=1e-3)
    assert emu.sensor.resistance_ohm(315.0) == pytest.approx(217.381, abs=1e-3)


def test_a_heater_on_heat_cool_drive_runs_away_and_heat_only_holds(clock):
    # above the setpoint the loop asks for cooling: negative current, which a heater turns into heat
    both = TECEmulator(ARROYO, clock, initial_c=250.0, setpoint_c=200.0, heatcool="BOTH", kp_a_per_k=0.5)
    heat = TECEmulator(ARROYO, clock, initial_c=250.0, setpoint_c=200.0, heatcool="HEAT", kp_a_per_k=0.5)
    for emu in (both, heat):
        emu.handle("TEC:OUT 1")
    clock.t = 200.0
    t_inf = T_AMB + I_MAX**2 * R_H * R_TH  # full power, as if heating: 430 C
    assert both.true_temperature_c() == pytest.approx(t_inf + (250.0 - t_inf) * math.exp(-(200.0 - 0.1) / TAU), abs=0.5)
    assert both.current_a == -I_MAX  # runs away, "cooling" at full current
    assert abs(heat.true_temperature_c() - 200.0) < 5.0 and 0.0 <= heat.current_a <= I_MAX  # heat-only: settles


def test_clock_must_not_go_backwards(clock):
    emu = TECEmulator(ARROYO, clock)
    clock.t = 10.0
    emu.true_temperature_c()
    clock.t = 9.0
    with pytest.raises(DriverError, match="went backwards"):
        emu.true_temperature_c()


def test_constructor_validation(clock):
    with pytest.raises(ConfigError, match="heat_capacity_j_per_k"):
        TECEmulator(ARROYO, clock, heat_capacity_j_per_k=0.0)
    with pytest.raises(ConfigError, match="ki_a_per_k_s"):
        TECEmulator(ARROYO, clock, ki_a_per_k_s=-1.0)
    with pytest.raises(ConfigError, match="low_limit_c"):
        TECEmulator(ARROYO, clock, low_limit_c=50.0, high_limit_c=40.0)
