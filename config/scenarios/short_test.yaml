# SYNTHETIC scenario (not plant data) for fast end-to-end tests: 400 s, abrupt phi 0 -> 0.5 at
# 100 s, nominal disturbances, no drift.
name: short_test
duration_s: 400
dt_s: 1.0
warmup_s: 50
converge_window_s: 100
seed: 1
setpoint_c: 540.0
fault:
  phi: [[0, 0.0], [100, 0.0], [100, 0.5]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
