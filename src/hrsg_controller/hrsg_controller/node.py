"""hrsg_controller: the valve controller (one-sided SMC of paper eq. 7, or a baseline) as a node.

Run: ``python -m hrsg_controller.node --ros-args --params-file config/nodes.yaml --params-file
config/graph.yaml``. Algorithm parameters: the ``hrsg_controller`` section of config/nodes.yaml
(:data:`hrsg_controller.factory.PARAMETER_SPECS`); shell parameters (``controller``,
``formulation``, ``scenario``): config/graph.yaml.

Subscribes ``/hrsg/measurement``, ``/hrsg/state_estimate``, ``/hrsg/fault_estimate`` (and
``/hrsg/truth`` for ``smc-oracle`` only, ``/hrsg/valve_health`` with ``valve_health_input:
true``); publishes ``/hrsg/valve_command`` (parameter ``shadow: true``: only
``/hrsg/valve_recommendation``, with ``shadow = true``) and, with ``valve_health_input``,
``hrsg_controller: heating authority`` on /diagnostics (advice only). docs/CONTRACTS.md step 4:
``cmd_k = controller.step(meas_k, est_k, fault_k, x1_ref(t_k))``, x1_ref_k the measured
``meas_k.setpoint_c``, where that is NaN the scenario's schedule.

Controllers (parameter ``controller``, built by :func:`hrsg_controller.factory.make_controller`):
``smc`` (default), ``pid``, ``pi``, ``pi-ff``, ``pi-ff-ftc``, ``smc-nofault`` and ``smc-oracle``
(an evaluation device compensating with the TRUE fault, never deployable). Modes ``lockstep``
(sample k once all its inputs are present, strictly in order) and ``realtime`` (a fault estimate
triggers its sample's step; never goes back in time). A managed lifecycle node
(:class:`hrsg_ros.lifecycle.ShellNode`); ``deactivate`` hands back: no command until activated.

Inputs, setpoint, modes and lifecycle in full: docs/method-notes.md, "One-sided SMC",
``hrsg_controller/node.py``.
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray

from hrsg_controller import safety as safety_mod
from hrsg_controller.authority import (
    DIAG_HEATING_AUTHORITY,
    AuthorityMonitor,
    x1_diagnosed_faulty,
)
from hrsg_controller.factory import PARAMETER_SPECS, ControllerConfig, make_controller
from hrsg_core import names
from hrsg_core import validation as val
from hrsg_core.health import HealthInputs, HealthReport, counters_snapshot, health_inputs
from hrsg_core.schema import from_params
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate, Truth, setpoint_in_force
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement, PlantTruth
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import SampledProfile, load_scenario
from hrsg_ros import diagnostics as diag
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import (
    command_to_msg,
    fault_from_msg,
    measurement_from_msg,
    stamp_from_seconds,
    state_from_msg,
    truth_from_msg,
    valve_health_from_msg,
)
from hrsg_ros.entry import run_node
from hrsg_ros.gate import LinkReporter
from hrsg_ros.lifecycle import ShellNode
from hrsg_ros.lockstep import SAME_OR_NEWEST, FailHook, SampleAligner

ORACLE = names.CONTROLLER_ORACLE
#: Closed end of the valve range, kg/s (hrsg_plant_sim.model.ValveParams: range 0..u_max_kg_s).
U_CLOSED_KG_S = 0.0


class ControllerNode(ShellNode):
    """Measurement + state estimate + fault estimate of sample k -> valve command of sample k."""

    def __init__(self) -> None:
        super().__init__(names.NODE_CONTROLLER)

    def configure(self) -> None:
        """Parameters, safe controller, setpoint schedule, command publisher and inputs."""
        # checked once, by schema.from_params (formulation included)
        ctrl_cfg = params.declare_config(self, PARAMETER_SPECS,
                                         lambda v, where: from_params(ControllerConfig, v, where))
        shell = params.declare_specs(self,
                                     params.COMMON_SHELL_SPECS + params.CONTROLLER_SHELL_SPECS)
        overrides = params.declare_scenario_overrides(self)
        model_cfg = load_model_config(shell["model_config"] or None)
        self.controller_name: str = shell["controller"]
        where = f"node {self.get_name()} parameters"
        safety = params.nested_parameters(params.declare_specs(
            self, val.PARAMETER_SPECS + safety_mod.PARAMETER_SPECS))
        form = shell["formulation"]
        # safety layer: validation, fallback PI, clamp and rate limit around the controller
        self._ctrl = safety_mod.SafeController(
            make_controller(self.controller_name, form, ctrl_cfg, model_cfg),
            safety_mod.ControllerSafetyConfig(
                validation=val.ValidationConfig.from_params(
                    safety, model_cfg.valve.u_max_kg_s, where, names.NODE_CONTROLLER),
                safety=safety_mod.SafetyConfig.from_params(safety, where)),
            model_cfg.valve.u_max_kg_s, model_cfg.valve.rate_limit_kg_s2,
            lambda: make_controller("pi", form, ctrl_cfg, model_cfg))
        scenario = load_scenario(shell["scenario"], overrides)
        self._ref = SampledProfile(scenario.setpoint, scenario.dt_s)   # one block in memory
        self._dt_s = scenario.dt_s
        self._mode: str = shell["timing_mode"]
        self._oracle = self.controller_name == ORACLE
        self._fail = FailHook(self, shell["fail_at_sample"])
        depth = shell["qos_depth"]

        # sample k: meas_k, est_k, fault_k (smc-oracle: truth_k) and, with sensor_fault_action,
        # x1_diagnosed_faulty of health_{k-1}; realtime: the newest fault estimate triggers
        self._align = SampleAligner(self._mode, depth, self._on_sample, trigger="fault")
        for name in ("meas", "est", "fault"):
            self._align.add(name)
        self._shadow: bool = bool(shell["shadow"])
        # shadow mode: no /hrsg/valve_command publisher at all, so nothing can act on the output
        self._out_topic = names.TOPIC_RECOMMENDATION if self._shadow else names.TOPIC_COMMAND
        self._pub = self.create_lifecycle_publisher(ValveCommandMsg, self._out_topic,
                                                    qos.publisher_qos(depth))
        self._links = LinkReporter(self, {self._out_topic: self._pub})
        self._last_mode = ""
        self._last_pub_index = -1
        self._stale_commands = 0
        self._respawns = diag.respawn_count_from_env()
        self._health = diag.HealthReporter(self, shell["diagnostics_period_s"], self._health_inputs,
                                           lambda: counters_snapshot(safe_controller=self._ctrl))
        # realtime: between samples, a stale measurement stream sends the safe action (node
        # clock = sim time from /clock, the time base of the validator). Lockstep: never (the
        # plant waits for each command; a timer command would break the sample order).
        self._tick_timer = (self.create_timer(self._dt_s, self._on_tick)
                            if self._mode == names.REALTIME else None)
        inputs = qos.input_qos(self._mode, depth)
        self._subs: list[Any] = [
            self.create_subscription(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                     self._input("meas", measurement_from_msg), inputs),
            self.create_subscription(StateEstimateMsg, names.TOPIC_STATE,
                                     self._input("est", state_from_msg), inputs),
            self.create_subscription(FaultEstimateMsg, names.TOPIC_FAULT,
                                     self._input("fault", fault_from_msg), inputs),
        ]
        if self._oracle:  # evaluation only: the true phi replaces the estimate
            self._align.add("truth", realtime=SAME_OR_NEWEST)
            self._subs.append(self.create_subscription(
                PlantTruth, names.TOPIC_TRUTH, self._input("truth", truth_from_msg), inputs))
        self._authority: AuthorityMonitor | None = None
        #: sensor_fault_action: the sample waits for x1_diagnosed_faulty of health_{k-1}
        self._x1_faulty = False
        if shell["valve_health_input"]:  # the heating-authority status is advice only
            self._authority = AuthorityMonitor(shell["heating_authority_margin_c"], U_CLOSED_KG_S)
            self._authority_pub = self.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                                        qos.diagnostics_qos())
            acts = bool(shell["sensor_fault_action"])
            if acts:
                self._x1_faulty = True
                self._align.add("x1_faulty", lag=1, first=lambda: False, default=lambda: False)
            self._subs.append(self.create_subscription(
                ValveHealthMsg, names.TOPIC_VALVE_HEALTH, self._on_valve_health,
                inputs if acts else qos.input_qos(names.REALTIME, depth)))
            self._authority_timer = self.create_timer(shell["diagnostics_period_s"],
                                                      self._repeat_authority)
        self.get_logger().info(f"{self._mode} mode; controller {self.controller_name}, "
                               f"output {self._out_topic}, "
                               f"formulation {shell['formulation']}, scenario setpoint of "
                               f"{scenario.name}")

    def _health_inputs(self, now_s: float, running_s: float, previous: dict | None) -> HealthInputs:
        """Safety health: validator rejections, input age, fallback engaged and command mode."""
        c = self._ctrl.counters
        return health_inputs(now_s, running_s, safe_controller=self._ctrl,
                             previous_counters=previous, respawn_count=self._respawns,
                             extra={"mode": self._last_mode,
                                    "safe_action": self._ctrl.cfg.safety.safe_action,
                                    "fallback_engaged_count": str(c.get("fallback_engaged", 0)),
                                    "degraded_count": str(c.get("degraded", 0)),
                                    "stale_commands": str(self._stale_commands)})

    def _on_tick(self) -> None:
        """Realtime timer: if the measurement stream is stale, publish the safe action.

        The command is stamped for the sample the plant is at now (``t / dt_s`` on the sim
        clock), so the plant, which only takes commands newer than the last, applies it.
        """
        now_s = self.get_clock().now().nanoseconds * 1e-9
        cmd = self._ctrl.tick(now_s)
        if cmd is None:
            return
        k = max(int(cmd.sample_index), int(round(now_s / self._dt_s)))
        if k <= self._last_pub_index:
            return
        cmd = replace(cmd, sample_index=k)
        if self._shadow:
            cmd = replace(cmd, shadow=True)
        self._stale_commands += 1
        self._publish(cmd, k * self._dt_s)

    def _publish(self, cmd: Any, t_s: float) -> None:
        self._pub.publish(command_to_msg(cmd, t_s))
        self._last_mode = str(cmd.mode)
        self._last_pub_index = max(self._last_pub_index, int(cmd.sample_index))

    def x1_ref_c(self, k: int) -> float:
        """Setpoint at sample k >= 0 (sampled as the plant and the harness sample it)."""
        return self._ref.at_sample(max(0, k))

    def _input(self, name: str, convert: Any) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            item = convert(msg)
            self._align.put(name, item.sample_index, item)
        return callback

    def _on_sample(self, k: int, items: dict[str, Any]) -> bool:
        self._process(items["meas"], items["est"], items["fault"], items.get("truth"),
                      bool(items.get("x1_faulty", False)))
        return True

    def _process(self, meas: Measurement | None, est: StateEstimate | None,
                 fault: FaultEstimate | None, truth: Truth | None,
                 x1_faulty: bool = False) -> None:
        assert meas is not None and est is not None and fault is not None
        k = meas.sample_index
        self._fail.check(k)
        if self._oracle and truth is not None:
            fault = replace(fault, phi_hat=truth.phi, confidence=1.0)
        now_s = self.handling_time_s(self._mode, meas.t_s)
        sp = setpoint_in_force(meas, self.x1_ref_c(k))
        cmd = self._ctrl.step(meas, est, fault, sp, now_s, x1_faulty)
        if self._shadow:
            cmd = replace(cmd, shadow=True)
        self._publish(cmd, meas.t_s)
        if self._authority is not None:
            report = self._authority.on_sample(k, meas.x1_c, sp, cmd.u_kg_s)
            if report is not None:
                self._publish_authority(report, stamp_from_seconds(meas.t_s))

    def _on_valve_health(self, msg: ValveHealthMsg) -> None:
        h = valve_health_from_msg(msg)
        if self._authority is not None:
            self._authority.on_valve_health(h)
        if self._x1_faulty:
            self._align.put("x1_faulty", h.sample_index, x1_diagnosed_faulty(h))

    def _repeat_authority(self) -> None:
        """Diagnostics period: repeat the newest heating-authority report."""
        if self._authority is not None and self._authority.last_report is not None:
            self._publish_authority(self._authority.last_report, self.get_clock().now().to_msg())

    def _publish_authority(self, report: HealthReport, stamp: Any) -> None:
        status = diag.to_diagnostic_status(report, DIAG_HEATING_AUTHORITY, "")
        self._authority_pub.publish(diag.to_diagnostic_array([status], stamp))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_controller.node`` and the ``node`` console script)."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
