# SYNTHETIC scenario (not plant data): healthy valve, moderate load step.
# phi = 0 throughout. GT fuel +5 % at 600 s (steam flow follows +3 % over 100 s), back at 1200 s;
# inlet temperature +2 degC ramp 900-1000 s. Spray needed ~2.0 -> 2.6 kg/s (x1 at zero spray
# ~551 degC > 540: the one-sided controller has work throughout).
name: healthy
duration_s: 1800
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 11
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [600, 1.0], [600, 1.05], [1200, 1.05], [1200, 1.0]]}
  d2: {scale: [[0, 1.0], [600, 1.0], [700, 1.03], [1200, 1.03], [1300, 1.0]]}
  d7: {scale: [[0, 1.0], [600, 1.0], [700, 1.03], [1200, 1.03], [1300, 1.0]]}
  d4: {offset: [[0, 0.0], [900, 0.0], [1000, 2.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
