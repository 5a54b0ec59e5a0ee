"""Setup files: the pydantic models that are the single source of truth for a rig's setup.

A setup is a YAML file with ``name``, ``description``, ``engine`` (every physical parameter of
the rig, SI units in the field names), ``sensor`` (the Philtec probe and how it is read),
``tec`` (the temperature controller), ``sim`` (what the simulated rig does) and
``duration_s``. Unknown keys, wrong types and out-of-range values are errors that name the
file, the key and the value: ``load_setup`` raises ``UserError`` for all of them.
``fpse-lab schema`` prints the JSON schema for editors.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from .errors import UserError
from .parameters import FIT_PARAMETERS

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Magnet(Strict):
    """A repulsive magnet pair (eq. 4.38): two equal coaxial cylinders."""

    flux_density_t: Positive = Field(1.32, description="B0 of the magnets, T (Appendix B: 1.32 T)")
    radius_m: Positive = Field(description="magnet radius R, m")
    thickness_m: Positive = Field(description="magnet thickness t, m")
    convention: Literal["thesis", "remanence"] = Field(
        "thesis", description="magnetization from B0: 'thesis' M = 2 B0/mu0 (Appendix B), 'remanence' M = B0/mu0")
    strength_factor: Positive = Field(1.0, description="effective multiplier on M^2 R^4 (1 = as computed from B0, R)")


class Moving(Strict):
    """A moving element (displacer or power piston) with its magnetic spring."""

    mass_kg: Positive = Field(description="mass of the piston itself, kg (m_d or m_p)")
    added_mass_kg: NonNegative = Field(0.0, description="magnet, holder and rod carried with it, kg (m_da or m_pa)")
    diameter_m: Positive = Field(description="diameter whose area the gas pressure acts on, m")
    magnet: Magnet

    @property
    def total_mass_kg(self) -> float:
        return self.mass_kg + self.added_mass_kg

    @property
    def area_m2(self) -> float:
        return math.pi * self.diameter_m**2 / 4.0


class Rod(Strict):
    """Optional displacer gas-spring rod (eq. 2.25-2.30); absent in the lab rig."""

    diameter_m: NonNegative = Field(0.0, description="rod diameter, m (0 = no rod)")
    spring_volume_m3: Positive = Field(3.18e-5, description="mean gas-spring volume V_sm, m^3")
    gamma: Positive = Field(1.4, description="adiabatic exponent of the spring gas")


class Cooler(Strict):
    """The channel the working gas flows through (eq. 2.32-2.43)."""

    flow_area_m2: Positive = Field(description="A_k of eq. 2.43, m^2")
    outer_diameter_m: Positive = Field(description="outer diameter of the annulus, m (D_o)")
    inner_diameter_m: Positive = Field(description="inner diameter of the annulus, m (D_i)")
    length_m: Positive = Field(description="length of the flow passage L, m")
    head_loss: NonNegative = Field(description="head-loss coefficient k_h")
    fanning_coefficient: Positive = Field(0.0457, description="C_f of f_f = C_f Re^n (Martini)")
    fanning_exponent: float = Field(-0.2, description="n of f_f = C_f Re^n (Martini)")
    friction_model: Literal["reynolds", "turbulent"] = Field(
        "reynolds", description="'reynolds': laminar 16/Re below the crossover, C_f Re^n above; 'turbulent': C_f Re^n always")

    @model_validator(mode="after")
    def _annulus(self):
        if self.inner_diameter_m >= self.outer_diameter_m:
            raise ValueError(f"inner_diameter_m ({self.inner_diameter_m}) must be less than outer_diameter_m ({self.outer_diameter_m})")
        return self

    @property
    def hydraulic_diameter_m(self) -> float:
        return self.outer_diameter_m - self.inner_diameter_m


class Load(Strict):
    """Load on the power piston: F = -(f_l + f_c x_p^2) xdot_p (Ulusoy A.6, deviation x_p)."""

    linear_damping_n_s_per_m: NonNegative = Field(description="f_l, N s/m")
    cubic_damping_n_s_per_m3: NonNegative = Field(0.0, description="f_c, N s/m^3")


class Effective(Strict):
    """Effective parameters by which a rig departs from the printed model (1 / 0 = none)."""

    gas_stiffness_factor: NonNegative = Field(1.0, description="fraction of the Schmidt pressure force acting on the piston (leakage)")
    extra_stiffness_n_per_m: float = Field(0.0, description="linear spring on the piston about equilibrium, N/m (negative softens)")


class Engine(Strict):
    displacer: Moving
    piston: Moving
    rod: Rod = Rod()
    compression_volume_m3: Positive = Field(description="mean compression volume V_cm, m^3")
    expansion_volume_m3: Positive = Field(description="mean expansion volume V_em, m^3")
    heater_volume_m3: NonNegative = 0.0
    regenerator_volume_m3: NonNegative = 0.0
    cooler_volume_m3: NonNegative = 0.0
    mean_pressure_pa: Positive = Field(description="P_m, Pa")
    cold_temperature_k: Positive = Field(description="T_k, K")
    hot_temperature_k: Positive = Field(description="T_h, K, used when no TEC drives the hot end (model, stability)")
    gas_density_kg_m3: Positive = Field(description="rho of eq. 2.33, kg/m^3")
    gravity_m_s2: Positive = 9.81
    cooler: Cooler
    load: Load
    displacer_friction_n_s_per_m: NonNegative = Field(0.0, description="linear friction on the displacer rod, N s/m")
    effective: Effective = Effective()


class Calibration(Strict):
    """The probe's calibration sheet: output voltage against gap, and the branch used."""

    side: Literal["near", "far"]
    gap_m: list[float] = Field([], min_length=4)
    volts: list[float] = Field([], min_length=4)
    file: str | None = Field(None, description="CSV calibration sheet (columns gap_m|gap_mm|gap_um, volts), "
                             "instead of gap_m/volts; relative to the setup file's folder")
    peak_v: Annotated[float, Field(gt=0, le=100)] | None = Field(
        None, description="probe output at the optical peak measured in situ, V: rescales the sheet (gain normalisation)")

    @model_validator(mode="after")
    def _lengths(self):
        if self.file is not None and (self.gap_m or self.volts):
            raise ValueError("give either file or gap_m/volts, not both")
        if self.file is None and len(self.gap_m) < 4:
            raise ValueError("give gap_m and volts (at least 4 points each) or a calibration file")
        if len(self.gap_m) != len(self.volts):
            raise ValueError(f"gap_m has {len(self.gap_m)} points but volts has {len(self.volts)}")
        return self


class Sensor(Strict):
    backend: Literal["sim", "nidaqmx", "serial"]
    channel: str = Field("sim/ai0", description="DAQ channel (Dev1/ai0) or serial port (/dev/ttyUSB0)")
    sample_rate_hz: Annotated[float, Field(gt=0, le=1e6)]
    range_v: tuple[float, float] = Field((0.0, 5.0), description="DAQ input range, V (nidaqmx; the probe outputs 0-5 V)")
    baud_rate: Annotated[int, Field(gt=0)] = 115200
    standoff_m: Positive = Field(description="probe-to-target gap with the piston at rest, m")
    direction: Literal[1, -1] = Field(1, description="displacement = direction * (standoff_m - gap): +1 when motion toward the probe is positive")
    calibration: Calibration
    terminal_config: Literal["rse", "nrse", "differential", "pseudo_differential"] = Field(
        "differential", description="DAQ input terminal configuration (nidaqmx): differential avoids the probe's ground loop")


class SteinhartHart(Strict):
    model: Literal["steinhart_hart"]
    a: float
    b: float
    c: float


class Beta(Strict):
    model: Literal["beta"]
    r0_ohm: Positive
    t0_c: float = 25.0
    beta_k: Positive


class Rtd(Strict):
    """Platinum RTD, Callendar-Van Dusen (IEC 60751: R = R0 (1 + a t + b t^2 [+ c (t - 100) t^3 below 0 C]))."""

    model: Literal["rtd"]
    r0_ohm: Annotated[float, Field(gt=0, le=1e4)] = Field(100.0, description="resistance at 0 C, ohm (Pt100: 100)")
    a: Annotated[float, Field(gt=0, le=1e-2)] = Field(3.9083e-3, description="A, 1/C (IEC 60751: 3.9083e-3)")
    b: Annotated[float, Field(ge=-1e-5, le=1e-5)] = Field(-5.775e-7, description="B, 1/C^2 (IEC 60751: -5.775e-7)")
    c: Annotated[float, Field(ge=-1e-10, le=1e-10)] = Field(-4.183e-12, description="C, 1/C^4, below 0 C only (IEC 60751: -4.183e-12)")


class TecLimits(Strict):
    min_c: float
    max_c: float
    current_limit_a: Positive

    @model_validator(mode="after")
    def _order(self):
        if self.min_c >= self.max_c:
            raise ValueError(f"min_c ({self.min_c}) must be below max_c ({self.max_c})")
        return self


class Tec(Strict):
    backend: Literal["sim", "visa", "serial"]
    dialect: Literal["arroyo", "ilx", "thorlabs"]
    resource: str = Field("sim", description="VISA resource name or serial port")
    baud_rate: Annotated[int, Field(gt=0)] | None = Field(None, description="serial baud rate (default: the dialect's)")
    setpoint_c: float = Field(description="hot-end setpoint held during the run, degC")
    limits: TecLimits
    thermistor: SteinhartHart | Beta | Rtd = Field(discriminator="model")
    poll_interval_s: Annotated[float, Field(gt=0, le=60)] = 0.5
    load: Literal["heater", "peltier"] = Field(
        "heater", description="what the TEC output drives: a resistive heater (heat-only drive) or a Peltier module")
    setpoint_margin_c: Annotated[float, Field(ge=0, le=100)] = Field(
        5.0, description="a setpoint stays this far below limits.max_c (the instrument's high-temperature trip), degC")
    visa_library: str | None = Field(
        None, description="VISA backend: '@py' (pyvisa-py), 'path/to/device.yaml@sim' (pyvisa-sim); default: the system's")
    max_rise_c_per_min: Annotated[float, Field(gt=0, le=1000)] | None = Field(
        60.0, description="a run fails (thermal runaway) when the hot end rises faster than this, degC/min (None: unchecked)")
    timeout_s: Annotated[float, Field(gt=0, le=60)] = Field(2.0, description="reply timeout of one TEC query, s")

    @model_validator(mode="after")
    def _setpoint(self):
        if not self.limits.min_c <= self.setpoint_c <= self.limits.max_c:
            raise ValueError(f"setpoint_c {self.setpoint_c} is outside limits [{self.limits.min_c}, {self.limits.max_c}]")
        return self

    @model_validator(mode="after")
    def _margin(self):
        if self.setpoint_c > self.limits.max_c - self.setpoint_margin_c:
            raise ValueError(f"setpoint_c {self.setpoint_c} is within setpoint_margin_c {self.setpoint_margin_c} of the "
                             f"high-temperature trip limits.max_c {self.limits.max_c}")
        return self


class Pluck(Strict):
    time_s: NonNegative = Field(description="release time, s since the start of the run")
    amplitude_m: float = Field(description="piston displacement at release, m")
    hold_s: Positive = Field(0.3, description="how long the finger pushes before releasing, s")


class Thermal(Strict):
    """Lumped thermal plant of the simulated hot end and the PID of the simulated controller."""

    heat_capacity_j_per_k: Positive = Field(150.0, description="heat capacity of the hot end, J/K")
    thermal_resistance_k_per_w: Positive = Field(5.0, description="hot end to ambient, K/W")
    heater_resistance_ohm: Positive = Field(4.0, description="resistance of the heater on the TEC output, ohm")
    ambient_c: float = 25.0
    initial_c: float | None = Field(
        None, description="hot-end temperature at start, degC; default: already settled at the setpoint")
    kp_a_per_k: NonNegative = Field(0.5, description="controller proportional gain, A/K")
    ki_a_per_k_s: NonNegative = Field(0.05, description="controller integral gain, A/(K s)")


class TecFaultSpec(Strict):
    """A fault the simulated TEC controller develops during a run (on the real driver path)."""

    time_s: Annotated[float, Field(ge=0, le=1e6)] = Field(description="when, s since the start of the run")
    kind: Literal["sensor_open", "sensor_short", "output_trip", "comm_loss", "garbled_reply", "late_reply"] = Field(
        description="sensor_open/sensor_short/output_trip/comm_loss end the run failed; garbled_reply/late_reply are survived")


class Sim(Strict):
    seed: int | None = Field(0, description="noise seed of the simulated instruments; null: a fresh seed for every run "
                                            "(the seed used is stored in the run's metadata)")
    plucks: list[Pluck] = Field([Pluck(time_s=1.0, amplitude_m=0.002)],
                                description="when the simulated finger plucks the piston in a plain recording "
                                            "(fpse-lab record without a profile); profiles, sweeps and Lab scripts "
                                            "pluck with their own steps")
    noise_v_rms: NonNegative = Field(0.002, description="probe + DAQ noise, V rms")
    adc_range_v: tuple[float, float] = (-10.0, 10.0)
    adc_bits: Annotated[int, Field(ge=8, le=32)] = 16
    thermal: Thermal = Thermal()
    tec_faults: list[TecFaultSpec] = Field([], description="faults injected into the simulated TEC controller")


class RampStep(Strict):
    """Move the TEC setpoint linearly to ``to_c`` at ``rate_c_per_min``."""

    step: Literal["ramp"]
    to_c: float = Field(description="final setpoint, degC")
    rate_c_per_min: Positive = Field(description="ramp rate, degC per minute")


class SoakStep(Strict):
    """Wait until the hot end has stayed within ``within_c`` of the setpoint for ``for_s``."""

    step: Literal["soak"]
    within_c: Positive = Field(1.0, description="stability band around the setpoint, degC")
    for_s: Positive = Field(30.0, description="how long the temperature must stay in the band, s")
    timeout_s: Positive = Field(3600.0, description="give up (the run fails) after this long, s")


class PluckStep(Strict):
    """Pluck the power piston: the simulated rig's finger does it; on the lab rig the user is asked."""

    step: Literal["pluck"]
    amplitude_m: float = Field(0.002, description="piston displacement at release, m (simulated rig)")
    hold_s: Positive = Field(0.3, description="how long the finger pushes before releasing, s")


class WaitStep(Strict):
    """Keep recording for ``seconds``."""

    step: Literal["wait"]
    seconds: Positive


# Defaults of a temperature sweep (the `sweep` step, `fpse-lab sweep`, `Lab.sweep`); docs/run-file.md has the times they give.
#: A ramp runs at most this fraction of ``tec.max_rise_c_per_min``: the controller follows a ramp
#: with some overshoot of its rate, which must not trip the run's own runaway guard.
RAMP_RATE_MARGIN = 0.75
SWEEP_RATE_C_PER_MIN = 30.0  # half the configs' max_rise_c_per_min (a ramp runs at most 0.75 of it)
SWEEP_SETTLE_WITHIN_C = 0.5
SWEEP_SETTLE_FOR_S = 10.0
SWEEP_TIMEOUT_S = 1800.0
SWEEP_MAX_DECAY_S = 30.0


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

    step: Literal["sweep"]
    temperatures_c: list[float] = Field(min_length=1, description='hot-end temperatures, degC: a list, or "START:STOP:COUNT"')
    plucks: Annotated[int, Field(ge=1, le=100)] = Field(3, description="plucks (decays recorded) at each temperature")
    rate_c_per_min: Positive = Field(SWEEP_RATE_C_PER_MIN, description="ramp rate between temperatures, degC per minute")
    settle_within_c: Positive = Field(SWEEP_SETTLE_WITHIN_C, description="stability band around each setpoint, degC")
    settle_for_s: Positive = Field(SWEEP_SETTLE_FOR_S, description="how long the hot end must stay in the band, s")
    timeout_s: Positive = Field(SWEEP_TIMEOUT_S, description="give up (the run fails) if a point is not stable by then, s")
    amplitude_m: float = Field(0.002, description="piston displacement at release, m (simulated rig)")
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

    free: list[FitParameter] = Field(["linear_damping", "cubic_damping", "gas_stiffness_factor"], min_length=1,
                                     description="engine parameters fitted to each free decay (the initial state is always fitted)")


class Setup(Strict):
    name: str = Field(min_length=1)
    description: str = ""
    duration_s: Positive = 20.0
    engine: Engine
    sensor: Sensor
    tec: Tec
    sim: Sim = Sim()
    fit: Fit = Fit()
    profile: list[ProfileStep] = Field([], description="setpoint profile; when given, the run lasts until it ends")
    # The file a setup was loaded from, verbatim, and its path (fpse_lab.load_setup keeps them for the run file).
    _source_text: str | None = PrivateAttr(None)
    _source_path: str | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _profile_within_limits(self):
        lim = self.tec.limits
        for i, step in enumerate(self.profile):
            if isinstance(step, RampStep) and not lim.min_c <= step.to_c <= lim.max_c:
                raise ValueError(f"profile step {i}: ramp to_c {step.to_c} is outside tec limits [{lim.min_c}, {lim.max_c}]")
            for t in step.temperatures_c if isinstance(step, SweepStep) else ():
                if not lim.min_c <= t <= lim.max_c:
                    raise ValueError(f"profile step {i}: sweep temperature {t} is outside tec limits [{lim.min_c}, {lim.max_c}]")
            rise = self.tec.max_rise_c_per_min
            if isinstance(step, (RampStep, SweepStep)) and rise is not None and step.rate_c_per_min > RAMP_RATE_MARGIN * rise:
                raise ValueError(f"profile step {i}: rate_c_per_min {step.rate_c_per_min:g} is above {RAMP_RATE_MARGIN:g} x "
                                 f"tec.max_rise_c_per_min = {RAMP_RATE_MARGIN * rise:g} C/min (the controller's "
                                 f"overshoot would trip the runaway guard)")
        return self


def _where(loc) -> str:
    return ".".join(str(part) for part in loc) or "(top level)"


def parse_setup(text: str, source: str = "<setup>") -> Setup:
    """Validate setup text; errors name ``source``, the key and the value."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise UserError(f"{source}: not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(raw, dict):
        raise UserError(f"{source}: a setup must be a mapping of keys, got {type(raw).__name__}")
    try:
        return Setup.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "missing key"
        else:
            msg = f"{err['msg']}, got {err['input']!r}"
        raise UserError(f"{source}: {_where(err['loc'])}: {msg}{more}") from None


def load_setup(path: str | Path) -> tuple[Setup, str]:
    """Read and validate a setup file; returns the model and the verbatim text."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: setup file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read setup file: {exc}") from None
    return parse_setup(text, str(path)), text
