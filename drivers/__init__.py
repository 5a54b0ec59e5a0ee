"""The hardware layer of fpse-lab; importable and testable alone (it never imports fpse_lab).

    drivers.daq     analog inputs: AnalogInput protocol; sim, NI-DAQmx, serial backends
    drivers.probe   Philtec probe calibration chart, reader, simulated probe output
    drivers.tec     TEC controllers: dialects, transports, controller, emulator, thermistors
    drivers/sims/   pyvisa-sim device files (YAML) for the dialects' protocol tests
    drivers.errors  DriverError, LimitError, ConfigError, CommError, IdentityError, TecFault

Reference: docs/drivers.md.
"""
