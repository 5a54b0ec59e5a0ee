"""Setup files: the pydantic models that are the single source of truth for a rig's setup.

A setup is a YAML file with ``name``, ``description``, ``engine`` (every physical parameter of
the rig, SI units in the field names), ``sensor`` (the Philtec probe and how it is read),
``tec`` (the temperature controller), ``sim`` (what the simulated rig does) and
``duration_s``. Unknown keys, wrong types and out-of-range values are errors that name the
file, the line, the key and the value: ``load_setup`` raises ``UserError`` for all of them.
``fpse-lab schema`` prints the JSON schema for editors; every property there has a
description that names its unit.

What a setup must be (docs/robustness.md lists every range and why):

* **physical**: every number finite and inside a physical range (masses, lengths and volumes
  of a bench-top engine, temperatures above 0 K and at most ``MAX_HOT_END_C`` for anything the
  TEC drives, sample rates the backend reaches: ``MAX_SAMPLE_RATE_HZ`` for ``sim`` and
  ``nidaqmx``, ``baud_rate / SERIAL_BITS_PER_SAMPLE`` for ``serial``), and consistent
  across fields (min_c < max_c, the annulus, the probe's standoff and every pluck inside its
  calibration, the ADC input range containing the probe's output range, profile temperatures
  within the TEC limits, magnets that carry their piston);
* **bounded as a file**: at most ``MAX_SETUP_BYTES``, read as a regular file only (not a
  device, pipe or folder), YAML nesting at most ``MAX_YAML_DEPTH`` deep and at most
  ``MAX_YAML_NODES`` nodes once aliases are expanded (no billion laughs), no duplicate keys;
  error messages quote at most a short excerpt of a value.

``check_simulation(setup)`` is the extra check for a setup about to be simulated: the engine
must be statically stable and integrable within ``MAX_STEPS_PER_SIMULATED_S`` steps per
simulated second (estimated, and counted on the integrator when the estimate is over); its
error names the parameter to change.
"""

from __future__ import annotations

import difflib
import math
import os
import reprlib
import stat
from pathlib import Path
from typing import Annotated, Literal, get_args, get_origin

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from .defaults import (  # noqa: F401  (the sweep step's defaults, also read from here)
    SWEEP_MAX_DECAY_S, SWEEP_RATE_C_PER_MIN, SWEEP_SETTLE_FOR_S, SWEEP_SETTLE_WITHIN_C, SWEEP_TIMEOUT_S,
)
from .errors import UserError
from .parameters import FIT_PARAMETERS

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]

ABSOLUTE_ZERO_C = -273.15
#: Ceiling for every temperature the TEC drives, degC: the hot end's hardware and its thermistor.
#: The configs' sensor is a Pt100 RTD (IEC 60751, the simulated TEC's default), run to 315 C with
#: limits at 350 C; a glass-bead NTC (e.g. ATC Semitec 104GT-2) is rated to 300 C, and above
#: 400 C its resistance (tens of ohms) is lost in the lead resistance and the glass seal fails.
MAX_HOT_END_C = 400.0
MAX_LENGTH_M = 1.0  # a bench-top engine: no part is a metre long ...
MIN_LENGTH_M = 1e-4  # ... nor thinner than a tenth of a millimetre
MAX_VOLUME_M3 = 1.0
MIN_VOLUME_M3 = 1e-9  # a cubic millimetre
MAX_MASS_KG = 100.0
MIN_MASS_KG = 1e-6  # a milligram
MAX_DURATION_S = 7 * 86400.0  # a week
#: Highest sample rate the recording pipeline keeps up with (the Philtec inversion costs ~1 us
#: per sample, the simulated engine and the writer as much again), per backend.
MAX_SAMPLE_RATE_HZ = {"sim": 250_000.0, "nidaqmx": 250_000.0}
#: Bits a serial ADC sends per sample at the least: one digit and a newline, 10 bits each (8N1).
SERIAL_BITS_PER_SAMPLE = 20
MAX_SETUP_BYTES = 1 << 20  # the lab setups are ~6 kB
MAX_YAML_DEPTH = 64  # a setup nests 5 levels deep
MAX_YAML_NODES = 100_000  # after aliases are expanded; a setup has ~200
MAX_STEPS_PER_SIMULATED_S = 20_000  # integration steps the simulated rig may take per simulated second


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _Invalid(ValueError):
    """A cross-field error raised inside a validator, located at ``at`` below the model validated."""

    def __init__(self, message: str, *at: str | int):
        super().__init__(message)
        self.at = at


class Magnet(Strict):
    """A repulsive magnet pair (eq. 4.38): two equal coaxial cylinders."""

    flux_density_t: Positive = Field(1.32, ge=0.01, le=2.0, description="B0 of the magnets, T (Appendix B: 1.32 T; permanent magnets stay below 1.5 T)")
    radius_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="magnet radius R, m")
    thickness_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="magnet thickness t, m")
    convention: Literal["thesis", "remanence"] = Field(
        "thesis", description="magnetization from B0: 'thesis' M = 2 B0/mu0 (Appendix B), 'remanence' M = B0/mu0")
    strength_factor: Positive = Field(1.0, ge=1e-3, le=100.0, description="effective multiplier on M^2 R^4 (1 = as computed from B0, R), dimensionless")


class Moving(Strict):
    """A moving element (displacer or power piston) with its magnetic spring."""

    mass_kg: Positive = Field(ge=MIN_MASS_KG, le=MAX_MASS_KG, description="mass of the piston itself, kg (m_d or m_p)")
    added_mass_kg: NonNegative = Field(0.0, le=MAX_MASS_KG, description="magnet, holder and rod carried with it, kg (m_da or m_pa)")
    diameter_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="diameter whose area the gas pressure acts on, m")
    magnet: Magnet = Field(description="its magnetic spring: the repulsive magnet pair that carries it")

    @property
    def total_mass_kg(self) -> float:
        return self.mass_kg + self.added_mass_kg

    @property
    def area_m2(self) -> float:
        return math.pi * self.diameter_m**2 / 4.0


class Rod(Strict):
    """Optional displacer gas-spring rod (eq. 2.25-2.30); absent in the lab rig."""

    diameter_m: NonNegative = Field(0.0, le=MAX_LENGTH_M, json_schema_extra={"anyOf": [{"const": 0}, {"minimum": MIN_LENGTH_M}]},
                                    description=f"rod diameter, m (0 = no rod; a rod is at least {MIN_LENGTH_M:g} m)")
    spring_volume_m3: Positive = Field(3.18e-5, ge=MIN_VOLUME_M3, le=MAX_VOLUME_M3, description="mean gas-spring volume V_sm, m^3")
    gamma: Positive = Field(1.4, ge=1.0, le=1.7, description="adiabatic exponent of the spring gas (1 isothermal .. 5/3 monatomic), dimensionless")

    @field_validator("diameter_m")
    @classmethod
    def _none_or_a_length(cls, value: float) -> float:
        if 0.0 < value < MIN_LENGTH_M:  # like every length's bound, with 0 for none
            raise ValueError(f"Input should be 0 (no rod) or greater than or equal to {MIN_LENGTH_M:g}, got {_excerpt(value)}")
        return value


class Cooler(Strict):
    """The channel the working gas flows through (eq. 2.32-2.43)."""

    flow_area_m2: Positive = Field(ge=MIN_LENGTH_M**2, le=MAX_LENGTH_M**2, description="A_k of eq. 2.43, m^2")
    outer_diameter_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="outer diameter of the annulus, m (D_o)")
    inner_diameter_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="inner diameter of the annulus, m (D_i)")
    length_m: Positive = Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M, description="length of the flow passage L, m")
    head_loss: NonNegative = Field(le=1000.0, description="head-loss coefficient k_h, dimensionless")
    fanning_coefficient: Positive = Field(0.0457, ge=1e-3, le=1.0, description="C_f of f_f = C_f Re^n (Martini), dimensionless")
    fanning_exponent: float = Field(-0.2, ge=-1.0, le=0.0, description="n of f_f = C_f Re^n (Martini: -0.2; laminar -1), dimensionless")
    friction_model: Literal["reynolds", "turbulent"] = Field(
        "reynolds", description="'reynolds': laminar 16/Re below the crossover, C_f Re^n above; 'turbulent': C_f Re^n always")

    @model_validator(mode="after")
    def _annulus(self):
        if self.inner_diameter_m >= self.outer_diameter_m:
            raise _Invalid(f"inner_diameter_m ({self.inner_diameter_m}) must be less than outer_diameter_m ({self.outer_diameter_m})",
                           "inner_diameter_m")
        if self.outer_diameter_m - self.inner_diameter_m < MIN_LENGTH_M:
            raise _Invalid(f"the annulus is {self.outer_diameter_m - self.inner_diameter_m:.3g} m wide, less than "
                           f"{MIN_LENGTH_M:g} m", "inner_diameter_m")
        return self

    @property
    def hydraulic_diameter_m(self) -> float:
        return self.outer_diameter_m - self.inner_diameter_m


class Load(Strict):
    """Load on the power piston: F = -(f_l + f_c x_p^2) xdot_p (Ulusoy A.6, deviation x_p)."""

    linear_damping_n_s_per_m: NonNegative = Field(le=1e4, description="f_l, N s/m")
    cubic_damping_n_s_per_m3: NonNegative = Field(0.0, le=1e9, description="f_c, N s/m^3")


class Effective(Strict):
    """Effective parameters by which a rig departs from the printed model (1 / 0 = none)."""

    gas_stiffness_factor: NonNegative = Field(1.0, le=1.0, description="fraction of the Schmidt pressure force acting on the piston (leakage), dimensionless")
    extra_stiffness_n_per_m: float = Field(0.0, ge=-1e5, le=1e5, description="linear spring on the piston about equilibrium, N/m (negative softens)")


class Engine(Strict):
    """Every physical parameter of the two-piston magnetic-spring engine (thesis eq. 4.2-4.3)."""

    displacer: Moving = Field(description="the displacer and its magnetic spring")
    piston: Moving = Field(description="the power piston and its magnetic spring")
    rod: Rod = Field(Rod(), description="displacer gas-spring rod (absent in the lab rig)")
    compression_volume_m3: Positive = Field(ge=MIN_VOLUME_M3, le=MAX_VOLUME_M3, description="mean compression volume V_cm, m^3")
    expansion_volume_m3: Positive = Field(ge=MIN_VOLUME_M3, le=MAX_VOLUME_M3, description="mean expansion volume V_em, m^3")
    heater_volume_m3: NonNegative = Field(0.0, le=MAX_VOLUME_M3, description="dead volume of the heater V_h, m^3")
    regenerator_volume_m3: NonNegative = Field(0.0, le=MAX_VOLUME_M3, description="dead volume of the regenerator V_R, m^3")
    cooler_volume_m3: NonNegative = Field(0.0, le=MAX_VOLUME_M3, description="dead volume of the cooler V_k, m^3")
    mean_pressure_pa: Positive = Field(ge=100.0, le=1e8, description="P_m, Pa (1 mbar to 1000 bar)")
    cold_temperature_k: Positive = Field(ge=1.0, le=1000.0, description="T_k, K")
    hot_temperature_k: Positive = Field(ge=1.0, le=1e4, description="T_h, K, used when no TEC drives the hot end (model, stability; at most 10,000 K)")
    gas_density_kg_m3: Positive = Field(ge=1e-3, le=1000.0, description="rho of eq. 2.33, kg/m^3")
    gravity_m_s2: Positive = Field(9.81, ge=0.1, le=100.0, description="gravitational acceleration g, m/s^2")
    cooler: Cooler = Field(description="the channel the working gas flows through")
    load: Load = Field(description="the load damping the power piston")
    displacer_friction_n_s_per_m: NonNegative = Field(0.0, le=1e4, description="linear friction on the displacer rod, N s/m")
    effective: Effective = Field(Effective(), description="effective parameters by which the rig departs from the printed model")

    @model_validator(mode="after")
    def _magnets_carry_the_pistons(self):
        """Each magnet pair must float its piston at a gap inside the engine (eq. 4.4)."""
        from .model import magnetic
        from .model.engine import engine_params

        p = engine_params(self)
        for which, c, t, m in (("displacer", p.c_mag_d, p.t_mag_d, p.m_d), ("piston", p.c_mag_p, p.t_mag_p, p.m_p)):
            try:
                gap = magnetic.pair_equilibrium_gap(m, c, t, p.g)
            except (ValueError, ArithmeticError, RuntimeError):
                gap = math.nan
            if not 0.0 < gap <= MAX_LENGTH_M:
                raise _Invalid(f"its magnets cannot float its {m:.4g} kg at a gap between 0 and {MAX_LENGTH_M:g} m "
                               f"(eq. 4.4 gives {gap:.4g} m): change flux_density_t, radius_m, thickness_m or strength_factor",
                               which, "magnet")
        return self


class Calibration(Strict):
    """The probe's calibration sheet: output voltage against gap, and the branch used."""

    side: Literal["near", "far"] = Field(description="branch the probe is operated on: 'near' (rising, up to the optical peak) or 'far' (falling, beyond it)")
    gap_m: list[Annotated[float, Field(ge=0, le=MAX_LENGTH_M)]] = Field(
        [], max_length=10_000, description="gaps of the calibration chart, strictly increasing, m (or give file)")
    volts: list[Annotated[float, Field(ge=-100, le=100)]] = Field(
        [], max_length=10_000, description="probe output at each gap, V (or give file)")
    file: str | None = Field(None, max_length=4096, description="CSV calibration sheet (columns gap_m|gap_mm|gap_um, volts), "
                             "instead of gap_m/volts; relative to the setup file's folder (path, no unit)")
    peak_v: Annotated[float, Field(gt=0, le=100)] | None = Field(
        None, description="probe output at the optical peak measured in situ, V (it rescales the sheet: gain normalisation)")

    @model_validator(mode="after")
    def _lengths(self):
        if self.file is not None and (self.gap_m or self.volts):
            raise ValueError("give either file or gap_m/volts, not both")
        if self.file is None and len(self.gap_m) < 4:
            raise ValueError("give gap_m and volts (at least 4 points each) or a calibration file")
        if self.file is not None and not self.file.strip():
            raise ValueError("file: give the calibration sheet's path")
        if len(self.gap_m) != len(self.volts):
            raise ValueError(f"gap_m has {len(self.gap_m)} points but volts has {len(self.volts)}")
        self.chart()  # the chart itself: gaps increasing, the chosen side monotonic with 4 points
        return self

    def chart(self):
        """The calibration as the probe driver reads it (``drivers.probe.philtec.PhiltecCalibration``),
        gain-normalised to ``peak_v`` if given; None for a sheet in a ``file`` (the rig reads it,
        relative to the setup's folder: ``fpse_lab.acquire.rig.calibration``)."""
        from drivers.errors import ConfigError
        from drivers.probe.philtec import PhiltecCalibration
        if self.file is not None:
            return None
        try:
            chart = PhiltecCalibration(self.gap_m, self.volts, self.side)
            return chart if self.peak_v is None else chart.rescaled(self.peak_v)
        except ConfigError as exc:
            raise _Invalid(str(exc)) from None


class Sensor(Strict):
    """The Philtec probe and the analog input that reads it."""

    model_config = ConfigDict(json_schema_extra={"allOf": [
        {"if": {"properties": {"backend": {"const": backend}}},
         "then": {"properties": {"sample_rate_hz": {"maximum": rate}}}} for backend, rate in MAX_SAMPLE_RATE_HZ.items()]})

    backend: Literal["sim", "nidaqmx", "serial"] = Field(description="how the probe is read: the simulated rig, an NI-DAQmx device or a serial ADC")
    channel: str = Field("sim/ai0", max_length=256, description="DAQ channel (Dev1/ai0) or serial port (/dev/ttyUSB0)")
    sample_rate_hz: Annotated[float, Field(ge=1, le=max(MAX_SAMPLE_RATE_HZ.values()))] = Field(
        description=f"probe sample rate, Hz (sim and nidaqmx: at most {MAX_SAMPLE_RATE_HZ['sim']:g} Hz; "
                    f"serial: at most baud_rate / {SERIAL_BITS_PER_SAMPLE})")
    range_v: tuple[Annotated[float, Field(ge=-100, le=100)], Annotated[float, Field(ge=-100, le=100)]] = Field(
        (0.0, 5.0), description="DAQ input range (low, high), V (nidaqmx; the probe outputs 0-5 V); must contain the probe's output range")
    baud_rate: Annotated[int, Field(ge=50, le=12_000_000)] = Field(115200, description="serial line speed, baud (bits per second)")
    standoff_m: Positive = Field(le=MAX_LENGTH_M, description="probe-to-target gap with the piston at rest, m")
    direction: Literal[1, -1] = Field(1, description="displacement = direction * (standoff_m - gap): +1 when motion toward the probe is positive, dimensionless")
    calibration: Calibration = Field(description="the probe's calibration chart")
    terminal_config: Literal["rse", "nrse", "differential", "pseudo_differential"] = Field(
        "differential", description="DAQ input terminal configuration (nidaqmx): differential avoids the probe's ground loop")

    @model_validator(mode="after")
    def _reachable_and_calibrated(self):
        rate = self.sample_rate_hz
        if self.backend == "serial":
            top = self.baud_rate / SERIAL_BITS_PER_SAMPLE
            if rate > top:
                raise _Invalid(f"{rate:g} Hz is more than a serial line at {self.baud_rate} baud can carry "
                               f"(at most {top:g} samples/s of one digit and a newline)", "sample_rate_hz")
        elif rate > MAX_SAMPLE_RATE_HZ[self.backend]:
            raise _Invalid(f"{rate:g} Hz is above what the {self.backend} backend reaches "
                           f"({MAX_SAMPLE_RATE_HZ[self.backend]:g} Hz)", "sample_rate_hz")
        chart = self.calibration.chart()
        if chart is None:  # a calibration file: checked when the rig loads it (relative to the setup's folder)
            return self
        lo, hi = chart.gap_range_m
        if not lo < self.standoff_m < hi:
            raise _Invalid(f"{self.standoff_m:g} m is not inside the {chart.side} side of the calibration "
                           f"({lo:g} .. {hi:g} m)", "standoff_m")
        if self.backend == "nidaqmx":
            _check_adc_range(self.range_v, chart, "range_v")
        return self


class SteinhartHart(Strict):
    """1/T = a + b ln R + c (ln R)^3, T in K, R in ohm (an NTC: b > 0, c >= 0)."""

    model: Literal["steinhart_hart"] = Field(description="the Steinhart-Hart equation")
    a: float = Field(ge=-1.0, le=1.0, description="Steinhart-Hart coefficient A, 1/K")
    b: float = Field(gt=0.0, le=1.0, description="Steinhart-Hart coefficient B, 1/K")
    c: float = Field(ge=0.0, le=1.0, description="Steinhart-Hart coefficient C, 1/K")

    def sensor(self):
        """The driver's model of this sensor (``drivers.tec.thermistor``)."""
        from drivers.tec.thermistor import SteinhartHart as Model
        return Model(self.a, self.b, self.c)


class Beta(Strict):
    """R = r0 exp(beta (1/T - 1/T0))."""

    model: Literal["beta"] = Field(description="the beta (exponential) model")
    r0_ohm: Positive = Field(le=1e9, description="resistance at t0_c, ohm")
    t0_c: float = Field(25.0, gt=ABSOLUTE_ZERO_C, le=MAX_HOT_END_C, description="reference temperature of r0_ohm, degC")
    beta_k: Positive = Field(le=1e5, description="beta constant, K")

    def sensor(self):
        """The driver's model of this sensor (``drivers.tec.thermistor``)."""
        from drivers.tec.thermistor import BetaThermistor
        return BetaThermistor(r0_ohm=self.r0_ohm, t0_c=self.t0_c, beta_k=self.beta_k)


class Rtd(Strict):
    """Platinum RTD, Callendar-Van Dusen (IEC 60751: R = R0 (1 + a t + b t^2 [+ c (t - 100) t^3 below 0 C]))."""

    model: Literal["rtd"] = Field(description="a platinum RTD, Callendar-Van Dusen")
    r0_ohm: Annotated[float, Field(gt=0, le=1e4)] = Field(100.0, description="resistance at 0 degC, ohm (Pt100: 100)")
    a: Annotated[float, Field(gt=0, le=1e-2)] = Field(3.9083e-3, description="A, 1/degC (IEC 60751: 3.9083e-3)")
    b: Annotated[float, Field(ge=-1e-5, le=1e-5)] = Field(-5.775e-7, description="B, 1/degC^2 (IEC 60751: -5.775e-7)")
    c: Annotated[float, Field(ge=-1e-10, le=1e-10)] = Field(-4.183e-12, description="C, 1/degC^4, below 0 degC only (IEC 60751: -4.183e-12)")

    def sensor(self):
        """The driver's model of this sensor (``drivers.tec.thermistor``)."""
        from drivers.tec.thermistor import PlatinumRTD
        return PlatinumRTD(r0_ohm=self.r0_ohm, a=self.a, b=self.b, c=self.c)


class TecLimits(Strict):
    """Bounds the TEC controller never leaves: every setpoint is checked against them."""

    min_c: float = Field(gt=ABSOLUTE_ZERO_C, le=MAX_HOT_END_C, description="lowest setpoint, degC")
    max_c: float = Field(gt=ABSOLUTE_ZERO_C, le=MAX_HOT_END_C,
                         description=f"highest setpoint, degC (at most {MAX_HOT_END_C:g} C: the hot end and its thermistor)")
    current_limit_a: Positive = Field(le=50.0, description="output current limit, A")

    @model_validator(mode="after")
    def _order(self):
        if self.min_c >= self.max_c:
            raise _Invalid(f"min_c ({self.min_c}) must be below max_c ({self.max_c})", "min_c")
        return self


class Tec(Strict):
    """The temperature controller that heats the hot end."""

    backend: Literal["sim", "visa", "serial"] = Field(description="the simulated controller, or a real one over VISA or a serial port")
    dialect: Literal["arroyo", "ilx", "thorlabs"] = Field(description="the controller's command set")
    resource: str = Field("sim", max_length=256, description="VISA resource name or serial port")
    baud_rate: Annotated[int, Field(ge=50, le=12_000_000)] | None = Field(None, description="serial baud rate, baud (default: the dialect's)")
    setpoint_c: float = Field(description="hot-end setpoint held during the run, degC")
    limits: TecLimits = Field(description="setpoint and current limits")
    thermistor: SteinhartHart | Beta | Rtd = Field(discriminator="model", description="the hot end's temperature sensor and its model")
    poll_interval_s: Annotated[float, Field(gt=0, le=60)] = Field(0.5, description="how often the controller is read, s")
    load: Literal["heater", "peltier"] = Field(
        "heater", description="what the TEC output drives: a resistive heater (heat-only drive) or a Peltier module")
    setpoint_margin_c: Annotated[float, Field(ge=0, le=100)] = Field(
        5.0, description="a setpoint stays this far below limits.max_c (the instrument's high-temperature trip), degC")
    visa_library: str | None = Field(
        None, max_length=4096, description="VISA backend: '@py' (pyvisa-py), 'path/to/device.yaml@sim' (pyvisa-sim); default: the system's (no unit)")
    max_rise_c_per_min: Annotated[float, Field(gt=0, le=1000)] | None = Field(
        60.0, description="a run fails (thermal runaway) when the hot end rises faster than this, degC per minute (None: unchecked)")
    timeout_s: Annotated[float, Field(gt=0, le=60)] = Field(2.0, description="reply timeout of one TEC query, s")

    @model_validator(mode="after")
    def _setpoint(self):
        if not self.limits.min_c <= self.setpoint_c <= self.limits.max_c:
            raise _Invalid(f"setpoint_c {self.setpoint_c} is outside limits [{self.limits.min_c}, {self.limits.max_c}]", "setpoint_c")
        return self

    @model_validator(mode="after")
    def _thermistor_reads_the_range(self):
        """Over [min_c, max_c] the sensor's resistance is measurable, monotonic in temperature (an NTC
        thermistor falls, an RTD rises) and inverts."""
        th = self.thermistor
        temps = np.linspace(self.limits.min_c, self.limits.max_c, 9)
        try:
            model = th.sensor()
            with np.errstate(all="ignore"):
                r = np.asarray(model.resistance_ohm(temps), dtype=float)
                back = np.asarray(model.temperature_c(r), dtype=float) if np.all(np.isfinite(r) & (r > 0)) else None
        except (ValueError, ArithmeticError) as exc:  # drivers' ConfigError is a ValueError
            raise _Invalid(f"the {th.model} model cannot be evaluated over the limits ({exc})", "thermistor") from None
        slope = np.diff(r) > 0 if th.model == "rtd" else np.diff(r) < 0
        if back is None or not np.all((r >= 0.1) & (r <= 1e8)) or not np.all(slope) \
                or not np.allclose(back, temps, atol=0.01):
            trend = "rise" if th.model == "rtd" else "fall"
            raise _Invalid(f"the {th.model} model gives {_excerpt([float(f'{x:.4g}') for x in r[[0, -1]]])} ohm at "
                           f"{self.limits.min_c:g} and {self.limits.max_c:g} C: the sensor must {trend} monotonically "
                           f"between 0.1 ohm and 100 Mohm over the limits and invert", "thermistor")
        return self

    @model_validator(mode="after")
    def _margin(self):
        if self.setpoint_c > self.limits.max_c - self.setpoint_margin_c:
            raise _Invalid(f"{self.setpoint_c:g} C is within setpoint_margin_c = {self.setpoint_margin_c:g} C of the "
                           f"high-temperature trip limits.max_c = {self.limits.max_c:g} C", "setpoint_c")
        return self


class Pluck(Strict):
    time_s: NonNegative = Field(le=MAX_DURATION_S, description="release time, s since the start of the run")
    amplitude_m: float = Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M, description="piston displacement at release, m")
    hold_s: Positive = Field(0.3, le=60.0, description="how long the finger pushes before releasing, s")


class Thermal(Strict):
    """Lumped thermal plant of the simulated hot end and the PID of the simulated controller."""

    heat_capacity_j_per_k: Positive = Field(150.0, le=1e6, description="heat capacity of the hot end, J/K")
    thermal_resistance_k_per_w: Positive = Field(5.0, le=1e4, description="hot end to ambient, K/W")
    heater_resistance_ohm: Positive = Field(4.0, le=1e6, description="resistance of the heater on the TEC output, ohm")
    ambient_c: float = Field(25.0, ge=-50.0, le=100.0, description="room temperature, degC")
    initial_c: Annotated[float, Field(gt=ABSOLUTE_ZERO_C, le=MAX_HOT_END_C)] | None = Field(
        None, description="hot-end temperature at start, degC; default: already settled at the setpoint")
    kp_a_per_k: NonNegative = Field(0.5, le=1e3, description="controller proportional gain, A/K")
    ki_a_per_k_s: NonNegative = Field(0.05, le=1e3, description="controller integral gain, A/(K s)")


class TecFaultSpec(Strict):
    """A fault the simulated TEC controller develops during a run (on the real driver path)."""

    time_s: Annotated[float, Field(ge=0, le=1e6)] = Field(description="when, s since the start of the run")
    kind: Literal["sensor_open", "sensor_short", "output_trip", "comm_loss", "garbled_reply", "late_reply"] = Field(
        description="sensor_open/sensor_short/output_trip/comm_loss end the run failed; garbled_reply/late_reply are survived")


class Sim(Strict):
    """What the simulated rig does: plucks, probe noise, its ADC and the hot end's thermal plant."""

    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = Field(
        0, description="seed of the simulated noise, dimensionless; null: a fresh seed for every run "
                       "(the seed used is stored in the run's metadata)")
    plucks: list[Pluck] = Field([Pluck(time_s=1.0, amplitude_m=0.002)], max_length=1000,
                                description="when the simulated finger plucks the piston in a plain recording "
                                            "(fpse-lab record without a profile); profiles, sweeps and Lab scripts "
                                            "pluck with their own steps")
    noise_v_rms: NonNegative = Field(0.002, le=10.0, description="probe + DAQ noise, V rms")
    adc_range_v: tuple[Annotated[float, Field(ge=-100, le=100)], Annotated[float, Field(ge=-100, le=100)]] = Field(
        (-10.0, 10.0), description="input range (low, high) of the simulated ADC, V; must contain the probe's output range")
    adc_bits: Annotated[int, Field(ge=8, le=32)] = Field(16, description="resolution of the simulated ADC, bits")
    thermal: Thermal = Field(Thermal(), description="the simulated hot end and controller")
    tec_faults: list[TecFaultSpec] = Field([], max_length=1000, description="faults injected into the simulated TEC controller")


class RampStep(Strict):
    """Move the TEC setpoint linearly to ``to_c`` at ``rate_c_per_min``."""

    step: Literal["ramp"] = Field(description="a setpoint ramp")
    to_c: float = Field(description="final setpoint, degC (within tec.limits)")
    rate_c_per_min: Positive = Field(le=1e4, description="ramp rate, degC per minute")


class SoakStep(Strict):
    """Wait until the hot end has stayed within ``within_c`` of the setpoint for ``for_s``."""

    step: Literal["soak"] = Field(description="wait for the temperature to settle")
    within_c: Positive = Field(1.0, le=100.0, description="stability band around the setpoint, degC")
    for_s: Positive = Field(30.0, le=MAX_DURATION_S, description="how long the temperature must stay in the band, s")
    timeout_s: Positive = Field(3600.0, le=MAX_DURATION_S, description="give up (the run fails) after this long, s")


class PluckStep(Strict):
    """Pluck the power piston: the simulated rig's finger does it; on the lab rig the user is asked."""

    step: Literal["pluck"] = Field(description="a pluck of the power piston")
    amplitude_m: float = Field(0.002, ge=-MAX_LENGTH_M, le=MAX_LENGTH_M, description="piston displacement at release, m (simulated rig)")
    hold_s: Positive = Field(0.3, le=60.0, description="how long the finger pushes before releasing, s")


class WaitStep(Strict):
    """Keep recording for ``seconds``."""

    step: Literal["wait"] = Field(description="keep recording")
    seconds: Positive = Field(le=MAX_DURATION_S, description="how long, s")


#: A ramp runs at most this fraction of ``tec.max_rise_c_per_min``: the controller follows a ramp
#: with some overshoot of its rate, which must not trip the run's own runaway guard.
RAMP_RATE_MARGIN = 0.75


def parse_temperatures(text: str) -> list[float]:
    """Temperatures from ``"START:STOP:COUNT"`` (COUNT evenly spaced, both ends included) or ``"T1,T2,..."``, in C.

    >>> parse_temperatures("100:315:6")
    [100.0, 143.0, 186.0, 229.0, 272.0, 315.0]
    """
    text = str(text).strip()
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            n = int(count)
            a, b = float(start), float(stop)
            if n < 1 or (n == 1 and a != b):
                raise ValueError
            values = [a] if n == 1 else [a + (b - a) * i / (n - 1) for i in range(n)]
        else:
            values = [float(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(f"temperatures {text!r}: expected START:STOP:COUNT (e.g. 100:315:6, COUNT >= 2 or START = STOP) "
                         f"or a list T1,T2,... in C") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"temperatures {text!r}: every temperature must be a finite number of C")
    return [round(v, 6) for v in values]


class SweepStep(Strict):
    """A temperature sweep: at each temperature ramp, soak until stable, then pluck and record each decay."""

    step: Literal["sweep"] = Field(description="a temperature sweep")
    temperatures_c: list[float] = Field(min_length=1, description='hot-end temperatures, degC (a list, or "START:STOP:COUNT")')
    plucks: Annotated[int, Field(ge=1, le=100)] = Field(3, description="plucks (decays recorded) at each temperature, dimensionless")
    rate_c_per_min: Positive = Field(SWEEP_RATE_C_PER_MIN, description="ramp rate between temperatures, degC per minute")
    settle_within_c: Positive = Field(SWEEP_SETTLE_WITHIN_C, description="stability band around each setpoint, degC")
    settle_for_s: Positive = Field(SWEEP_SETTLE_FOR_S, description="how long the hot end must stay in the band, s")
    timeout_s: Positive = Field(SWEEP_TIMEOUT_S, description="give up (the run fails) if a point is not stable by then, s")
    amplitude_m: float = Field(0.002, ge=-MAX_LENGTH_M, le=MAX_LENGTH_M, description="piston displacement at release, m (simulated rig)")
    hold_s: Positive = Field(0.3, description="how long the finger pushes before releasing, s")
    max_decay_s: Positive = Field(SWEEP_MAX_DECAY_S, description="longest record of one decay, s (a decay that never dies out)")

    @field_validator("temperatures_c", mode="before")
    @classmethod
    def _grammar(cls, value):
        return parse_temperatures(value) if isinstance(value, str) else value


ProfileStep = Annotated[RampStep | SoakStep | PluckStep | WaitStep | SweepStep, Field(discriminator="step")]


FitParameter = Literal[FIT_PARAMETERS]  # type: ignore[valid-type]  # the registry's fit names (fpse_lab.parameters)


class Fit(Strict):
    """What ``fpse-lab identify --fit`` may adjust when it fits the engine model to a decay."""

    free: list[FitParameter] = Field(["linear_damping", "cubic_damping", "gas_stiffness_factor"], min_length=1, max_length=64,
                                     description="engine parameters fitted to each free decay (the initial state is always fitted)")


NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"


class Setup(Strict):
    """A rig's setup: the engine, how it is measured and heated, and what a run does."""

    name: str = Field(min_length=1, max_length=64, json_schema_extra={"pattern": NAME_PATTERN},
                      description="the setup's name, which names its run files data/<name>-<time>.h5: "
                                  "letters, digits, '.', '_' and '-', starting with a letter or digit")
    description: str = Field("", max_length=100_000, description="free text: what the setup is and why its values are what they are")
    duration_s: Positive = Field(20.0, le=MAX_DURATION_S, description="how long a run records (without a profile), s")
    engine: Engine = Field(description="every physical parameter of the engine")
    sensor: Sensor = Field(description="the displacement probe and its DAQ")
    tec: Tec = Field(description="the hot end's temperature controller")
    sim: Sim = Field(Sim(), description="what the simulated rig does")
    fit: Fit = Field(Fit(), description="what identify --fit adjusts")
    profile: list[ProfileStep] = Field([], max_length=10_000, description="setpoint profile; when given, the run lasts until it ends")
    # The file a setup was loaded from, verbatim, and its path (fpse_lab.load_setup keeps them for the run file).
    _source_text: str | None = PrivateAttr(None)
    _source_path: str | None = PrivateAttr(None)

    @field_validator("name")
    @classmethod
    def _a_name_not_a_path(cls, name: str) -> str:
        import re
        if not re.fullmatch(NAME_PATTERN, name):
            raise ValueError(f"a setup name is a name, not a path: letters, digits, '.', '_' and '-', starting with a "
                             f"letter or digit (it names the run files data/<name>-<time>.h5), got {_excerpt(name)}")
        return name

    @model_validator(mode="after")
    def _profile_within_limits(self):
        for message, at in profile_problems(self, self.profile):
            raise _Invalid(message, "profile", *at)
        return self

    @model_validator(mode="after")
    def _a_run_that_measures(self):
        """The simulated ADC sees the whole probe output, every pluck stays on the chart, a run records samples."""
        chart = self.sensor.calibration.chart()
        if chart is None:  # a calibration file: the rig checks the chart when it reads it
            return self._records_samples()
        _check_adc_range(self.sim.adc_range_v, chart, "sim", "adc_range_v")
        for i, p in enumerate(self.sim.plucks):  # the profile's plucks: profile_problems
            off = _off_the_chart(self, p.amplitude_m)
            if off:
                raise _Invalid(off, "sim", "plucks", i, "amplitude_m")
        return self._records_samples()

    def _records_samples(self):
        initial = self.sim.thermal.initial_c
        if initial is not None and initial > self.tec.limits.max_c:
            raise _Invalid(f"{initial:g} C is above tec.limits.max_c {self.tec.limits.max_c:g} C", "sim", "thermal", "initial_c")
        if not self.profile and self.duration_s * self.sensor.sample_rate_hz < 1:
            raise _Invalid(f"a run of {self.duration_s:g} s at {self.sensor.sample_rate_hz:g} Hz records no sample", "duration_s")
        return self


def _check_adc_range(range_v, chart, *at) -> None:
    """An ADC range that clips part of the probe's output would turn those samples into NaN."""
    lo, hi = range_v
    v_lo, v_hi = chart.volts_range
    if not lo < hi:
        raise _Invalid(f"the low end {lo:g} V must be below the high end {hi:g} V", *at)
    if not (lo <= v_lo and v_hi <= hi):
        raise _Invalid(f"[{lo:g}, {hi:g}] V does not contain the probe's output on its {chart.side} side "
                       f"({v_lo:g} .. {v_hi:g} V): samples outside it would be lost", *at)


_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = 40
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 4
_SHORT.maxlevel = 2


def _excerpt(value) -> str:
    """``repr(value)`` cut to a short excerpt: a bad value may be a megabyte of text."""
    return _cut(_SHORT.repr(value), 60)


def _cut(text: str, n: int = 160) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


# --------------------------------------------------------------------------- the YAML file

class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, with the nesting it composes bounded (its composer recurses)."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested more than {MAX_YAML_DEPTH} levels deep",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _children(node) -> list:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_graph(root) -> None:
    """Bound the document as it would be expanded (aliases copied out), refuse cycles and duplicate keys.

    Iterative, memoised per node: a billion-laughs document is refused after visiting each of
    its few distinct nodes once.
    """
    def problem(text, node):
        raise yaml.composer.ComposerError(None, None, text, node.start_mark)

    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            kids = _children(node)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            if size[key] > MAX_YAML_NODES:
                problem(f"more than {MAX_YAML_NODES} values once its aliases are expanded", node)
            if depth[key] > MAX_YAML_DEPTH:
                problem(f"nested more than {MAX_YAML_DEPTH} levels deep once its aliases are expanded", node)
            continue
        if key in size:
            continue
        if key in on_path:
            problem("an alias refers to a value that contains it (a recursive structure)", node)
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, yaml.Node] = {}
            merge = None
            for k, _ in node.value:
                if isinstance(k, yaml.ScalarNode) and k.tag == "tag:yaml.org,2002:merge":
                    # two merge keys are a repeated key too: PyYAML up to 6.0.3 merged both, 6.0.5
                    # keeps the last (the first mapping's keys silently gone); one key merges several
                    if merge is not None:
                        problem(f"duplicate merge key << (first at line {merge.start_mark.line + 1}); merge several "
                                f"mappings with one: <<: [*a, *b]", k)
                    merge = k
                elif isinstance(k, yaml.ScalarNode):
                    if k.value in seen:
                        problem(f"duplicate key {_excerpt(k.value)} (first at line {seen[k.value].start_mark.line + 1})", k)
                    seen[k.value] = k
        on_path.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if id(k) not in size)


def _yaml_error(source: str, exc: yaml.YAMLError) -> UserError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    at = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
    what = getattr(exc, "problem", None) or str(exc)
    if isinstance(exc, yaml.reader.ReaderError):  # raised before any mark exists: character and offset
        code = exc.character if isinstance(exc.character, int) else ord(exc.character or "?")
        what = f"unacceptable character #x{code:04x}: {exc.reason} (character {exc.position + 1} of the file)"
    return UserError(f"{source}{at}: not valid YAML: {_cut(str(what))}")


def _load_yaml(text: str, source: str):
    """(the composed node tree, the Python value) of a setup's text, with every size bounded."""
    if len(text) > MAX_SETUP_BYTES:
        raise UserError(f"{source}: {len(text)} characters; a setup file is at most {MAX_SETUP_BYTES} bytes")
    try:
        loader = _Loader(text)
    except yaml.YAMLError as exc:  # the reader checks every character first
        raise _yaml_error(source, exc) from None
    try:
        root = loader.get_single_node()
        if root is None:
            return None, None
        _check_graph(root)
        return root, loader.construct_document(root)
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from None
    except (ValueError, OverflowError, TypeError, RecursionError) as exc:  # e.g. an integer of 5000 digits
        raise UserError(f"{source}: not a valid setup value: {_cut(str(exc))}") from None
    finally:
        loader.dispose()


def _locate(root, loc: tuple, at_key: bool = False) -> tuple[list[str], object]:
    """The setup keys of a pydantic error location and the YAML mark of the value (``at_key``: the key) there.

    Discriminator tags that pydantic puts in locations (``steinhart_hart``, ``ramp``) are not
    keys of the file and are dropped; a key absent from the file (missing, or defaulted) is
    kept and located at its parent.
    """
    node, mark, keys = root, getattr(root, "start_mark", None), []
    for i, part in enumerate(loc):
        found = None
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.value == str(part):
                    found = (k, v)
                    break
            tags = [v.value for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value in ("model", "step")
                    and isinstance(v, yaml.ScalarNode)]
            if found is None and isinstance(part, str) and part in tags:
                continue  # a union's tag
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
            found = (node.value[part], node.value[part])
        keys.append(str(part))
        if found is None:
            node = None
            continue
        key_node, node = found
        mark = (key_node if at_key and i == len(loc) - 1 else node).start_mark
    return keys, mark


def profile_problems(setup: Setup, steps) -> list[tuple[str, tuple]]:
    """What the setup's TEC cannot run among profile ``steps``: (message, (index, field)) each.

    Every ramp target and sweep temperature must lie within ``tec.limits`` and at least
    ``tec.setpoint_margin_c`` below ``max_c`` (the instrument's trip), a ramp may run at
    most ``RAMP_RATE_MARGIN`` of ``tec.max_rise_c_per_min`` (the run's runaway guard), and a
    pluck (or a sweep's plucks) must keep the target on the probe's calibration chart.
    """
    tec, problems = setup.tec, []
    lo, hi = tec.limits.min_c, tec.limits.max_c - tec.setpoint_margin_c
    for i, step in enumerate(steps):
        targets = [("to_c", step.to_c)] if isinstance(step, RampStep) else \
            [("temperatures_c", t) for t in step.temperatures_c] if isinstance(step, SweepStep) else []
        for field, t in targets:
            if not lo <= t <= hi:
                problems.append((f"{t:g} C is outside [{lo:g}, {hi:g}] C (tec.limits, and setpoint_margin_c "
                                 f"= {tec.setpoint_margin_c:g} C below the trip max_c)", (i, field)))
                break
        off = _off_the_chart(setup, step.amplitude_m) if isinstance(step, (PluckStep, SweepStep)) else None
        if off:
            problems.append((off, (i, "amplitude_m")))
        rise = tec.max_rise_c_per_min
        if isinstance(step, (RampStep, SweepStep)) and rise is not None and step.rate_c_per_min > RAMP_RATE_MARGIN * rise:
            problems.append((f"rate_c_per_min {step.rate_c_per_min:g} is above {RAMP_RATE_MARGIN:g} x "
                             f"tec.max_rise_c_per_min = {RAMP_RATE_MARGIN * rise:g} C/min (the controller's "
                             f"overshoot would trip the runaway guard)", (i, "rate_c_per_min")))
    return problems


def _off_the_chart(setup: Setup, amplitude_m: float) -> str | None:
    """Why a pluck of ``amplitude_m`` takes the target off the probe's calibration chart, or None
    (also when the chart is in a file the rig reads later)."""
    chart = setup.sensor.calibration.chart()
    if chart is None:
        return None
    lo, hi = chart.gap_range_m
    gap = setup.sensor.standoff_m - setup.sensor.direction * amplitude_m
    if lo <= gap <= hi:
        return None
    return (f"a pluck of {amplitude_m:g} m takes the target to a gap of {gap:g} m, off the "
            f"{chart.side} side of the probe's calibration ({lo:g} .. {hi:g} m)")


def _where(loc) -> str:
    return ".".join(str(part) for part in loc) or "(top level)"


def _known_keys(loc: tuple) -> list[str]:
    """The keys the schema allows in the mapping at ``loc`` (empty where it cannot tell)."""
    model = Setup
    for part in loc:
        if isinstance(part, int):
            continue
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return []
        ann = field.annotation
        while get_origin(ann) in (list, tuple, Annotated):
            ann = get_args(ann)[0]
        model = ann
    return list(getattr(model, "model_fields", {}))


def _validation_error(exc: ValidationError, root, source: str) -> UserError:
    errors = exc.errors()
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])  # a typo first: it explains the rest
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    loc = tuple(err["loc"])
    cause = (err.get("ctx") or {}).get("error")
    if isinstance(cause, _Invalid):
        loc, msg = loc + cause.at, str(cause)
    elif err["type"] == "extra_forbidden":
        close = difflib.get_close_matches(str(loc[-1]), _known_keys(loc[:-1]), n=1)
        msg = "unknown key" + (f" (did you mean {close[0]!r}?)" if close else "")
    elif err["type"] == "missing":
        msg = "missing key"
    elif err["type"] == "value_error":
        msg = err["msg"].removeprefix("Value error, ")
    else:
        msg = f"{err['msg']}, got {_excerpt(err['input'])}"
    keys, mark = _locate(root, loc, at_key=err["type"] == "extra_forbidden")
    at = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
    return UserError(f"{source}{at}: {_where(keys)}: {msg}{more}")


def parse_setup(text: str, source: str = "<setup>") -> Setup:
    """Validate setup text; errors name ``source``, the line and column, the key and the value.

    Raises
    ------
    UserError
        For text that is not a setup: too large, not YAML, nested or aliased beyond the
        bounds, duplicate or unknown keys, missing keys, wrong types, values out of their
        physical range or inconsistent with each other.
    """
    root, raw = _load_yaml(text, source)
    if not isinstance(raw, dict):
        what = "an empty file" if raw is None else type(raw).__name__
        raise UserError(f"{source}: a setup must be a mapping of keys, got {what}")
    try:
        return Setup.model_validate(raw)
    except ValidationError as exc:
        raise _validation_error(exc, root, source) from None


def read_setup_text(path: str | Path) -> str:
    """The text of a setup file: a regular file of at most ``MAX_SETUP_BYTES`` of UTF-8, verbatim.

    Opened without blocking, so a FIFO without a writer, a device (``/dev/zero``), a socket or
    a folder is refused at once instead of hanging or filling the memory.
    """
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise UserError(f"{path}: setup file not found") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a setup file") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read setup file: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise UserError(f"{path}: is a folder, not a setup file")
        if not stat.S_ISREG(mode):
            raise UserError(f"{path}: not a regular file (a device, pipe or socket); a setup is read from a file")
    except BaseException:
        os.close(fd)
        raise
    with open(fd, "rb", closefd=True) as fh:
        try:
            data = fh.read(MAX_SETUP_BYTES + 1)
        except OSError as exc:
            raise UserError(f"{path}: cannot read setup file: {exc.strerror or exc}") from None
    if len(data) > MAX_SETUP_BYTES:
        raise UserError(f"{path}: larger than {MAX_SETUP_BYTES} bytes; a setup file is a few kilobytes of YAML")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start}); a setup file is YAML text") from None


def load_setup(path: str | Path) -> tuple[Setup, str]:
    """Read and validate a setup file; returns the model and the verbatim text.

    Raises
    ------
    UserError
        When the file cannot be read as a setup (see ``read_setup_text``) or is not a valid
        setup (see ``parse_setup``).
    """
    text = read_setup_text(path)
    return parse_setup(text, str(path)), text


# --------------------------------------------------------------------------- before a simulation

def check_simulation(setup: Setup, text: str | None = None, source: str = "<setup>") -> None:
    """Refuse a setup whose simulated engine would run away, hit a singularity or take too long.

    The simulated rig integrates the engine with an explicit method (DOP853), whose step is
    bounded by the fastest motion of the linearised engine: about ``|lambda| / 6`` steps per
    second for a stiff real mode and ``|lambda| / 0.45`` for an oscillation at the engine's
    tolerances (measured on the integrator, docs/robustness.md). The check linearises the engine
    (finite differences of ``model.engine.make_rhs``) at rest and at the largest pluck's
    displacement and velocity, at every hot-end temperature the run will see, and refuses:

    * a real eigenvalue > 0 at rest: the piston or displacer runs away from equilibrium (the
      hint names what pushes it: a negative ``extra_stiffness_n_per_m`` on the piston, or the
      working gas's pressure on the displacer's rod);
    * a displacement that closes a magnet gap or the working-gas volume (eq. 4.38, 2.18);
    * more than ``MAX_STEPS_PER_SIMULATED_S`` estimated steps per simulated second, when DOP853
      also takes more than that over the first ``STEP_CHECK_S`` of a free decay from the largest
      pluck (``_steps_taken``: the estimate is far too high where a fast motion is damped out at
      once or never made, as through a narrow cooler).

    The message names the engine parameter whose change helps most (the largest logarithmic
    sensitivity of the failing quantity) and, given ``text``, its line in the file.

    Raises
    ------
    UserError
        With one line naming ``source``, the parameter and what to do.
    """
    try:
        with np.errstate(all="ignore"):
            failure = _simulation_failure(setup.engine, _hot_temperatures_k(setup), _pluck_amplitude_m(setup),
                                          _probe_excursion_m(setup))
    except (ArithmeticError, ValueError, RuntimeError) as exc:  # LinAlgError is a ValueError
        raise UserError(f"{source}: engine: the engine's equations cannot be evaluated with these values "
                        f"({type(exc).__name__}: {_cut(str(exc), 80)}); look for a value far from the lab setups'") from None
    if failure is None:
        return
    quantity, problem, advice = failure
    (path, value, raise_it), *others = _blame(setup, quantity)
    at = ""
    if text is not None:
        try:
            root, _ = _load_yaml(text, source)
            _, mark = _locate(root, ("engine", *path))
            at = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        except UserError:
            pass
    what = "raise" if raise_it else "lower"
    also = "".join(f", or {'raise' if up else 'lower'} engine.{'.'.join(p)} = {v:g}" for p, v, up in others)
    raise UserError(f"{source}{at}: engine.{'.'.join(path)} = {value:g}: {problem}; {what} it{also} ({advice})")


def _hot_temperatures_k(setup: Setup) -> list[float]:
    """The hot-end temperatures (K) the simulated engine sees during a run."""
    if setup.tec.backend != "sim":
        return [setup.engine.hot_temperature_k]
    temps = [setup.tec.setpoint_c] + [s.to_c for s in setup.profile if isinstance(s, RampStep)]
    if setup.sim.thermal.initial_c is not None:
        temps.append(setup.sim.thermal.initial_c)
    lo, hi = min(temps), max(temps)
    return sorted({float(t) - ABSOLUTE_ZERO_C for t in np.linspace(lo, hi, 5 if hi > lo else 1)})


def _pluck_amplitude_m(setup: Setup) -> float:
    amps = [abs(p.amplitude_m) for p in setup.sim.plucks] + [abs(s.amplitude_m) for s in setup.profile if isinstance(s, PluckStep)]
    return max([1e-4, *amps])  # at least noise-level motion


def _probe_excursion_m(setup: Setup) -> float:
    """How far the target can move before it leaves the calibration (the run then fails cleanly)."""
    chart = setup.sensor.calibration.chart()
    if chart is None:  # a sheet in a file: the probe's usual range
        return 2.0 * setup.sensor.standoff_m
    lo, hi = chart.gap_range_m
    return max(setup.sensor.standoff_m - lo, hi - setup.sensor.standoff_m)


RUNAWAY_PER_S = 0.05  # a real eigenvalue above this (an e-fold in 20 s) is a runaway, below it numerically zero
_STEPS_PER_RATE_REAL = 1 / 6.0  # DOP853's stability boundary on the negative real axis is ~ -6
_STEPS_PER_RATE_OSC = 1 / 0.45  # accuracy-limited steps per radian at rtol 1e-10 (measured)
STEP_CHECK_S = 0.2  # simulated seconds integrated to confirm an estimate over the budget


def _jacobian(rhs, y) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    jac = np.zeros((4, 4))
    scale = (1e-7, 1e-5, 1e-7, 1e-5)  # m, m/s
    for j in range(4):
        h = scale[j] + 1e-7 * abs(y[j])
        e = np.zeros(4)
        e[j] = h
        jac[:, j] = (rhs(0.0, y + e) - rhs(0.0, y - e)) / (2 * h)
    return jac


def _simulation_failure(engine_cfg: Engine, temps_k, amplitude_m: float, excursion_m: float):
    """None, or (the failing quantity as a function of an Engine, what fails, what it would take)."""
    from .model import engine as model
    from .model.linear import jacobian

    def rest_eigenvalues(cfg: Engine, t_h: float) -> np.ndarray:
        return np.linalg.eigvals(jacobian(model.engine_params(cfg, hot_temperature_k=t_h)))

    def runaway_at(cfg: Engine, t_h: float) -> float:  # the largest real eigenvalue at rest, 1/s
        lam = rest_eigenvalues(cfg, t_h)
        return float(lam[np.abs(lam.imag) <= 1e-9 * np.abs(lam)].real.max(initial=0.0))

    def runaway(cfg: Engine) -> float:
        return max(0.0, *(runaway_at(cfg, t_h) for t_h in temps_k))

    def closing(cfg: Engine, reach: float) -> float:  # > 1: a displacement of `reach` closes a gap
        worst = 0.0
        for t_h in temps_k:
            p = model.engine_params(cfg, hot_temperature_k=t_h)
            a, b = p.schmidt_ab()
            worst = max(worst, reach / p.z_p0, reach / p.z_d0, (abs(a) + abs(b)) * reach)
        return worst

    def growing(cfg: Engine) -> bool:
        return any(np.any(rest_eigenvalues(cfg, t_h).real > 0) for t_h in temps_k)

    def steps(cfg: Engine) -> float:  # estimated integration steps per simulated second
        worst = 0.0
        reach = excursion_m if growing(cfg) else amplitude_m  # a growing oscillation goes until the probe loses it
        for t_h in temps_k:
            p = model.engine_params(cfg, hot_temperature_k=t_h)
            rhs = model.make_rhs(p)
            rest = float(np.abs(rest_eigenvalues(cfg, t_h)).max())
            v = rest * reach
            states = [(0, 0, x, u) for x in (-reach, 0, reach) for u in (-v, 0, v)]
            states += [(x, u, 0, 0) for x, u in ((-reach, 0), (reach, 0), (0, -v), (0, v))]
            for y in states:
                with np.errstate(all="ignore"):
                    lam = np.linalg.eigvals(_jacobian(rhs, y))
                if not np.all(np.isfinite(lam)):
                    return math.inf
                mag = np.abs(lam)
                osc = np.abs(lam.imag) > 0.1 * mag
                worst = max(worst, float(np.max(np.where(osc, mag * _STEPS_PER_RATE_OSC, mag * _STEPS_PER_RATE_REAL))))
        return worst

    def softness(cfg: Engine) -> float:  # the most negative eigenvalue of the stiffness matrix, as a positive N/m
        return max(0.0, *(-float(np.linalg.eigvals(model.linear_stiffness(model.engine_params(cfg, hot_temperature_k=t_h))).real.min())
                          for t_h in temps_k))

    def drives(cfg: Engine) -> str:  # what pushes the engine away from rest, as advice
        t_h = max(temps_k, key=lambda t: runaway_at(cfg, t))
        k = model.linear_stiffness(model.engine_params(cfg, hot_temperature_k=t_h))
        said = []
        if k[1, 1] < 0:  # the piston's own stiffness: magnets + gas spring (both > 0) + extra_stiffness_n_per_m
            said.append("the stiffness of the magnets and the gas must outweigh extra_stiffness_n_per_m")
        if k[0, 0] < 0:  # the displacer's: magnets + the rod's A_r P_m (gamma c - b), eq. 2.28-2.30
            said.append("the stiffness of the displacer's magnets and its rod's gas spring must outweigh the "
                        "working gas's pressure on the rod")
        return "; ".join(said) or ("the working gas couples the displacer and the piston so that each pushes the "
                                   "other away from rest: the magnets and the damping must outweigh that drive")

    rate = runaway(engine_cfg)
    if rate > RUNAWAY_PER_S:
        return (softness if softness(engine_cfg) > 0 else runaway, f"the simulated engine has no equilibrium it returns to (a mode leaves rest at "
                         f"{rate:.3g} 1/s, doubling every {math.log(2) / rate:.2g} s)",
                drives(engine_cfg))
    reach = excursion_m if growing(engine_cfg) else amplitude_m
    ratio = closing(engine_cfg, reach)
    if ratio >= 0.9:
        return (lambda cfg: closing(cfg, reach),
                f"a displacement of {reach * 1e3:.3g} mm nearly closes a magnet gap or the working-gas volume "
                f"(the engine's equations are singular there)", "the run's plucks must stay well inside both")
    n = steps(engine_cfg)
    if n <= MAX_STEPS_PER_SIMULATED_S:
        return None
    taken = _steps_taken(engine_cfg, temps_k, reach)  # the estimate can be far too high: the integrator decides
    if taken is None:
        return None
    return (steps, f"the simulated engine is too stiff to integrate in time: its fastest motion needs about "
                   f"{n:.3g} integration steps per simulated second ({taken})",
            f"the simulated rig takes at most {MAX_STEPS_PER_SIMULATED_S}")


def _steps_taken(engine_cfg: Engine, temps_k, reach: float) -> str | None:
    """None if DOP853 integrates the free engine, released from rest at ``+-reach``, in at most
    ``MAX_STEPS_PER_SIMULATED_S`` steps per simulated second over its first ``STEP_CHECK_S`` at every
    temperature; else what it took, in words. The simulator's own count, for an engine whose step
    estimate is over the budget.

    The estimate sets the two pistons' velocities each on its own, the other at rest. Through a
    narrow cooler that is a flow the engine never makes: the flow loss drags the displacer along
    with the piston (config2 with a 1e-6 m^2 flow area: 428,000 steps per simulated second
    estimated, 375 taken). Counting stops at twice the budget, where the simulated rig ends a run.
    """
    from .model import engine as model
    from .model.integrate import IntegrationError, dop853

    budget = MAX_STEPS_PER_SIMULATED_S * STEP_CHECK_S
    for t_h in temps_k:
        rhs = model.make_inline_rhs(model.engine_params(engine_cfg, hot_temperature_k=t_h))
        for x in (reach, -reach):
            try:
                sol = dop853(rhs, [0.0, STEP_CHECK_S], [0.0, 0.0, x, 0.0], model.RTOL, model.ATOL, max_steps=int(2 * budget))
            except IntegrationError as exc:  # the budget exhausted, or the state no longer finite
                return f"DOP853 stops {exc.t:.3g} s into a free decay: {exc.reason}"
            taken = len(sol.steps) - 1 + sol.rejected
            if taken > budget:
                return f"DOP853 takes {taken / STEP_CHECK_S:.3g} in the first {STEP_CHECK_S:g} s of a free decay"
    return None


def _engine_leaves(data: dict, prefix=()):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from _engine_leaves(value, prefix + (key,))
        elif isinstance(value, float) and value != 0.0:
            yield prefix + (key,), value


def _blame(setup: Setup, quantity, n: int = 3) -> list[tuple[tuple[str, ...], float, bool]]:
    """The ``n`` engine parameters with the largest log-sensitivity of ``quantity``: (path, value, raising it helps)."""
    base_data = setup.engine.model_dump()
    with np.errstate(all="ignore"):
        base = quantity(setup.engine)
    found = []
    for path, value in _engine_leaves(base_data):
        for factor in (2.0, 0.5):
            data = setup.engine.model_dump()
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = value * factor
            try:
                cfg = Engine.model_validate(data)
                with np.errstate(all="ignore"):
                    moved = quantity(cfg)
            except (ValidationError, ValueError, ArithmeticError):
                continue
            if math.isfinite(moved) and math.isfinite(base) and moved > 0 and base > 0:
                sens = math.log(moved / base) / math.log(factor)
                if abs(sens) > 1e-3:
                    found.append((abs(sens), path, value, (sens < 0) != (value < 0)))  # scaling a negative value raises it when < 1
            break
    found.sort(key=lambda f: -f[0])
    if not found:  # nothing moves it (e.g. not finite at all): the piston's mass is the usual cure
        return [(("piston", "added_mass_kg"), setup.engine.piston.added_mass_kg, True)]
    return [(path, value, up) for _, path, value, up in found[:n]]
