"""The one home of the graph's names: topics, node names, services, diagnostics, timing modes,
controllers and formulations.

Topic table with types and QoS: docs/graph.md.
"""
from __future__ import annotations

from typing import Literal

TOPIC_MEASUREMENT = "/hrsg/measurement"
TOPIC_TRUTH = "/hrsg/truth"
TOPIC_STATE = "/hrsg/state_estimate"
TOPIC_FAULT = "/hrsg/fault_estimate"
TOPIC_COMMAND = "/hrsg/valve_command"
TOPIC_RECOMMENDATION = "/hrsg/valve_recommendation"
TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"
#: hrsg_msgs/ValveHealth of the valve and sensor diagnosis (hrsg_diagnosis, issue #13).
TOPIC_VALVE_HEALTH = "/hrsg/valve_health"

NODE_PLANT = "hrsg_plant_sim"
NODE_OBSERVER = "hrsg_observer"
NODE_PINN = "hrsg_pinn"
NODE_CONTROLLER = "hrsg_controller"
NODE_ORCHESTRATOR = "hrsg_orchestrator"
NODE_GATEWAY = "hrsg_dcs_gateway"
NODE_DIAGNOSIS = "hrsg_diagnosis"
#: The replay graph: the player (recorded or DCS data onto the topics), the evaluator (the
#: replay session's own node); the bag recorder of every graph; the gateway session's node.
NODE_PLAYER = "hrsg_player"
NODE_REPLAY = "hrsg_replay"
NODE_RECORDER = "hrsg_recorder"
NODE_GATEWAY_SESSION = "hrsg_gateway_session"
#: The live view (``--live``): the Foxglove WebSocket bridge of every graph (hrsg_live).
NODE_LIVE = "hrsg_live"

#: std_srvs/Trigger served by the plant: start publishing sample 0 (refused until matched).
SERVICE_PLANT_START = f"/{NODE_PLANT}/start"
#: DiagnosticStatus.name of the plant's run status on /diagnostics.
DIAG_PLANT_RUN = f"{NODE_PLANT}: run"
#: The replay player's start service and run status (as the plant's).
SERVICE_PLAYER_START = f"/{NODE_PLAYER}/start"
DIAG_PLAYER_RUN = f"{NODE_PLAYER}: run"
#: DiagnosticStatus.name of the DCS gateway's link and handover status.
DIAG_DCS = f"{NODE_GATEWAY}: dcs"
#: DiagnosticStatus.name of the live view's client and loss counters.
DIAG_LIVE = f"{NODE_LIVE}: live"
#: Derived channels of the live view (Foxglove WebSocket only, never ROS topics): what an
#: engineer wants at a glance, computed from the graph's topics (docs/live.md).
LIVE_CONTROL_ERROR = "/hrsg/live/control_error"
LIVE_MODE = "/hrsg/live/controller_mode"
LIVE_HANDOVER = "/hrsg/live/handover"
LIVE_HEALTH = "/hrsg/live/health"
LIVE_VALVE_VERDICT = "/hrsg/live/valve_verdict"
#: ``hrsg dcs-sim --live``: the virtual DCS's valve block per cycle (JSON, synthetic data).
LIVE_DCS_BLOCK = "/hrsg/live/dcs_block"
#: Suffix of every node's link status on /diagnostics (``hrsg_pinn: links``), see LinkReporter.
DIAG_LINKS_SUFFIX = ": links"

#: The measured outlet setpoint in force, degC: the PlantMeasurement field and the historian
#: tag map's signal of a setpoint column (config/dcs_tags.yaml).
SIGNAL_SETPOINT = "setpoint_c"
#: The measured attemperator-outlet (x2) temperature, degC: the PlantMeasurement field and the
#: signal of an x2 transmitter's tag in both tag maps (config/dcs_opcua.yaml, dcs_tags.yaml).
SIGNAL_X2 = "x2_c"

TimingMode = Literal["lockstep", "realtime"]
TIMING_MODES: tuple[str, ...] = ("lockstep", "realtime")
LOCKSTEP: TimingMode = "lockstep"
REALTIME: TimingMode = "realtime"

#: Controllers by name (hrsg_controller.factory builds each): the one-sided SMC with the PINN's
#: phi_hat, the plant's PID (paper section 5), the SIMC-tuned PI, the SMC given the true phi
#: (evaluation only: it reads /hrsg/truth) and the SMC with phi_hat forced to 0.
CONTROLLER_SMC = "smc"
CONTROLLER_PID = "pid"
CONTROLLER_PI = "pi"
CONTROLLER_ORACLE = "smc-oracle"
CONTROLLER_NOFAULT = "smc-nofault"
#: The tuned PI plus the model feedforward (what plants run), and that with fault compensation.
CONTROLLER_PI_FF = "pi-ff"
CONTROLLER_PI_FF_FTC = "pi-ff-ftc"
CONTROLLERS: tuple[str, ...] = (CONTROLLER_SMC, CONTROLLER_PID, CONTROLLER_PI, CONTROLLER_ORACLE,
                                CONTROLLER_NOFAULT, CONTROLLER_PI_FF, CONTROLLER_PI_FF_FTC)
#: The SMC variants among :data:`CONTROLLERS` (one control law, three sources of phi_hat).
SMC_VARIANTS: tuple[str, ...] = (CONTROLLER_SMC, CONTROLLER_ORACLE, CONTROLLER_NOFAULT)
#: Controllers that need no ground truth (what a replay of recorded or DCS data can run).
REPLAY_CONTROLLERS: tuple[str, ...] = tuple(c for c in CONTROLLERS if c != CONTROLLER_ORACLE)
#: Formulations of every algorithm: ``paper`` = the equations as printed, ``default`` = ours.
FORMULATIONS: tuple[str, ...] = ("paper", "default")
#: Fault estimators by name (hrsg_pinn.estimators builds each): the online PINN (the paper's,
#: the default), recursive least squares and the augmented-state EKF.
ESTIMATORS: tuple[str, ...] = ("pinn", "rls", "ekf")
