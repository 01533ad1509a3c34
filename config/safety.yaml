# Reliability and safety parameters of every node (ros__parameters layout, so the same file is
# handed to the nodes with --ros-args --params-file and read by the ROS-free cores through
# hrsg_core.params.load_ros_parameters). Declared parameter names, ranges and meanings:
#   validation.*                 hrsg_core.validation.PARAMETER_SPECS
#   hrsg_observer  safety.*      hrsg_core.validation.OBSERVER_SAFETY_SPECS
#   hrsg_pinn      safety.*      hrsg_pinn.guard.PARAMETER_SPECS
#   hrsg_controller safety.*     hrsg_controller.safety.PARAMETER_SPECS
#   hrsg_plant_sim safety.*      hrsg_core.validation.VALVE_SAFETY_SPECS
# hrsg_harness.preflight checks this file (unknown keys, types, ranges) before any process starts.
# Units: degC, kg/s, s; "samples" are sample periods dt_s of the scenario / DCS log.
#
# The validation block is the same physical plausibility check in every node that consumes
# /hrsg/measurement; it is repeated per node (ROS parameter files do not support YAML aliases,
# and a node may need its own, e.g. frozen_samples: 0 for a compressed historian replay). The valve range u_max (for u_cmd_kg_s and valve_pos_kg_s) is taken from
# config/plant.yaml, not repeated here.

hrsg_observer:
  ros__parameters:
    validation:
      enabled: true                 # false: every sample passes (debugging only)
      x1_min_c: 0.0                 # outlet steam temperature x1 plausible range, degC
      x1_max_c: 700.0
      temperature_min_c: 0.0        # d4 (inlet steam) and d5 (spray water) plausible range, degC
      temperature_max_c: 700.0
      fuel_flow_max_kg_s: 1000.0    # d1 in [0, this], kg/s
      steam_flow_min_kg_s: 0.1      # d2, d7 in [this, steam_flow_max_kg_s], kg/s (> 0: the
      steam_flow_max_kg_s: 1000.0   #   model divides by d7)
      d3_abs_max_k_kg_s: 100000.0     # |d3| (metal heat-storage term), K*kg/s
      d6_abs_max_c_s: 10.0          # |d6| (rate of d4), degC/s
      dt_min_s: 0.001               # accepted sample period, s
      dt_max_s: 60.0
      command_tolerance_kg_s: 0.000001   # u_cmd_kg_s may exceed [0, u_max] by this much, kg/s
      valve_pos_tolerance_kg_s: 0.2    # a valid valve_pos_kg_s may exceed [0, u_max] by this
                                       #   (transmitter noise is 0.04 kg/s, 5 sigma), kg/s
      frozen_samples: 120           # reject x1 once bit-identical for 120 consecutive samples
                                    #   (2 min at dt = 1 s; a live transmitter shows noise or
                                    #   quantisation steps much sooner). 0 disables: use 0 for
                                    #   noise-free simulation (noise.x1_c: 0) and for historian
                                    #   exports with compression (values repeated by design).
      stale_multiple: 5.0           # stream stale after 5 dt_s without an accepted sample
      sample_lag_multiple: 0.0      # reject samples stamped > this many dt_s behind the node
                                    #   clock (0: off; enable only when stamps and node clock
                                    #   share a time base)
    safety:
      max_abs_e1_c: 20.0            # |y - x1_hat| above 20 degC: the observer diverged
      reinit_after_samples: 10      # re-initialise the SMO from y after 10 diverged estimates

hrsg_pinn:
  ros__parameters:
    validation:
      enabled: true                 # false: every sample passes (debugging only)
      x1_min_c: 0.0                 # outlet steam temperature x1 plausible range, degC
      x1_max_c: 700.0
      temperature_min_c: 0.0        # d4 (inlet steam) and d5 (spray water) plausible range, degC
      temperature_max_c: 700.0
      fuel_flow_max_kg_s: 1000.0    # d1 in [0, this], kg/s
      steam_flow_min_kg_s: 0.1      # d2, d7 in [this, steam_flow_max_kg_s], kg/s (> 0: the
      steam_flow_max_kg_s: 1000.0   #   model divides by d7)
      d3_abs_max_k_kg_s: 100000.0     # |d3| (metal heat-storage term), K*kg/s
      d6_abs_max_c_s: 10.0          # |d6| (rate of d4), degC/s
      dt_min_s: 0.001               # accepted sample period, s
      dt_max_s: 60.0
      command_tolerance_kg_s: 0.000001   # u_cmd_kg_s may exceed [0, u_max] by this much, kg/s
      valve_pos_tolerance_kg_s: 0.2    # a valid valve_pos_kg_s may exceed [0, u_max] by this
                                       #   (transmitter noise is 0.04 kg/s, 5 sigma), kg/s
      frozen_samples: 120           # reject x1 once bit-identical for 120 consecutive samples
                                    #   (2 min at dt = 1 s; a live transmitter shows noise or
                                    #   quantisation steps much sooner). 0 disables: use 0 for
                                    #   noise-free simulation (noise.x1_c: 0) and for historian
                                    #   exports with compression (values repeated by design).
      stale_multiple: 5.0           # stream stale after 5 dt_s without an accepted sample
      sample_lag_multiple: 0.0      # reject samples stamped > this many dt_s behind the node
                                    #   clock (0: off; enable only when stamps and node clock
                                    #   share a time base)
    safety:
      phi_max: 0.95                 # plausible band of phi_hat is [0, 0.95]; outside: restore
      max_phi_rate_per_s: 0.1       # |d phi_hat/dt| above 0.1 1/s (a 0..1 swing in 10 s) is a
                                    #   divergence, not a valve: restore. A backstop: the
                                    #   estimator's own max_phi_rate_per_s (0.05 1/s) acts first
      weight_norm_max: 1000.0       # L2 norm of all network weights above this: restore
      weight_growth_max: 2.0        # weight norm more than doubling in one sample: restore
      weight_norm_floor: 1.0        # ... judged against max(last good norm, 1.0): the logit
                                    #   bias passes 0 at phi_hat = 0.5, where a tiny norm
                                    #   doubles on an ordinary step
      max_consecutive_restores: 5   # after 5 restores in a row the health turns ERROR and the
                                    #   estimate is published with confidence 0
      checkpoint_interval_samples: 300   # checkpoint weights + learning state every 300
                                         #   samples (0: never)
      checkpoint_path: ""           # checkpoint file; "" disables checkpointing (the node
                                    #   shell sets it, e.g. <run dir>/pinn_checkpoint.pt)

hrsg_controller:
  ros__parameters:
    validation:
      enabled: true                 # false: every sample passes (debugging only)
      x1_min_c: 0.0                 # outlet steam temperature x1 plausible range, degC
      x1_max_c: 700.0
      temperature_min_c: 0.0        # d4 (inlet steam) and d5 (spray water) plausible range, degC
      temperature_max_c: 700.0
      fuel_flow_max_kg_s: 1000.0    # d1 in [0, this], kg/s
      steam_flow_min_kg_s: 0.1      # d2, d7 in [this, steam_flow_max_kg_s], kg/s (> 0: the
      steam_flow_max_kg_s: 1000.0   #   model divides by d7)
      d3_abs_max_k_kg_s: 100000.0     # |d3| (metal heat-storage term), K*kg/s
      d6_abs_max_c_s: 10.0          # |d6| (rate of d4), degC/s
      dt_min_s: 0.001               # accepted sample period, s
      dt_max_s: 60.0
      command_tolerance_kg_s: 0.000001   # u_cmd_kg_s may exceed [0, u_max] by this much, kg/s
      valve_pos_tolerance_kg_s: 0.2    # a valid valve_pos_kg_s may exceed [0, u_max] by this
                                       #   (transmitter noise is 0.04 kg/s, 5 sigma), kg/s
      frozen_samples: 120           # reject x1 once bit-identical for 120 consecutive samples
                                    #   (2 min at dt = 1 s; a live transmitter shows noise or
                                    #   quantisation steps much sooner). 0 disables: use 0 for
                                    #   noise-free simulation (noise.x1_c: 0) and for historian
                                    #   exports with compression (values repeated by design).
      stale_multiple: 5.0           # stream stale after 5 dt_s without an accepted sample
      sample_lag_multiple: 0.0      # reject samples stamped > this many dt_s behind the node
                                    #   clock (0: off; enable only when stamps and node clock
                                    #   share a time base)
    safety:
      safe_action: fallback-pi      # on invalid/stale inputs: the plant's own tuned PI
                                    #   (bumpless); hold and fixed are the alternatives
      fixed_opening_kg_s: 2.0       # fixed safe opening and the target after hold_timeout_s:
                                    #   the nominal design-point spray of config/plant.yaml, kg/s
      hold_timeout_s: 60.0          # hold the last command at most 60 s without a usable
                                    #   measurement, then ramp to fixed_opening_kg_s, s
      recovery_samples: 10          # 10 consecutive good samples before leaving the safe action
      fault_max_age_samples: 2      # fault estimate older than 2 samples: phi_hat = 0
      phi_max: 0.9                  # compensation uses at most phi_hat = 0.9 (gain <= 10)
      max_abs_e1_c: 20.0            # state estimate with |e1| above 20 degC is not trusted

hrsg_plant_sim:
  ros__parameters:
    # validation: checks DCS-log / bag samples before they are published
    validation:
      enabled: true                 # false: every sample passes (debugging only)
      x1_min_c: 0.0                 # outlet steam temperature x1 plausible range, degC
      x1_max_c: 700.0
      temperature_min_c: 0.0        # d4 (inlet steam) and d5 (spray water) plausible range, degC
      temperature_max_c: 700.0
      fuel_flow_max_kg_s: 1000.0    # d1 in [0, this], kg/s
      steam_flow_min_kg_s: 0.1      # d2, d7 in [this, steam_flow_max_kg_s], kg/s (> 0: the
      steam_flow_max_kg_s: 1000.0   #   model divides by d7)
      d3_abs_max_k_kg_s: 100000.0     # |d3| (metal heat-storage term), K*kg/s
      d6_abs_max_c_s: 10.0          # |d6| (rate of d4), degC/s
      dt_min_s: 0.001               # accepted sample period, s
      dt_max_s: 60.0
      command_tolerance_kg_s: 0.000001   # u_cmd_kg_s may exceed [0, u_max] by this much, kg/s
      valve_pos_tolerance_kg_s: 0.2    # a valid valve_pos_kg_s may exceed [0, u_max] by this
                                       #   (transmitter noise is 0.04 kg/s, 5 sigma), kg/s
      frozen_samples: 120           # reject x1 once bit-identical for 120 consecutive samples
                                    #   (2 min at dt = 1 s; a live transmitter shows noise or
                                    #   quantisation steps much sooner). 0 disables: use 0 for
                                    #   noise-free simulation (noise.x1_c: 0) and for historian
                                    #   exports with compression (values repeated by design).
      stale_multiple: 5.0           # stream stale after 5 dt_s without an accepted sample
      sample_lag_multiple: 0.0      # reject samples stamped > this many dt_s behind the node
                                    #   clock (0: off; enable only when stamps and node clock
                                    #   share a time base)
    safety:
      command_stale_multiple: 3.0   # free-running mode: commands lost after 3 dt_s
      command_loss_action: hold     # the valve's own fallback: keep the last applied command
      command_fixed_kg_s: 2.0       # used by command_loss_action: fixed, kg/s
