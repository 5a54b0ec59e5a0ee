# Third FPSE arrangement of the thesis (chapter 5, Fig. 5.5): config2 with the expansion space
# doubled so that the displacer has room to move.
# Parameters from Appendix B unless a comment says otherwise; SI units throughout.
name: config3
description: >-
  Third arrangement (Fig. 5.5): config2 with the expansion space doubled (V_em from 13 mm to
  26 mm of height). The thesis gives no figures, only that it decayed much like config2. The
  effective parameters are config2's (a FIT to config2's measured 5.60 Hz / 0.21, not an
  explanation: gas_stiffness_factor 1 -> 0.295, load.linear_damping_n_s_per_m 0.05 -> 1.49,
  see config2 and docs/engine-model.md); with them the larger V_em softens the gas spring and
  this model predicts about 5.05 Hz and a damping ratio of about 0.23, a prediction resting on
  that fit.
duration_s: 20.0

engine:
  displacer:
    mass_kg: 0.001            # m_d
    added_mass_kg: 0.1        # m_da
    diameter_m: 0.140         # A_d = pi*(140/2000)^2
    magnet: {flux_density_t: 1.32, radius_m: 0.0254, thickness_m: 0.003175, convention: thesis}
  piston:
    mass_kg: 0.001            # m_p
    added_mass_kg: 0.1        # m_pa
    diameter_m: 0.035         # A_p = pi*(35/2000)^2
    magnet: {flux_density_t: 1.32, radius_m: 0.0254, thickness_m: 0.003175, convention: thesis}
  compression_volume_m3: 2.0070e-4   # pi*(35/2000)^2*(20/1000) + pi*(152/2000)^2*(10/1000)
  expansion_volume_m3: 4.7180e-4     # pi*(152/2000)^2*(26/1000): doubled (section 5.1)
  mean_pressure_pa: 101500
  cold_temperature_k: 298.0          # 25 + 273
  hot_temperature_k: 588.0           # 315 + 273
  gas_density_kg_m3: 1.0             # rho
  cooler:
    flow_area_m2: 0.017671           # A_k = pi*(150/2000)^2
    outer_diameter_m: 0.152          # D_o
    inner_diameter_m: 0.139          # D_i
    length_m: 0.010                  # L
    head_loss: 0.05                  # k_h (Exp1)
    friction_model: reynolds
  load:
    linear_damping_n_s_per_m: 1.49   # FIT to the measured decay, see description (Exp1: fl = 0.05)
    cubic_damping_n_s_per_m3: 0.0    # the measured decay shows no amplitude dependence
  effective:
    gas_stiffness_factor: 0.295      # FIT to the measured decay, see description (Appendix B: sealed, 1.0)
    extra_stiffness_n_per_m: 0.0

sensor:
  backend: sim
  channel: sim/ai0
  sample_rate_hz: 1000
  standoff_m: 0.006          # on the far side of the optical peak
  direction: 1               # probe above the piston: motion toward it (up) is positive
  calibration:               # a Philtec RC-series-like reflectance curve, peak 5 V at 2 mm
    side: far
    gap_m: [0.0005, 0.001, 0.0015, 0.002, 0.0025, 0.003, 0.0035, 0.004, 0.0045, 0.005, 0.0055, 0.006,
            0.0065, 0.007, 0.0075, 0.008, 0.0085, 0.009, 0.0095, 0.010, 0.011, 0.012, 0.013, 0.014, 0.016]
    volts: [0.6226, 2.3529, 4.2730, 5.0000, 4.5403, 3.7113, 2.9507, 2.3529, 1.9011, 1.5601, 1.2996, 1.0976,
            0.9383, 0.8109, 0.7075, 0.6226, 0.5519, 0.4926, 0.4423, 0.3994, 0.3302, 0.2776, 0.2366, 0.2040, 0.1562]

tec:
  backend: sim
  dialect: arroyo
  resource: sim
  setpoint_c: 315.0          # hot end about 315 C (section 5.2)
  limits: {min_c: 0.0, max_c: 350.0, current_limit_a: 8.0}
  thermistor: {model: steinhart_hart, a: 1.129241e-3, b: 2.341077e-4, c: 8.775468e-8}
  poll_interval_s: 0.5

sim:
  seed: 3
  plucks:
    - {time_s: 1.0, amplitude_m: 0.002}
    - {time_s: 11.0, amplitude_m: 0.002}
  noise_v_rms: 0.002
  adc_range_v: [-10.0, 10.0]
  adc_bits: 16
  thermal:                   # hot end: 150 J/K, 5 K/W to the room, 4 ohm heater (58 W, 3.8 A at 315 C)
    {heat_capacity_j_per_k: 150.0, thermal_resistance_k_per_w: 5.0, heater_resistance_ohm: 4.0, ambient_c: 25.0,
     kp_a_per_k: 0.5, ki_a_per_k_s: 0.05}

fit:
  free: [linear_damping, cubic_damping, gas_stiffness_factor]
