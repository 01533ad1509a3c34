# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): a large passing
# valve (15 % of the range, 1.2 kg/s) appears during low load, the Pareh-sar shutdown pattern
# with the onset after the load has fallen (78 % fuel / 85 % steam, inlet -4 degC over
# 300-900 s; spray needed ~0.47 kg/s). The one-sided controller closes the valve and the
# outlet settles cold.
name: passing_valve_15pct_lowload
duration_s: 2700
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 115
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [300, 1.0], [900, 0.78]]}
  d2: {scale: [[0, 1.0], [300, 1.0], [900, 0.85]]}
  d7: {scale: [[0, 1.0], [300, 1.0], [900, 0.85]]}
  d4: {offset: [[0, 0.0], [300, 0.0], [900, -4.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0], [1200, 0.0], [1200, 0.15]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
