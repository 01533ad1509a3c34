# SYNTHETIC scenario (not plant data): the true plant absorbs 2 % more heat than the model
# (plant_mismatch K1 = 1.02; observer, PINN and controller keep the nominal K1), under a gradual
# fault phi 0 -> 0.5 over 600-1800 s, plus an inlet-temperature ramp +2 degC over 1500-1700 s.
# Spray needed ~2.2 .. 2.55 kg/s, command to hold the setpoint up to ~5.1 kg/s of 8.
name: mismatch_2pct
duration_s: 2400
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 2
setpoint_c: 540.0
disturbances:
  d4: {offset: [[0, 0.0], [1500, 0.0], [1700, 2.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0], [600, 0.0], [1800, 0.5]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.02, K2: 1.0, K3: 1.0}
