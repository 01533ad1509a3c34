# SYNTHETIC reconstruction (not plant data) of the Pareh-sar incident "DCS commanded 70 %, the
# valve gave 40 %": abrupt loss of effectiveness phi = 1 - 40/70 = 0.571 at t = 900 s.
# Inlet temperature +2 degC above nominal, so the spray needed is ~2.4 kg/s and after the fault
# the command that holds the setpoint is ~2.4/0.429 = 5.5 kg/s, i.e. ~70 % of the 8 kg/s range.
name: abrupt_571
duration_s: 1800
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 571
setpoint_c: 540.0
disturbances:
  d4: {offset: [[0, 2.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0], [900, 0.0], [900, 0.571]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
