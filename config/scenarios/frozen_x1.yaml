# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): healthy valve with
# load moves; the outlet-temperature transmitter FREEZES at 900 s (sensor.x1_frozen_from_s: it
# holds the reading of that sample). Fuel +5 % at 1000 s.
name: frozen_x1
duration_s: 1800
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 31
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [1000, 1.0], [1100, 1.05]]}
  d2: {scale: [[0, 1.0], [1000, 1.0], [1100, 1.03]]}
  d7: {scale: [[0, 1.0], [1000, 1.0], [1100, 1.03]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
sensor: {x1_frozen_from_s: 900.0}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
