# Algorithm parameters of the observer, the PINN and the controller (ros__parameters layout: the
# same file is handed to the nodes with --ros-args --params-file and read by the ROS-free cores
# through hrsg_core.params.load_ros_parameters). This file is the ONLY home of their default
# values; the cores validate every key (unknown key, missing key, wrong type or range ->
# ConfigError naming this file and the key). Declared names, ranges and meanings:
#   hrsg_observer    hrsg_observer.smo.PARAMETER_SPECS
#   hrsg_pinn        hrsg_pinn.config.PARAMETER_SPECS
#   hrsg_controller  hrsg_controller.factory.PARAMETER_SPECS
# Nested mappings are ROS dotted names (smc.default.k_kg_s). Units: degC, kg/s, s. Windows and
# filters are in seconds: the cores derive sample counts from dt_s (hrsg_pinn.config.sample_plan),
# for every dt_s in hrsg_core.config.SAMPLE_PERIOD_RANGE_S.
# Why these numbers: docs/method-notes.md (measured against config/plant.yaml's nominal model:
# x1 time constant 80.6 s, mixing time constant 9.7 s, gain -5.23 degC per kg/s of spray).

hrsg_observer:
  ros__parameters:
    # Sliding mode observer, paper eq. 3 with e1 = x1 - x1_hat in BOTH injections.
    # Section-4 conditions at the nominal point (hrsg_observer.smo.check_gain_conditions):
    #   lam1 > K2 d7 + K3 (d2 + u_max) = 0.126,  lam2 > K3 (d4 - d5) u_max = 4.47,  K2 d7^2 = 0.77 < 1
    lam1_c_s: 0.3             # x1-line injection gain lambda1, degC/s
    delta1_c: 1.0             # x1-line boundary layer delta1, degC (linear gain lam1/delta1 = 0.3 1/s)
    lam2_c_s: 5.0             # x2-line injection gain lambda2 (driven by e1), degC/s
    delta2_c: 3.0             # x2-line boundary layer delta2, degC (linear gain 1.67 1/s)
    substeps: 10              # minimum RK4 substeps per sample interval
    max_h_rho: 1.0            # substep x spectral radius of the error dynamics; more substeps above it
    disturbance_interp: foh   # d1..d7 over [t_k-1, t_k]: foh (linear) | previous (hold k-1) | current (hold k)
    x2_init_offset_c: 0.0     # initial x2_hat minus the steady x2 implied by the first x1 sample, degC
    # Where the plant measures x2 (attemperator-outlet transmitter): the x2 line injects
    # e2 = x2_meas - x2_hat instead (eq. 3 as printed), lam > K3 (d4 - d5) u_max = 4.47 as lam2.
    x2_lam_c_s: 5.0           # x2-line injection gain on e2, degC/s
    x2_delta_c: 2.0           # its boundary layer, degC (linear gain 2.5 1/s)
    x2_check_c: 10.0          # a measured x2 farther than this from x2_hat is rejected (e1 injection), degC

hrsg_pinn:
  ros__parameters:
    formulation: default      # paper (eq. 4-6 as printed) | default (measured-signal residual, gated)
    seed: 0                   # torch seed of the weight initialisation
    hidden: 8                 # hidden tanh units of the 3 -> hidden -> 1 MLP
    feature_scale_c: 10.0     # inputs (x1 - setpoint)/scale, (x2 - x2_nominal)/scale, u/u_max; degC
    paper:                    # eq. 4-6 as printed
      lr: 1.0                 # learning rate eta of plain gradient descent (eq. 6)
      lam_reg: 1.0e-4         # weight decay lambda_reg on ||W||^2 (eq. 5; pulls phi_hat to 0.5)
      window_s: 30.0          # sliding window (mini-batch) of recent samples, s
      steps_per_sample: 1     # gradient steps per sample (every sample, excited or not)
    default:                  # what we run (docs/method-notes.md "PINN")
      lr: 0.1                 # Adam learning rate of the output bias (the scalar part of phi_hat)
      weight_lr_ratio: 0.05   # learning rate of all other weights relative to lr (bias-dominated net)
      steps_per_s: 2.0        # Adam steps per second of excited data (2 per sample at dt = 1 s)
      adam_beta1: 0.9         # Adam first-moment decay
      adam_beta2: 0.999       # Adam second-moment decay
      lam_reg: 1.0e-3         # weight on ||W - W0||^2 of the hidden/output weights (toward init, not 0)
      lam_reg_bias: 0.0       # weight on the output bias's distance from logit(phi_init)
      window_s: 30.0          # training window: excited samples younger than this, s
      window_tau_s: 0.0       # recency weight exp(-age/tau) of the training samples, s (0 = equal; 15 s measured: faster, noisier)
      min_excited_s: 10.0     # excited data needed before the first update, s (10 samples at dt = 1 s)
      sg_window_s: 30.0       # Savitzky-Golay window for x1, x1', x1'', s (31 samples at dt = 1 s, 7 at 5 s)
      sg_order: 3             # Savitzky-Golay polynomial order
      sg_delay_s: 12.0        # fit evaluated this long before the newest sample, s (15 = window centre)
      # where the plant measures x2: its own fit, shorter (x2 needs no second derivative of a noisy x1)
      x2_sg_window_s: 11.0    # Savitzky-Golay window of the measured x2, s (11 samples at dt = 1 s)
      x2_sg_order: 2          # its polynomial order
      x2_sg_delay_s: 3.0      # its fit evaluated this long before the newest sample, s
      x2_lag_s: 0.0           # the site's x2 transmitter time constant, s, undone in the residual
      u_gate_kg_s: 0.4        # excitation gate: every command in the SG window >= this, kg/s (5 % of range)
      u_span_max_kg_s: 8.0    # excitation gate: max - min command within the SG window <= this, kg/s (8 = off)
      phi_init: 0.02          # initial phi_hat (output bias logit(phi_init))
      phi_floor: 0.005        # output bias >= logit(phi_floor): no sigmoid saturation near phi = 0
      init_weight_std: 0.01   # std of the initial hidden/output weights
      max_phi_rate_per_s: 0.05  # divergence guard: largest phi_hat change per s of data (x dt_s per sample)
      confidence_tau_s: 600.0 # confidence decays with this time constant after the last excited sample, s
      change_threshold: 40.0  # change detection on the residual, CUSUM threshold in std x s (0 = off; docs/method-notes.md "Change detection")
      change_drift: 1.0       # change detection: CUSUM drift, std (evidence weighted by dt_s / 1 s)
      change_var_tau_s: 100.0 # change detection: running mean square of the residual, time constant, s
      change_keep_s: 5.0      # on a detected change, drop training rows older than this, s (the window re-opens)

hrsg_controller:
  ros__parameters:
    formulation: default      # SMC law: paper (eq. 7 as printed) | default (integral term, SMO x1, valve-friendly shaping)
    apply_rate_limit: true    # limit commands to the valve stroke rate of config/plant.yaml
    smc:
      paper:                  # eq. 7 as printed, on the measured x1
        k_kg_s: 4.0           # gain k: largest effective spray demand (half the valve range), kg/s
        delta_c: 2.0          # boundary layer delta, degC (steady offset delta*v/k = 1 degC at 2 kg/s)
        eps: 0.01             # epsilon in u = v / (1 - phi_hat + eps)
      default:
        k_kg_s: 4.0           # gain k of the boundary-layer (switching) term, kg/s
        delta_c: 16.0         # boundary layer, degC: k/delta = 0.25 kg/s per degC on the filtered x1_hat
        eps: 0.01             # epsilon in u = v / (1 - phi_hat + eps)
        ki_kg_s2_per_c: 0.003 # integral correction of the equivalent control, kg/s per degC per s
        tau_s_s: 0.0          # lead of the sliding surface s = e + tau_s dx1_hat/dt, s (0: none; 20-40 s measured worse)
        model_feedforward: true   # add the model equivalent control (steady spray eq. 2 needs at the setpoint)
        x1_source: estimate   # estimate (SMO x1_hat) | measurement
        x1_filter_tau_s: 10.0 # first-order filter on x1_hat, s (0: none; docs/method-notes.md "Valve duty")
        gap_c: 0.02           # least gap of the boundary-layer term: it acts on s -+ gap only, degC
        feedforward_tau_s: 0.0    # first-order filter on the model feedforward, s (0: none)
        feedforward_band_kg_s: 0.01   # play operator on the feedforward, kg/s (0: none)
        gap_noise_ratio: 0.3  # gap = max(gap_c, ratio x running RMS of the SMO error e1)
        noise_tau_s: 600.0    # time constant of that running RMS, s
        phi_band: 0.005       # play operator on the phi_hat the law divides by (0: none)
        integral_gap_c: 0.0   # gap action on the integral: z integrates e outside +-gap only, degC
        cold_ratio: 1.0       # boundary-layer gain below / above the setpoint (0: one-sided; below, it only takes spray away)
    pid:                      # the plant's PID, paper section 5: Kp = 1.5, Ki = 96, Kd = 0
      kp_pct_per_c: 1.5       # Kp, % of valve range per degC
      ti_s: 96.0              # the printed 96 read as integral (reset) time Ti, s
      td_s: 0.0               # derivative time (Kd = 0), s
      filter_tau_s: 0.0       # filter on the measured x1 (none in the paper), s
      x1_source: measurement  # measurement | estimate
    pi:                       # tuned PI: SIMC rules on the identified nominal model
      tau_c_s: 20.0           # SIMC closed-loop time constant tau_c, s
      identification_step_kg_s: 0.4   # spray step of the step-response identification (5 % of range), kg/s
      filter_tau_s: 10.0      # filter on the measured x1, s
      x1_source: measurement  # measurement | estimate
    pi_ff:                    # pi-ff / pi-ff-ftc: the tuned PI (pi section) + model feedforward
      eps: 0.01               # pi-ff-ftc: epsilon in u = v / (1 - phi_hat + eps)
      feedforward_tau_s: 0.0  # first-order filter on the model feedforward, s (0: none)
      feedforward_band_kg_s: 0.01 # play operator on the feedforward, kg/s (0: none)
      gap_c: 0.02             # gap action: the PI acts on the error outside +-gap only, degC
