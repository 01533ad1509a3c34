# SYNTHETIC reconstruction (not plant data) of the Pareh-sar shutdown incident: the controller
# demanded full closure, the valve stayed ~15 % open. Modelled as an additive stuck-open leak of
# 15 % of the range (1.2 kg/s) from t = 600 s (outside the paper's multiplicative model; phi = 0).
# Shutdown: fuel ramps to 78 %, steam flow to 85 %, inlet temperature -4 degC over 900-1800 s.
# The spray needed falls from 2.0 to ~0.47 kg/s, below the leak: the controller closes the
# valve and x1 settles ~5 degC BELOW the setpoint. No spray-only controller can help; that is
# the point of this scenario (the metrics should show it honestly, not hide it).
name: leak_15_shutdown
duration_s: 2400
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 15
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [900, 1.0], [1800, 0.78]]}
  d2: {scale: [[0, 1.0], [900, 1.0], [1800, 0.85]]}
  d7: {scale: [[0, 1.0], [900, 1.0], [1800, 0.85]]}
  d4: {offset: [[0, 0.0], [900, 0.0], [1800, -4.0]]}
  drift: {d1_rel: 0.002, d4_c: 0.3, tau_s: 600}
fault:
  phi: [[0, 0.0]]
  leak: [[0, 0.0], [600, 0.0], [600, 0.15]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
