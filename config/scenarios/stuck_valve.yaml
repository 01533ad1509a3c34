# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): at 900 s the valve
# sticks at 15 % of its range (1.2 kg/s) and no longer follows the command (modelled as
# phi = 1 plus a fixed 15 % opening: effective spray 0.15 u_max whatever is commanded). The
# outlet needs ~2.0 kg/s, so it runs hot and the controller drives the command to the top.
# Load step +5 % fuel at 1500 s.
name: stuck_valve
duration_s: 2400
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 21
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [1500, 1.0], [1600, 1.05]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0], [900, 0.0], [900, 1.0]]
  leak: [[0, 0.0], [900, 0.0], [900, 0.15]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
