# Shell parameters of the node processes (four; five with `hrsg run --diagnosis`), ros__parameters
# layout: handed to every node with --ros-args --params-file, BEFORE config/nodes.yaml (algorithm
# parameters), config/safety.yaml, config/diagnosis.yaml and the run's parameters. It must come
# first: it holds the only `/**` section, and rcl ranks sections by their first appearance across
# all files, so a `/**` seen after a node's own section would override that node's values.
# Declared names, types, ranges and meanings: hrsg_ros.parameters (COMMON_SHELL_SPECS and one
# table per node, SHELL_SPECS_BY_NODE). `hrsg run` writes a run_params.yaml with node-specific
# sections (timing mode, scenario, controller, formulation, rate, --set
# hrsg_<node>.<param>=...), which take precedence over these values.
# Topics and QoS: docs/graph.md.

/**:
  ros__parameters:
    use_sim_time: true          # the nodes take time from /clock (published by the plant)
    timing_mode: lockstep       # lockstep (deterministic, = in-process harness) | realtime
    qos_depth: 1000             # KEEP_LAST depth of the reliable data topics, samples: covers
                                #   any late subscription match in lockstep (transient local)
    fail_at_sample: -1          # TEST HOOK only: raise at sample k (-1: off)
    model_config: ""            # nominal plant model file; "" = config/plant.yaml
    diagnostics_period_s: 5.0   # safety health '<node>: health' on /diagnostics every 5 s of
                                #   the node clock (sim time; the plant: steady clock)

hrsg_plant_sim:
  ros__parameters:
    use_sim_time: false         # the plant IS the clock source: it publishes /clock
    scenario: pareh_sar_valve_degradation_1h   # file path or name under config/scenarios/
    rate: 1.0                   # realtime: simulated seconds per wall-clock second
    start_subscribers: ""       # '/topic=node,node;...' that must be discovered before start
                                #   (hrsg run fills it in; "" = generic matched-count check only)
    autostart: false            # true: start without the start service once matched (by hand)
    test_hooks:                 # TEST HOOKS only (fault injection into /hrsg/measurement; all off)
      drop_fraction: 0.0        #   fraction of measurements not published (realtime only)
      seed: 0                   #   seed of the drop draw
      delay_s: 0.0              #   publish measurements this many wall seconds late
      nan_x1_samples: ""        #   "k,k,...": measured x1 = NaN at these samples
      spike_x1_samples: ""      #   "k,k,...": measured x1 + spike_x1_c at these samples
      spike_x1_c: 0.0           #   spike size, degC
      freeze_x1_from: -1        #   measured x1 frozen from this sample on (-1: off)

hrsg_observer:
  ros__parameters:
    initial_phi_hat: -1.0       # phi_hat_{-1} at sample 0; -1 = ask hrsg_pinn (phi_hat_prior)
    diagnosis_leak: false       # true: add the diagnosis's leak (/hrsg/valve_health) to the spray

hrsg_pinn:
  ros__parameters:
    estimator: pinn             # pinn (the paper's online PINN) | rls | ekf (config/estimators.yaml)

hrsg_controller:
  ros__parameters:
    scenario: pareh_sar_valve_degradation_1h   # the setpoint schedule x1_ref(t) is read from it
    controller: smc             # smc | pid | pi | smc-oracle (evaluation only) | smc-nofault
    formulation: default        # paper | default
    shadow: false               # true: publish only /hrsg/valve_recommendation (shadow=true)
    valve_health_input: false   # true: read /hrsg/valve_health, report 'heating authority'
    heating_authority_margin_c: 1.0   # degC below setpoint = cold (diagnosis: cold_margin_c)
    sensor_fault_action: false  # true: a diagnosed x1 transmitter fault -> the safe action

hrsg_diagnosis:
  ros__parameters:
    scenario: ""                # setpoint schedule to judge against; "" = setpoint_c of diagnosis.yaml
    publish_every_sample: false # true: ValveHealth every sample (hrsg run --diagnosis: the observer
                                #   takes its leak from it); false: every publish_period_s + on change
    checkpoint_path: ""         # state saved here and resumed at configure ("" = none; hrsg run
                                #   and hrsg gateway set one for a respawned diagnosis)
    checkpoint_interval_samples: 60

# Run validity (read by hrsg run, not by a node; declared in hrsg_harness.preflight.VALIDITY_SPECS).
# A graph run with more late realtime ticks (a tick that applied a stale command), or more
# samples whose command never reached the plant, than these shares of its samples is marked
# "valid": false (with "invalid_reason") in metrics.json and `hrsg run` exits 3.
hrsg_orchestrator:
  ros__parameters:
    validity:
      max_late_tick_share: 0.05       # share of samples, 0..1
      max_missed_command_share: 0.05  # share of samples, 0..1
