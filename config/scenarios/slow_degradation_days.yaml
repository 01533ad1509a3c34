# SYNTHETIC scenario (not plant data), for the valve-health trend and maintenance forecast
# (issue #13): 4 days at a 10 s sample. The valve loses effectiveness slowly: phi = 0 until
# 12 h, then linear to 0.6 at 96 h, so phi reaches the maintenance threshold 0.5 at 82 h (70 h
# after the onset; 25 / 50 / 75 % of the way at 29.5 / 47 / 64.5 h). Daily load cycle: nights
# (22:00-06:00, 1 h ramps) at 90 % fuel / 94 % steam flow; seeded drift of fuel and inlet
# temperature; transmitter noise 0.1 degC.
name: slow_degradation_days
duration_s: 345600
dt_s: 10.0
warmup_s: 3600
converge_window_s: 300
seed: 41
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.9], [108000, 0.9], [111600, 1.0], [165600, 1.0], [169200, 0.9], [194400, 0.9], [198000, 1.0], [252000, 1.0], [255600, 0.9], [280800, 0.9], [284400, 1.0], [338400, 1.0], [342000, 0.9], [367200, 0.9], [370800, 1.0]]}
  d2: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.94], [108000, 0.94], [111600, 1.0], [165600, 1.0], [169200, 0.94], [194400, 0.94], [198000, 1.0], [252000, 1.0], [255600, 0.94], [280800, 0.94], [284400, 1.0], [338400, 1.0], [342000, 0.94], [367200, 0.94], [370800, 1.0]]}
  d7: {scale: [[0, 1.0], [79200, 1.0], [82800, 0.94], [108000, 0.94], [111600, 1.0], [165600, 1.0], [169200, 0.94], [194400, 0.94], [198000, 1.0], [252000, 1.0], [255600, 0.94], [280800, 0.94], [284400, 1.0], [338400, 1.0], [342000, 0.94], [367200, 0.94], [370800, 1.0]]}
  drift: {d1_rel: 0.003, d4_c: 0.5, tau_s: 3600}
fault:
  phi: [[0, 0.0], [43200, 0.0], [345600, 0.6]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
