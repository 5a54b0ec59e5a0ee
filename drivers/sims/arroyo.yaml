# pyvisa-sim device file: Arroyo 5305 TECSource over its USB virtual COM port (drivers/tec/arroyo.py).
# Open with VisaTransport("ASRL1::INSTR", visa_library=pyvisa_sim_library("arroyo"),
# baud_rate=38400, read_termination="\n", write_termination="\r\n").  Static readings, no physics
# (that is drivers.tec.sim.TECEmulator).  Every write is "<command>;ERRSTR?": pyvisa-sim splits
# it at ";", the command is silent and ERRSTR? answers "0"; the settings read back what was written.  ASRL2 is a faulty unit
# whose setpoint never changes; ASRL3 answers with an ILX identity (a wrong dialect).
spec: "1.0"
devices:
  arroyo:
    eom:
      ASRL INSTR:
        q: "\r\n"
        r: "\r\n"
    error: "E-123"
    dialogues:
      - q: "*IDN?"
        r: "Arroyo 5305 052518 v1.60"
      - q: "ERRSTR?"
        r: "0"
      - q: "LOCAL"
      - q: "TEC:T?"
        r: "24.987"
      - q: "TEC:ITE?"
        r: "0.125"
      - q: "TEC:V?"
        r: "0.500"
      - q: "TEC:COND?"
        r: "512"
      - q: "TEC:SEN?"
        r: "6"
      - q: "TEC:MODE?"
        r: "T"
      - q: "TEC:MODE:T"
    properties:
      setpoint:
        default: 25.0
        getter:
          q: "TEC:SET:T?"
          r: "{:.3f}"
        setter:
          q: "TEC:T {:f}"
        specs:
          min: 0
          max: 350
          type: float
      output:
        default: 0
        getter:
          q: "TEC:OUT?"
          r: "{:d}"
        setter:
          q: "TEC:OUT {:d}"
        specs:
          valid: [0, 1]
          type: int
      heatcool:
        default: "BOTH"
        getter:
          q: "TEC:HEATCOOL?"
          r: "{:s}"
        setter:
          q: "TEC:HEATCOOL {:s}"
        specs:
          valid: ["BOTH", "HEAT", "COOL"]
          type: str
      low_limit:
        default: 0.0
        getter:
          q: "TEC:LIM:TLO?"
          r: "{:.3f}"
        setter:
          q: "TEC:LIM:TLO {:f}"
        specs:
          type: float
      high_limit:
        default: 350.0
        getter:
          q: "TEC:LIM:THI?"
          r: "{:.3f}"
        setter:
          q: "TEC:LIM:THI {:f}"
        specs:
          type: float
      current_limit:
        default: 4.5
        getter:
          q: "TEC:LIM:ITE?"
          r: "{:.3f}"
        setter:
          q: "TEC:LIM:ITE {:f}"
        specs:
          type: float
      constants:
        default: "3.98480,-0.58700,-4.00000,100.000"
        getter:
          q: "TEC:CONST?"
          r: "{:s}"
        setter:
          q: "TEC:CONST {:s}"
        specs:
          type: str
  arroyo-stuck:
    eom:
      ASRL INSTR:
        q: "\r\n"
        r: "\r\n"
    error: "E-123"
    dialogues:
      - q: "*IDN?"
        r: "Arroyo 5305 052519 v1.60"
      - q: "TEC:LIM:TLO?"
        r: "0.000"
      - q: "TEC:LIM:THI?"
        r: "350.000"
      - q: "TEC:SET:T?"
        r: "25.000"
      - q: "TEC:T 100.00"
      - q: "ERRSTR?"
        r: "0"
  ilx-on-asrl3:
    eom:
      ASRL INSTR:
        q: "\r\n"
        r: "\r\n"
    error: "Ready"
    dialogues:
      - q: "*IDN?"
        r: "ILX Lightwave,LDT-5948,59481287,01.02.06"
resources:
  ASRL1::INSTR:
    device: arroyo
  ASRL2::INSTR:
    device: arroyo-stuck
  ASRL3::INSTR:
    device: ilx-on-asrl3
