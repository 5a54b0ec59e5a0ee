# pyvisa-sim device file: Thorlabs TED4015 over USB-TMC (drivers/tec/thorlabs.py).
# Every write is "<command>;:SYST:ERR?": pyvisa-sim splits it at ";", the command is silent and
# :SYST:ERR? answers '+0,"No error"', as the driver checks it.
spec: "1.0"
devices:
  ted4015:
    eom:
      USB INSTR:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: "SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-113,"Undefined header"'
    dialogues:
      - q: "*IDN?"
        r: "THORLABS,TED4015,M00463911,2.0.0"
      - q: "UNIT:TEMP C"
      - q: "SOUR:FUNC TEMP"
      - q: ":SYST:ERR?"
        r: '+0,"No error"'
      - q: "SOUR:FUNC?"
        r: "TEMP"
      - q: "MEAS:TEMP?"
        r: "+2.498700E+01"
      - q: "MEAS:CURR?"
        r: "+1.250000E-01"
      - q: "MEAS:VOLT?"
        r: "+5.000000E-01"
      - q: "STAT:MEAS:COND?"
        r: "0"
    properties:
      setpoint:
        default: 25.0
        getter:
          q: "SOUR:TEMP?"
          r: "{:+.6E}"
        setter:
          q: "SOUR:TEMP {:f}C"
        specs:
          min: 0
          max: 340
          type: float
      output:
        default: 0
        getter:
          q: "OUTP?"
          r: "{:d}"
        setter:
          q: "OUTP {:d}"
        specs:
          valid: [0, 1]
          type: int
      low_limit:
        default: 0.0
        getter:
          q: "SOUR:TEMP:LIM:LOW?"
          r: "{:+.6E}"
        setter:
          q: "SOUR:TEMP:LIM:LOW {:f}C"
        specs:
          type: float
      high_limit:
        default: 340.0
        getter:
          q: "SOUR:TEMP:LIM:UPP?"
          r: "{:+.6E}"
        setter:
          q: "SOUR:TEMP:LIM:UPP {:f}C"
        specs:
          type: float
      current_limit:
        default: 4.5
        getter:
          q: "SOUR:CURR:LIM?"
          r: "{:+.6E}"
        setter:
          q: "SOUR:CURR:LIM {:f}"
        specs:
          type: float
resources:
  USB0::0x1313::0x8048::M00463911::INSTR:
    device: ted4015
