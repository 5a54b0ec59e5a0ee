"""The rig a setup describes: the Philtec probe on its DAQ, the TEC controller, and for the
simulated rig the physics behind them.

Backends are swapped, never branched on inside the acquisition loop (ophyd-async style): the
loop sees a ``PhiltecProbe`` and a ``TECController`` whichever backend the setup names. The
simulated rig wires the same driver classes to simulated instruments:

    engine model (fpse_lab.model.engine) --x_p(t)--> probe_signal (Philtec curve) --volts-->
    SimAnalogInput (noise, clipping, ADC bits) --> PhiltecProbe (same calibration code as the lab)

    TECEmulator (thermal plant, PID, sensor, injected faults) <--dialect bytes--> TECController
    the emulator's true hot-end temperature --> engine model's T_h

Simulated time is the DAQ's sample clock, so ``--no-pace`` runs everything faster than real
time consistently.

`build_rig` returns a rig whose TEC is connected, identity-checked and configured (mode,
drive, limits, sensor constants) with its output OFF; if anything fails it makes the TEC
safe, closes what it opened and raises a `DriverError`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.daq.sim import SimAnalogInput
from drivers.errors import ConfigError, DriverError
from drivers.probe.philtec import PhiltecCalibration, PhiltecProbe
from drivers.probe.sim import probe_signal
from drivers.tec import DIALECTS
from drivers.tec import thermistor as thermistors
from drivers.tec.controller import TECController
from drivers.tec.transport import SIMS_DIR, LoopbackTransport, SerialTransport, VisaTransport

from ..model.engine import EngineParams, engine_params
from ..setupfile import Setup
from .simrig import EngineSource

ZERO_C_K = 273.15


@dataclass
class Rig:
    """The instruments of one run (see the module docstring).

    ``identity`` records what the run file's metadata says about the instruments:
    ``{"tec": {"identity", "serial", "dialect", "resource", "emulated"}, "daq": {...}}``;
    ``sample_rate_hz`` is the rate the DAQ actually samples at (read back from the device).
    """

    probe: PhiltecProbe
    tec: TECController
    backend: str
    tec_dialect: str
    truth: EngineSource | None = None
    sim_tec: Any = None
    truth_parameters: dict = field(default_factory=dict)
    identity: dict = field(default_factory=dict)

    @property
    def sample_rate_hz(self) -> float:
        return self.probe.sample_rate_hz

    @property
    def probe_channel(self) -> str:
        return self.probe.channel

    def start(self) -> None:
        self.probe.start()

    def true_hot_c(self) -> float:
        return self.sim_tec.true_temperature_c()

    def make_safe(self) -> bool:
        """TEC output off; True if the controller confirms it is off (never raises)."""
        return self.tec.make_safe()

    def take_incidents(self) -> list[tuple[str, dict]]:
        """The TEC's survived retries and unverifiable settings since the last call."""
        return self.tec.take_incidents()

    def close(self) -> None:
        for close in (self.probe.close, self.tec.close):
            try:
                close()
            except Exception:
                pass


def calibration(setup: Setup, base_dir: Path | None = None) -> PhiltecCalibration:
    """The probe's calibration sheet (inline or from its CSV file), gain-normalised if the
    setup gives a measured peak voltage."""
    cal = setup.sensor.calibration
    if cal.file is not None:
        sheet = PhiltecCalibration.from_csv(_resolve(cal.file, base_dir), cal.side)
    else:
        sheet = PhiltecCalibration(cal.gap_m, cal.volts, cal.side)
    return sheet if cal.peak_v is None else sheet.rescaled(cal.peak_v)


def thermistor(setup: Setup) -> thermistors.Sensor:
    """The hot end's temperature sensor model."""
    return setup.tec.thermistor.sensor()


def _resolve(path: str, base_dir: Path | None) -> Path:
    p = Path(path).expanduser()
    return p if p.is_absolute() or base_dir is None else Path(base_dir) / p


def visa_library(spec: str | None, base_dir: Path | None = None) -> str | None:
    """The pyvisa library string of ``tec.visa_library``: a pyvisa-sim file is looked for
    relative to the setup's folder, then among the files shipped in drivers/sims/."""
    if spec is None or not spec.endswith("@sim") or spec == "@sim":
        return spec
    path = _resolve(spec[: -len("@sim")], base_dir)
    if not path.is_file() and (SIMS_DIR / path.name).is_file():
        path = SIMS_DIR / path.name
    if not path.is_file():
        raise ConfigError(f"tec.visa_library: pyvisa-sim file {str(path)!r} not found")
    return f"{path}@sim"


def tec_transport(setup: Setup, base_dir: Path | None = None):
    """The transport to the lab TEC controller the setup names (VISA or serial)."""
    tec = setup.tec
    dialect = DIALECTS[tec.dialect]
    baud = tec.baud_rate or dialect.baud_rate
    if tec.backend == "visa":
        serial = tec.resource.upper().startswith("ASRL")
        return VisaTransport(tec.resource, visa_library=visa_library(tec.visa_library, base_dir),
                             baud_rate=baud if serial else None, read_termination=dialect.read_termination,
                             write_termination=dialect.write_termination, timeout_ms=int(tec.timeout_s * 1000))
    return SerialTransport(tec.resource, baud_rate=baud, read_termination=dialect.read_termination,
                           write_termination=dialect.write_termination, timeout_s=tec.timeout_s)


def tec_controller(setup: Setup, transport, clock=time.monotonic) -> TECController:
    """A `TECController` with the setup's limits and safety settings (not yet connected)."""
    tec = setup.tec
    return TECController(DIALECTS[tec.dialect], transport, min_c=tec.limits.min_c, max_c=tec.limits.max_c,
                         setpoint_margin_c=tec.setpoint_margin_c, max_rise_c_per_min=tec.max_rise_c_per_min,
                         clock=clock, resource=tec.resource)


def configure_tec(setup: Setup, tec: TECController) -> None:
    """Mode, drive (``tec.load``), limits and sensor constants, read back."""
    tec.configure(load=setup.tec.load, current_limit_a=setup.tec.limits.current_limit_a, sensor=thermistor(setup))


def _emulator(setup: Setup, clock):
    from drivers.tec.sim import TECEmulator

    tec_cfg, sim = setup.tec, setup.sim
    th = sim.thermal
    settled = th.initial_c is None
    return TECEmulator(
        DIALECTS[tec_cfg.dialect], clock=clock, sensor=thermistor(setup),
        heat_capacity_j_per_k=th.heat_capacity_j_per_k, thermal_resistance_k_per_w=th.thermal_resistance_k_per_w,
        heater_resistance_ohm=th.heater_resistance_ohm, ambient_c=th.ambient_c,
        initial_c=tec_cfg.setpoint_c if settled else th.initial_c, settled=settled,
        kp_a_per_k=th.kp_a_per_k, ki_a_per_k_s=th.ki_a_per_k_s, current_limit_a=tec_cfg.limits.current_limit_a,
        low_limit_c=tec_cfg.limits.min_c, high_limit_c=tec_cfg.limits.max_c, seed=sim.seed,
        heatcool="HEAT" if tec_cfg.load == "heater" and DIALECTS[tec_cfg.dialect].heat_only else "BOTH",
        faults=[(f.time_s, f.kind) for f in sim.tec_faults],
    )


def _probe_input(setup: Setup):
    s = setup.sensor
    if s.backend == "nidaqmx":
        from drivers.daq.nidaqmx import NIDAQAnalogInput
        ai = NIDAQAnalogInput(s.channel, s.sample_rate_hz, range_v=tuple(s.range_v), terminal_config=s.terminal_config)
        return ai, ai.identity
    from drivers.daq.serial import SerialAnalogInput
    ai = SerialAnalogInput(s.channel, s.sample_rate_hz, baud_rate=s.baud_rate)
    return ai, {"backend": "serial", "channel": s.channel, "baud_rate": s.baud_rate, "sample_rate_hz": s.sample_rate_hz}


def build_rig(setup: Setup, pace: bool = True, base_dir: Path | None = None) -> Rig:
    """The rig of ``setup``: simulated instruments where it says ``sim``, the lab's otherwise.

    Parameters
    ----------
    setup : Setup
        The validated setup.
    pace : bool
        The simulated DAQ delivers samples in real time.
    base_dir : Path, optional
        Folder that relative file names in the setup (calibration sheet, pyvisa-sim file)
        are relative to: the setup file's folder (default: the working directory).

    Returns
    -------
    Rig
        TEC connected, identity-checked, configured, output off.

    Raises
    ------
    DriverError
        Anything that failed; the TEC was made safe and everything opened was closed.
    """
    opened: list = []
    tec = None
    try:
        cal = calibration(setup, base_dir)
        tec_cfg = setup.tec
        sensor_sim, tec_sim = setup.sensor.backend == "sim", tec_cfg.backend == "sim"
        clock = _SampleClock(wall=not sensor_sim)
        sim_tec = None
        if tec_sim:
            sim_tec = _emulator(setup, clock)
            transport = LoopbackTransport(sim_tec)
        else:
            transport = tec_transport(setup, base_dir)
        opened.append(transport)
        tec = tec_controller(setup, transport, clock=clock if tec_sim else time.monotonic)
        tec.connect()
        configure_tec(setup, tec)
        tec.output(False)
        opened[-1] = tec  # closing the controller closes its transport (and returns it to local)

        truth, params = None, None
        if sensor_sim:
            params: EngineParams = engine_params(setup.engine)
            hot_k = (lambda: sim_tec.true_temperature_c() + ZERO_C_K) if sim_tec is not None else None
            truth = EngineSource(params, setup.sim.plucks, hot_temperature_k=hot_k)
            signal = probe_signal(truth.displacement, cal, setup.sensor.standoff_m, setup.sensor.direction)
            ai = SimAnalogInput(signal, setup.sensor.sample_rate_hz, channel=setup.sensor.channel,
                                noise_v_rms=setup.sim.noise_v_rms, range_v=tuple(setup.sim.adc_range_v),
                                bits=setup.sim.adc_bits, seed=setup.sim.seed, pace=pace)
            clock.source = ai
            daq_identity = {"backend": "sim", "channel": ai.channel, "sample_rate_hz": ai.sample_rate_hz,
                            "range_v": list(ai.range_v), "bits": ai.bits}
        else:
            ai, daq_identity = _probe_input(setup)
        opened.append(ai)
        probe = PhiltecProbe(ai, cal, setup.sensor.standoff_m, setup.sensor.direction)
    except BaseException as exc:
        if tec is not None:
            tec.make_safe()
        for thing in reversed(opened):
            try:
                thing.close()
            except Exception:
                pass
        if isinstance(exc, DriverError) or not isinstance(exc, Exception):
            raise
        raise DriverError(f"building the rig failed: {exc}") from exc
    backend = "sim" if sensor_sim and tec_sim else ("lab" if not (sensor_sim or tec_sim) else "mixed")
    parameters = {} if params is None else {k: getattr(params, k) for k in params.__dataclass_fields__}
    if params is not None:
        parameters.update(z_d0=params.z_d0, z_p0=params.z_p0)
    identity = {"tec": {**tec.identity_info, "emulated": tec_sim}, "daq": daq_identity}
    return Rig(probe=probe, tec=tec, backend=backend, tec_dialect=tec_cfg.dialect, truth=truth, sim_tec=sim_tec,
               truth_parameters=parameters, identity=identity)


class _SampleClock:
    """Time for the simulated TEC: the simulated DAQ's next sample time, or wall time beside a lab DAQ."""

    def __init__(self, wall: bool):
        self._t0 = time.monotonic() if wall else None
        self.source = None

    def __call__(self) -> float:
        if self._t0 is not None:
            return time.monotonic() - self._t0
        return 0.0 if self.source is None else self.source.next_sample_time_s
