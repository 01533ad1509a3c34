# SYNTHETIC scenario (not plant data): load and inlet-temperature steps under a standing
# loss of effectiveness phi = 0.4. Fuel step +5 % at 600 s and back at 1800 s; inlet temperature
# +3 degC (30 s ramp) at 1200 s and back at 2100 s. Spray needed 1.9 .. 3.1 kg/s, command to
# hold the setpoint up to ~3.07/0.6 = 5.1 kg/s of 8.
name: load_inlet_steps_phi04
duration_s: 2400
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 4
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [600, 1.0], [600, 1.05], [1800, 1.05], [1800, 1.0]]}
  d4: {offset: [[0, 0.0], [1200, 0.0], [1230, 3.0], [2100, 3.0], [2130, 0.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.4]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
