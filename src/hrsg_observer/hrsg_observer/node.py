"""hrsg_observer: the sliding mode observer (paper eq. 3) as a ROS 2 node.

Run: ``python -m hrsg_observer.node --ros-args --params-file config/nodes.yaml --params-file
config/graph.yaml``. Algorithm parameters: the ``hrsg_observer`` section of config/nodes.yaml
(:data:`hrsg_observer.smo.PARAMETER_SPECS`); shell parameters: config/graph.yaml. A managed
lifecycle node (:class:`hrsg_ros.lifecycle.ShellNode`): ``configure`` reads the parameters
and builds the guarded observer, ``activate`` enables the state-estimate publisher.

Subscribes ``/hrsg/measurement`` and ``/hrsg/fault_estimate`` (with the shell parameter
``diagnosis_leak`` also ``/hrsg/valve_health``, whose leak of sample k-1 enters the effective
spray); publishes ``/hrsg/state_estimate``. Never reads ``/hrsg/truth``.
Order of operations (docs/CONTRACTS.md step 2): ``est_k = smo.step(meas_k, phi_hat_{k-1})``;
``lockstep`` processes sample k strictly in order once its inputs are present, ``realtime``
every newer measurement at once with the newest fault estimate. The observer itself is created
at the first processed measurement (:func:`hrsg_observer.smo.make_observer`, the harness's call).

Lockstep/realtime inputs and phi_hat_{-1} in full: docs/method-notes.md, "Sliding mode
observer", ``hrsg_observer/node.py``.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.parameter_client import AsyncParameterClient

from hrsg_core import names
from hrsg_core import validation as val
from hrsg_core.health import HealthInputs, counters_snapshot, health_inputs
from hrsg_core.schema import from_params
from hrsg_core.signals import Measurement
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg
from hrsg_observer.guarded import GuardedObserver
from hrsg_observer.smo import PARAMETER_SPECS, SmoConfig
from hrsg_plant_sim.model import load_model_config
from hrsg_ros import diagnostics as diag
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import (
    fault_from_msg,
    measurement_from_msg,
    state_to_msg,
    valve_health_from_msg,
)
from hrsg_ros.entry import run_node
from hrsg_ros.gate import LinkReporter
from hrsg_ros.lifecycle import ShellNode
from hrsg_ros.lockstep import FailHook, SampleAligner

#: Seconds after which an unanswered request for the PINN's prior is repeated.
PRIOR_RETRY_S = 1.0


class ObserverNode(ShellNode):
    """Measurement + phi_hat_{k-1} -> state estimate of sample k."""

    def __init__(self) -> None:
        super().__init__(names.NODE_OBSERVER)

    def configure(self) -> None:
        """Parameters, guarded SMO, prior request, publisher and inputs."""
        shell = params.declare_specs(self, params.COMMON_SHELL_SPECS + params.OBSERVER_SHELL_SPECS)
        smo_cfg = params.declare_config(self, PARAMETER_SPECS,   # checked once, by from_params
                                        lambda v, where: from_params(SmoConfig, v, where))
        self._where = f"node {self.get_name()} parameters"
        self._model_cfg = load_model_config(shell["model_config"] or None)
        safety = params.nested_parameters(params.declare_specs(
            self, val.PARAMETER_SPECS + val.OBSERVER_SAFETY_SPECS))
        # safety layer (docs/method-notes.md): validator before the SMO, divergence monitor
        self._guarded = GuardedObserver(
            self._model_cfg, smo_cfg,
            val.ValidationConfig.from_params(safety, self._model_cfg.valve.u_max_kg_s,
                                             self._where, names.NODE_OBSERVER),
            val.ObserverSafetyConfig.from_params(safety, self._where), file=self._where)
        self._mode: str = shell["timing_mode"]
        self._fail = FailHook(self, shell["fail_at_sample"])
        depth = shell["qos_depth"]

        self._prior: float | None = None
        # sample k: meas_k, phi_hat_{k-1} (k = 0: the prior) and leak_{k-1} (k = 0: none)
        self._align = SampleAligner(self._mode, depth, self._on_sample, trigger="meas")
        self._align.add("meas")
        self._align.add("phi", lag=1, first=lambda: self._prior,
                        default=lambda: self._prior or 0.0)
        self._leaks = bool(shell["diagnosis_leak"])
        if self._leaks:
            self._align.add("leak", lag=1, first=lambda: 0.0, default=lambda: 0.0)
        self._prior_asked_s: float | None = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._prior_client: AsyncParameterClient | None = None
        self._prior_timer: Any = None
        if shell["initial_phi_hat"] >= 0.0:
            self._prior = shell["initial_phi_hat"]
        else:
            self._prior_client = AsyncParameterClient(self, names.NODE_PINN)

        self._pub = self.create_lifecycle_publisher(StateEstimateMsg, names.TOPIC_STATE,
                                                    qos.publisher_qos(depth))
        self._links = LinkReporter(self, {names.TOPIC_STATE: self._pub})
        self._respawns = diag.respawn_count_from_env()
        self._health = diag.HealthReporter(self, shell["diagnostics_period_s"], self._health_inputs,
                                           lambda: counters_snapshot(self._guarded.validator))
        inputs = qos.input_qos(self._mode, depth)
        self._sub_meas = self.create_subscription(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                                  self._on_measurement, inputs)
        self._sub_fault = self.create_subscription(FaultEstimateMsg, names.TOPIC_FAULT,
                                                   self._on_fault, inputs)
        if self._leaks:
            self._sub_health = self.create_subscription(ValveHealthMsg, names.TOPIC_VALVE_HEALTH,
                                                        self._on_health, inputs)
        self.get_logger().info(f"{self._mode} mode; lam1={smo_cfg.lam1_c_s} "
                               f"lam2={smo_cfg.lam2_c_s}")

    def activate(self) -> None:
        """Ask the PINN node for its prior (every node is configured by now)."""
        if self._prior is None and self._prior_timer is None:
            self._prior_timer = self.create_timer(0.05, self._ask_prior, clock=self._steady)

    def _health_inputs(self, now_s: float, running_s: float, previous: dict | None) -> HealthInputs:
        """Safety health: validator rejections, input age, SMO re-initialisations."""
        mon = self._guarded.monitor.counters
        return health_inputs(now_s, running_s, validator=self._guarded.validator,
                             previous_counters=previous, respawn_count=self._respawns,
                             extra={"diverged_estimates": str(mon.get("diverged", 0)),
                                    "reinits": str(mon.get("reinits", 0))})

    # --- prior phi_hat_{-1} ------------------------------------------------------------------
    def _ask_prior(self) -> None:
        """Steady timer: (re)request the PINN's prior until it arrives.

        A request is repeated after :data:`PRIOR_RETRY_S`: with Fast DDS a service can look
        ready before its reply path is matched, and that reply is then dropped.
        """
        assert self._prior_client is not None
        if self._prior is not None or not self._prior_client.services_are_ready():
            return
        now = self._steady.now().nanoseconds * 1e-9
        if self._prior_asked_s is not None and now - self._prior_asked_s < PRIOR_RETRY_S:
            return
        self._prior_asked_s = now
        self._prior_client.get_parameters(["phi_hat_prior"], callback=self._got_prior)

    def _got_prior(self, future: Any) -> None:  # rclpy Future of GetParameters.Response
        if self._prior is not None:
            return
        values = future.result().values if future.result() is not None else []
        if values and values[0].type == ParameterType.PARAMETER_DOUBLE:
            self._prior = float(values[0].double_value)
            self.get_logger().info(f"phi_hat prior from {names.NODE_PINN}: {self._prior}")
            if self._prior_timer is not None:
                self._prior_timer.cancel()
            self._align.drain()

    @property
    def prior(self) -> float | None:
        """phi_hat_{-1} once known."""
        return self._prior

    # --- inputs ------------------------------------------------------------------------------
    def _on_measurement(self, msg: PlantMeasurement) -> None:
        meas = measurement_from_msg(msg)
        self._align.put("meas", meas.sample_index, meas)

    def _on_fault(self, msg: FaultEstimateMsg) -> None:
        fault = fault_from_msg(msg)
        self._align.put("phi", fault.sample_index, fault.phi_hat)

    def _on_health(self, msg: ValveHealthMsg) -> None:
        h = valve_health_from_msg(msg)
        self._align.put("leak", h.sample_index, h.observer_leak_kg_s)

    def _on_sample(self, k: int, items: dict[str, Any]) -> bool:
        return self._process(items["meas"], items["phi"], items.get("leak", 0.0))

    def _process(self, meas: Measurement, phi_hat_prev: float, leak_kg_s: float = 0.0) -> bool:
        """Step the observer on one sample; True if it was handled (an estimate published)."""
        k = meas.sample_index
        self._fail.check(k)
        now_s = self.handling_time_s(self._mode, meas.t_s)
        est = self._guarded.step(meas, phi_hat_prev, now_s, leak_kg_s)
        if est is None:  # duplicate / out-of-order sample, dropped
            return False
        self._pub.publish(state_to_msg(est, meas.t_s))
        return True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_observer.node`` and the ``node`` console script)."""
    return run_node(ObserverNode, args)


if __name__ == "__main__":
    sys.exit(main())
