# Example Monte-Carlo campaign (SYNTHETIC data: every run is the in-process simulator harness).
# Runs in a few minutes on 2 cores: hrsg sweep config/sweeps/mc_short.yaml --out out/mc_short
# 2 fault sizes x 12 draws x 2 controllers = 48 runs of the 400-s short_test scenario, cut to 300 s.
name: mc_short
scenario: short_test
runs: 12                      # Monte-Carlo draws per grid cell
master_seed: 2026
variants:
  - {controller: smc}                      # SMC + PINN, formulation default
  - {controller: pi}                       # the tuned PI baseline
variables:
  fault_size: {grid: [0.3, 0.5]}           # abrupt phi 0 -> fault_size at 100 s
  k1: {uniform: [0.97, 1.03]}              # heat-model mismatch K1 of the plant
  noise_c: {choice: [0.05, 0.1, 0.2]}      # x1 sensor noise, degC
  smc_k: {normal: [4.0, 0.3], clip: [3.0, 5.0]}   # SMC switching gain (node parameter)
set:                          # --set paths, as for hrsg sim / hrsg run; $name = a variable
  duration_s: 300
  fault.phi: [[0, 0.0], [100, 0.0], [100, $fault_size]]
  plant_mismatch.K1: $k1
  noise.x1_c: $noise_c
  hrsg_controller.smc.default.k_kg_s: $smc_k
limits:                       # the verdict
  - {metric: max_abs_err_c, max: 1.0, fraction: 0.99, variants: [smc]}
  - {metric: frac_within_1c, min: 0.95, fraction: 0.9}
summary:
  worst: 3
  map: {x: fault_size, y: k1, metric: max_abs_err_c, bins: 3}
