# SYNTHETIC scenario (not plant data), the false-alarm run of the valve diagnosis (issue #13):
# 24 h at a 1 s sample, healthy valve (phi = 0, no leak), with everything that could fool it:
# the true plant absorbs 2 % more heat than the model (plant_mismatch K1 = 1.02), seeded drift
# of fuel (0.5 %) and inlet temperature (1 degC), a night at 90 % fuel / 94 % steam flow
# (22:00-06:00, 1 h ramps) and transmitter noise 0.1 degC.
name: healthy_24h
duration_s: 86400
dt_s: 1.0
warmup_s: 600
converge_window_s: 300
seed: 24
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.9], [108000, 0.9], [111600, 1.0]]}
  d2: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.94], [108000, 0.94], [111600, 1.0]]}
  d7: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.94], [108000, 0.94], [111600, 1.0]]}
  drift: {d1_rel: 0.005, d4_c: 1.0, tau_s: 1800}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.02, K2: 1.0, K3: 1.0}
