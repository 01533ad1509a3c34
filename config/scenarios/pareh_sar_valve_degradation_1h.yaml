# SYNTHETIC reconstruction (not plant data) of the paper's validation event: a 1-hour gradual
# spray-valve degradation at the Pareh-sar CCPP. The plant data is not public; this is OUR
# scenario. phi = 0 until 600 s, then ramps to 0.6 at 3600 s. Load moves: GT fuel +4 % over
# 1200-1500 s (steam flow +2 %), back to nominal over 2400-3000 s; inlet temperature +3 degC
# over 2000-2400 s; slow seeded drift of fuel (0.5 %) and inlet temperature (1 degC).
# Spray needed 2.0 .. ~2.8 kg/s; worst command to hold the setpoint ~6.4 kg/s of 8 at the end
# (u_eff ~2.56 / (1 - 0.6)), so the valve can still hold 540 degC.
name: pareh_sar_valve_degradation_1h
duration_s: 3600
dt_s: 1.0
warmup_s: 300
converge_window_s: 300
seed: 7
setpoint_c: 540.0
disturbances:
  d1: {scale: [[0, 1.0], [1200, 1.0], [1500, 1.04], [2400, 1.04], [3000, 1.0]]}
  d2: {scale: [[0, 1.0], [1200, 1.0], [1500, 1.02], [2400, 1.02], [3000, 1.0]]}
  d7: {scale: [[0, 1.0], [1200, 1.0], [1500, 1.02], [2400, 1.02], [3000, 1.0]]}
  d4: {offset: [[0, 0.0], [2000, 0.0], [2400, 3.0]]}
  drift: {d1_rel: 0.005, d4_c: 1.0, tau_s: 600}
fault:
  phi: [[0, 0.0], [600, 0.0], [3600, 0.6]]
  leak: [[0, 0.0]]
noise: {x1_c: 0.1}
plant_mismatch: {K1: 1.0, K2: 1.0, K3: 1.0}
