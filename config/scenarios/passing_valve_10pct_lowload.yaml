# SYNTHETIC scenario (not plant data), for the valve diagnosis (issue #13): a passing
# valve appears during low load. Load falls to 78 % fuel / 85 % steam and the inlet
# temperature by 4 degC over 300-900 s (spray needed ~0.47 kg/s); at 1200 s the valve
# starts to pass 10 % of its range (0.8 kg/s) whatever it is told: more than the outlet
# needs, so the one-sided controller closes the valve and the
# outlet settles below the setpoint (nothing a spray-only controller can do).
name: passing_valve_10pct_lowload
duration_s: 2700
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 110
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [300, 1.0], [900, 0.78]]}
  d2: {scale: [[0, 1.0], [300, 1.0], [900, 0.85]]}
  d7: {scale: [[0, 1.0], [300, 1.0], [900, 0.85]]}
  d4: {offset: [[0, 0.0], [300, 0.0], [900, -4.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0], [1200, 0.0], [1200, 0.10]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
