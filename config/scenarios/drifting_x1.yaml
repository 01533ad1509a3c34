# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): healthy valve with
# load moves; from 900 s the outlet-temperature transmitter DRIFTS, reading low by 1 degC per
# 10 minutes (noise unchanged). The scenario schema has no sensor faults: the drift is applied
# to the published measurement by hrsg_dev.diagnosis_study (its CASES table,
# "drifting_x1": -1/600 degC/s from t = 900 s). Fuel +5 % at 1500 s.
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
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
