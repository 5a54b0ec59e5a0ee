# pyvisa-sim device file: ILX Lightwave LDT-5948 over RS-232 (drivers/tec/ilx.py).
# Every non-query command is answered "Ready" (as the LDT-5900 does on its serial port), and so
# is a query it does not understand.  Static readings; the settings read back what was written.
spec: "1.0"
devices:
  ldt5948:
    eom:
      ASRL INSTR:
        q: "\n"
        r: "\r\n"
    error: "Ready"
    dialogues:
      - q: "*IDN?"
        r: "ILX Lightwave,LDT-5948,59481287,01.02.06"
      - q: "MEAS:T?"
        r: "24.991"
      - q: "MEAS:ITE?"
        r: "0.250"
      - q: "MEAS:VTE?"
        r: "1.000"
      - q: "COND?"
        r: "512"
      - q: "MODE?"
        r: "T"
      - q: "MODE T"
        r: "Ready"
      - q: "CONST:RTD?"
        r: "3.90830,-5.77500,-4.18300,100.000"
      - q: "CONST:THERM?"
        r: "1.12500,2.34700,0.85500"
    properties:
      setpoint:
        default: 25.0
        getter:
          q: "SET:T?"
          r: "{:.3f}"
        setter:
          q: "SET:T {:f}"
          r: "Ready"
        specs:
          min: 0
          max: 330
          type: float
      output:
        default: 0
        getter:
          q: "OUTPUT?"
          r: "{:d}"
        setter:
          q: "OUTPUT {:d}"
          r: "Ready"
        specs:
          valid: [0, 1]
          type: int
      low_limit:
        default: 0.0
        getter:
          q: "LIMIT:TEMP:LOW?"
          r: "{:.3f}"
        setter:
          q: "LIMIT:TEMP:LOW {:f}"
          r: "Ready"
        specs:
          type: float
      high_limit:
        default: 330.0
        getter:
          q: "LIMIT:TEMP:HIGH?"
          r: "{:.3f}"
        setter:
          q: "LIMIT:TEMP:HIGH {:f}"
          r: "Ready"
        specs:
          type: float
      current_limit:
        default: 5.0
        getter:
          q: "LIMIT:ITE:HIGH?"
          r: "{:.3f}"
        setter:
          q: "LIMIT:ITE:HIGH {:f}"
          r: "Ready"
        specs:
          type: float
resources:
  ASRL1::INSTR:
    device: ldt5948
