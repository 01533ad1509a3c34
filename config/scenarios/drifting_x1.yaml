# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): healthy valve with
# load moves; from 900 s the outlet-temperature transmitter DRIFTS, reading low by 1 degC per
# 10 minutes (noise unchanged; sensor.x1_drift_c_per_s from sensor.x1_drift_from_s). Fuel +5 %
# at 1500 s.
name: drifting_x1
duration_s: 3000
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 32
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [1500, 1.0], [1600, 1.05]]}
  d2: {scale: [[0, 1.0], [1500, 1.0], [1600, 1.03]]}
  d7: {scale: [[0, 1.0], [1500, 1.0], [1600, 1.03]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
sensor: {x1_drift_c_per_s: -0.0016666666666666668, x1_drift_from_s: 900.0}   # -1 degC / 600 s
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
