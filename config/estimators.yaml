# Peers of the online PINN fault estimator (hrsg_pinn.estimators; which one runs: --estimator,
# or the hrsg_pinn shell parameter `estimator` in config/graph.yaml): the tuning of recursive
# least squares (rls) and the augmented-state EKF (ekf), once for every
# scenario. Shared settings (excitation gate, phi_init, phi_floor, max_phi_rate_per_s,
# window_s, min_excited_s, confidence_tau_s) are the PINN's: config/nodes.yaml hrsg_pinn.default.
hrsg_pinn:
  ros__parameters:
    rls:
      memory_s: 30.0          # forgetting time constant: factor exp(-dt/memory_s) per update, s
      p0: 100.0               # initial variance of phi_hat (weak prior: the first rows decide)
      p_max: 100.0            # cap of the variance (>= p0)
      phi_max: 0.95           # upper bound of phi_hat
    ekf:
      q_x1_c2_s: 1.0e-4       # process noise of x1, degC^2/s
      q_x2_c2_s: 1.0e-3       # process noise of x2, degC^2/s
      q_phi_1_s: 1.0e-5       # random walk of phi, 1/s
      r_x1_c2: 0.01           # measured x1 variance, degC^2 (sensor noise 0.1 degC, scenarios)
      p0_x2_c2: 4.0           # initial variance of x2, degC^2
      p0_phi: 0.04            # initial (and largest) variance of phi (std 0.2)
      p_max_trace: 1.0e+4     # divergence guard: largest plausible trace of the covariance
      phi_max: 0.95           # upper bound of phi_hat
      substeps: 4             # Euler steps of the prediction per sample
