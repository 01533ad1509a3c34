"""The one home of the graph's names: topics, node names, services, diagnostics, timing modes.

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

NODE_PLANT = "hrsg_plant_sim"
NODE_OBSERVER = "hrsg_observer"
NODE_PINN = "hrsg_pinn"
NODE_CONTROLLER = "hrsg_controller"
NODE_ORCHESTRATOR = "hrsg_orchestrator"

#: std_srvs/Trigger served by the plant: start publishing sample 0 (refused until matched).
SERVICE_PLANT_START = f"/{NODE_PLANT}/start"
#: DiagnosticStatus.name of the plant's run status on /diagnostics.
DIAG_PLANT_RUN = f"{NODE_PLANT}: run"
#: Suffix of every node's link status on /diagnostics (``hrsg_pinn: links``), see LinkReporter.
DIAG_LINKS_SUFFIX = ": links"

TimingMode = Literal["lockstep", "realtime"]
TIMING_MODES: tuple[str, ...] = ("lockstep", "realtime")
LOCKSTEP: TimingMode = "lockstep"
REALTIME: TimingMode = "realtime"
