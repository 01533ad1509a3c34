"""hrsg_pinn: the online PINN fault estimator (paper eq. 4-6) as a ROS 2 node.

Run: ``python -m hrsg_pinn.node --ros-args --params-file config/nodes.yaml --params-file
config/graph.yaml``. Algorithm parameters: the ``hrsg_pinn`` section of config/nodes.yaml
(:data:`hrsg_pinn.estimator.PARAMETER_SPECS`, ``formulation`` included); shell parameters:
config/graph.yaml, among them ``estimator`` (pinn | rls | ekf: :mod:`hrsg_pinn.estimators`).

Subscribes ``/hrsg/measurement`` and ``/hrsg/state_estimate``; publishes
``/hrsg/fault_estimate`` (phi_hat in (0, 1), confidence, learning flag, loss). It learns online
at every sample (:meth:`~hrsg_pinn.estimator.PinnFaultEstimator.step`, docs/CONTRACTS.md step 3:
``fault_k = pinn.step(meas_k, est_k)``). Never reads ``/hrsg/truth``. ``lockstep``: sample k
once meas_k and est_k are present, strictly in order; ``realtime``: each state estimate at once
with its sample's measurement. torch runs with one intra-op thread. Read-only parameter
``phi_hat_prior`` (declared on ``configure``): the estimator's initial phi_hat.
A managed lifecycle node (:class:`hrsg_ros.lifecycle.ShellNode`): ``configure`` builds the
guarded estimator (resuming a checkpoint if one is set and present), ``activate`` enables the
fault-estimate publisher, ``cleanup``/``shutdown`` write the checkpoint.

Modes and the one torch thread: docs/method-notes.md, "PINN fault estimator", ``hrsg_pinn/node.py``.
"""
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

from hrsg_core import names
from hrsg_core import validation as val
from hrsg_core.health import HealthInputs, counters_snapshot, health_inputs
from hrsg_core.signals import Measurement, StateEstimate
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_pinn import estimators
from hrsg_pinn import guard as guard_mod
from hrsg_pinn.estimator import PARAMETER_SPECS, PinnConfig
from hrsg_pinn.validated import ValidatedEstimator
from hrsg_plant_sim.model import load_model_config
from hrsg_ros import diagnostics as diag
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import fault_to_msg, measurement_from_msg, state_from_msg
from hrsg_ros.entry import run_node
from hrsg_ros.gate import LinkReporter
from hrsg_ros.lifecycle import ShellNode
from hrsg_ros.lockstep import FailHook, SampleAligner


class PinnNode(ShellNode):
    """Measurement + state estimate of sample k -> fault estimate of sample k."""

    def __init__(self) -> None:
        super().__init__(names.NODE_PINN)
        torch.set_num_threads(1)

    def configure(self) -> None:
        """Parameters, guarded estimator (checkpoint resumed), prior, publisher and inputs."""
        shell = params.declare_specs(self, params.COMMON_SHELL_SPECS + params.PINN_SHELL_SPECS)
        pinn_cfg = params.declare_config(self, PARAMETER_SPECS,   # checked once, by from_params
                                         PinnConfig.from_params)
        model_cfg = load_model_config(shell["model_config"] or None)
        where = f"node {self.get_name()} parameters"
        safety = params.nested_parameters(params.declare_specs(
            self, val.PARAMETER_SPECS + guard_mod.PARAMETER_SPECS))
        self._guard_cfg = guard_mod.GuardConfig.from_params(safety, where)
        guarded = estimators.guarded(estimators.make_fault_estimator(
            shell["estimator"], model_cfg, pinn_cfg, file=where),
            self._guard_cfg)
        # phi_hat_prior is the fresh estimator's, also after a respawn: the observer's
        # phi_hat_{-1} must be the same whether or not this process resumed a checkpoint
        prior_phi = float(guarded.phi_hat)
        if self._guard_cfg.checkpoint_path and Path(self._guard_cfg.checkpoint_path).is_file():
            try:
                resumed = guarded.resume_from(self._guard_cfg.checkpoint_path)
                self.get_logger().warning(f"resumed from checkpoint "
                                          f"{self._guard_cfg.checkpoint_path} "
                                          f"(last good sample {resumed})")
            except guard_mod.CheckpointError as exc:
                self.get_logger().error(f"checkpoint {self._guard_cfg.checkpoint_path} unusable, "
                                        f"starting fresh: {exc}")
        self._pinn = ValidatedEstimator(
            guarded, val.ValidationConfig.from_params(safety, model_cfg.valve.u_max_kg_s, where,
                                                      names.NODE_PINN))
        self._mode: str = shell["timing_mode"]
        self._fail = FailHook(self, shell["fail_at_sample"])
        depth = shell["qos_depth"]
        if not self.has_parameter("phi_hat_prior"):
            self._declare_prior(prior_phi)
        # sample k: meas_k and est_k; realtime: the newest estimate with its measurement
        self._align = SampleAligner(self._mode, depth, self._on_sample, trigger="est")
        self._align.add("meas")
        self._align.add("est")
        self._pub = self.create_lifecycle_publisher(FaultEstimateMsg, names.TOPIC_FAULT,
                                                    qos.publisher_qos(depth))
        self._links = LinkReporter(self, {names.TOPIC_FAULT: self._pub})
        self._respawns = diag.respawn_count_from_env()
        self._learning: bool | None = None      # learning_active of the last fault estimate
        self._learning_since_s: float | None = None  # node time the learning gate last closed
        self._health = diag.HealthReporter(
            self, shell["diagnostics_period_s"], self._health_inputs,
            lambda: counters_snapshot(self._pinn.validator, guard=self._pinn.guard))
        inputs = qos.input_qos(self._mode, depth)
        self._sub_meas = self.create_subscription(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                                  self._on_measurement, inputs)
        self._sub_est = self.create_subscription(StateEstimateMsg, names.TOPIC_STATE,
                                                 self._on_state, inputs)
        self.get_logger().info(f"{self._mode} mode; estimator {shell['estimator']}, "
                               f"formulation {pinn_cfg.formulation}, "
                               f"phi_hat prior {self._pinn.phi_hat:.6g}")

    def _declare_prior(self, prior_phi: float) -> None:
        self.declare_parameter(
            "phi_hat_prior", prior_phi,
            ParameterDescriptor(description="the estimator's initial phi_hat (before any sample); "
                                "the observer's phi_hat_{-1} at sample 0",
                                read_only=True,
                                floating_point_range=[FloatingPointRange(
                                    from_value=0.0, to_value=1.0, step=0.0)]),
            ignore_override=True)

    def _health_inputs(self, now_s: float, running_s: float, previous: dict | None) -> HealthInputs:
        """Safety health: validator rejections, input age, learning gate, guard restores."""
        idle = 0.0
        if self._learning is False and self._learning_since_s is not None:
            idle = max(0.0, now_s - self._learning_since_s)
        return health_inputs(now_s, running_s, validator=self._pinn.validator,
                             previous_counters=previous, guard=self._pinn.guard,
                             learning=self._learning, learning_idle_s=idle,
                             respawn_count=self._respawns)

    def _on_measurement(self, msg: PlantMeasurement) -> None:
        meas = measurement_from_msg(msg)
        self._align.put("meas", meas.sample_index, meas)

    def _on_state(self, msg: StateEstimateMsg) -> None:
        est = state_from_msg(msg)
        self._align.put("est", est.sample_index, est)

    def _on_sample(self, k: int, items: dict[str, Any]) -> bool:
        return self._process(items["meas"], items["est"])

    def _process(self, meas: Measurement | None, est: StateEstimate | None) -> bool:
        """Step the estimator on one sample; True if it was handled (an estimate published)."""
        assert meas is not None and est is not None
        k = meas.sample_index
        self._fail.check(k)
        now_s = self.handling_time_s(self._mode, meas.t_s)
        fault = self._pinn.step(meas, est, now_s)  # validator + guard (+ periodic checkpoint)
        if fault is None:  # duplicate / out-of-order sample, dropped
            return False
        self._pub.publish(fault_to_msg(fault, meas.t_s))
        learning = bool(fault.learning_active)
        if not learning and self._learning is not False:
            self._learning_since_s = now_s
        self._learning = learning
        return True

    def release(self) -> None:
        """Checkpoint the last good state (if a checkpoint path is set)."""
        if self._guard_cfg.checkpoint_path:
            self._pinn.guard.checkpoint(self._guard_cfg.checkpoint_path)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_pinn.node`` and the ``node`` console script)."""
    return run_node(PinnNode, args)


if __name__ == "__main__":
    sys.exit(main())
