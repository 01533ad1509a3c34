# Valve and outlet-transmitter diagnosis (hrsg_diagnosis, issue #13; beyond the paper).
# Meaning, units and ranges: src/hrsg_diagnosis/hrsg_diagnosis/config.py. Method and limits:
# docs/method-notes.md "Valve and sensor diagnosis". Thresholds measured on synthetic scenarios
# (docs/results/diagnosis.md), not plant data.
hrsg_diagnosis:
  ros__parameters:
    setpoint_c: -1.0            # -1 = setpoint_c of config/plant.yaml
    publish_period_s: 1.0       # ValveHealth every this many s of sample time
    summary_period_s: 5.0       # /diagnostics summary period (sample time), s
    estimate:
      sg_window_s: 30.0         # SG window of the effective-spray inversion, s (31 samples at 1 s)
      sg_order: 3
      u_span_max_kg_s: 1.0      # learn only while the command moved <= this within the window
      u_low_kg_s: 0.8           # closed / low: command <= 10 % of range (leak learned; above: phi)
      forgetting_tau_s: 300.0   # RLS memory, s
      p0: 1.0
      p_max: 100.0              # trace(P)/2 cap: windup guard while a parameter is unseen
      noise_tau_s: 60.0         # running variance of the prediction error, s
      change_drift: 1.0         # change test: standardised errors above 1 sigma add up ...
      change_threshold: 20.0    # ... to 20: re-open the RLS covariance (abrupt change)
      phi_tol: 0.05             # phi std at which its confidence is 0.5
      leak_tol_kg_s: 0.08       # leak std at which its confidence is 0.5 (1 % of range)
    sensor:
      window_s: 15.0            # x1 fit-residual window (frozen test), s (>= 15 samples)
      noise_tau_s: 600.0        # learned healthy residual RMS time constant, s
      frozen_ratio: 0.2         # frozen if the RMS < 0.2 x the learned healthy RMS
      min_noise_c: 0.01         # arm the frozen test once the learned RMS >= this, degC
      track_window_s: 120.0     # tracking / command-travel window (= the response test's), s
      track_tol_c: 0.5          # the loop "tracks" if RMS |x1 - ref| <= this, degC
      u_travel_min_kg_s: 0.5    # command travel needed to call the valve ineffective, kg/s
    isolation:
      min_confidence: 0.5
      phi_warn: 0.1
      stuck_window_s: 120.0     # response test window, s
      stuck_travel_kg_s: 1.0    # command travel needed to judge the response, kg/s
      stuck_slope_max: 0.2      # stuck if d(u_eff)/d(u) <= 0.2 over that window
      stuck_confirm_s: 60.0     # stuck must persist this long, s
      phi_excess: 0.1           # phi_hat <= -0.1 while spraying: more spray than commanded
      phi_impossible: 0.2       # phi_hat > 1.2: no valve explains it
      leak_warn_frac: 0.03      # 3 % of range (0.24 kg/s)
      leak_impossible_frac: 0.05
      clear_fraction: 0.7       # hysteresis: clear below 0.7 x the WARN threshold
      confirm_s: 10.0
      cold_margin_c: 1.0
      closed_frac: 0.01
      warmup_s: 120.0
    mismatch:                   # model mismatch vs valve fault, on the valve position (ZI-601) where mapped
      window_s: 120.0           # mean(position - command) over 120 s
      min_fraction: 0.8         # needs a valid position on 80 % of the window's samples
      phi_tol: 0.05             # position follows the command: |mean(pos - u)| <= 5 % of mean(u) ...
      leak_tol_kg_s: 0.12       # ... or <= 0.12 kg/s (half the passing-valve WARN threshold)
    stiction:                   # S/J stiction by curve fitting of position (or u_eff) vs command
      window_s: 900.0           # fit window, s
      period_s: 60.0            # re-fit every minute
      s_max_pct: 8.0            # grid S 0..8 % of range ...
      step_pct: 0.25            # ... and J 0..S in 0.25 % steps
      s_min_pct: 0.5            # no verdict below S = 0.5 % of range
      min_gain: 0.1             # the S/J model must remove >= 10 % of the linear model's error
      min_slips: 4              # and show >= 4 slips after a reversal in the window
      min_fraction: 0.9         # fit once 90 % of the window is covered
    trend:
      bucket_s: 600.0           # one trend point per 10 min of confident estimates
      min_bucket_fraction: 0.2
      window_h: 24.0            # one daily load cycle; a longer window bends the line at an onset
      min_points: 6
      band_sigmas: 2.0
      phi_threshold: 0.5        # maintenance threshold phi >= 0.5
      leak_threshold_frac: 0.05 # maintenance threshold leak >= 5 % of range
    x2:                         # attemperator-outlet transmitter, where the plant has one (x2_c finite)
      x1_window_s: 30.0         # mean of x1_meas - x1 predicted from the measured x2 over 30 s
      bias_tau_s: 3600.0        # its steady model-error bias learned over ~1 h (2 % K1 error: ~0.9 degC)
      x1_tol_c: 0.5             # x1 disagrees with x2 beyond 0.5 degC (= sensor.track_tol_c; ~25 sd of the windowed noise)
