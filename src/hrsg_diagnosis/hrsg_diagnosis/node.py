"""hrsg_diagnosis: the valve and outlet-transmitter diagnosis as a ROS 2 node.

Run: ``python -m hrsg_diagnosis.node --ros-args --params-file config/diagnosis.yaml
--params-file config/graph.yaml``. Algorithm parameters: the ``hrsg_diagnosis`` section of
config/diagnosis.yaml (:data:`hrsg_diagnosis.config.PARAMETER_SPECS`); shell parameters: the
``/**`` section of config/graph.yaml. A managed lifecycle node
(:class:`hrsg_ros.lifecycle.ShellNode`): ``configure`` reads the parameters and builds the
diagnoser, ``activate`` enables the publishers.

Subscribes ``/hrsg/measurement`` only (never the truth). Each measurement newer than the last
processed one is diagnosed at once (:meth:`hrsg_diagnosis.diagnoser.Diagnoser.step`) against
the setpoint of sample k (the measured ``setpoint_c``, else the ``scenario`` shell parameter's
schedule, as the controller and the in-process harness use it; neither: ``setpoint_c``). A
``hrsg_msgs/ValveHealth`` goes out on ``/hrsg/valve_health`` for every sample with
``publish_every_sample`` (the observer takes its leak from it: ``hrsg run --diagnosis``),
else every ``publish_period_s`` of sample time and whenever the class, the level or ``judged``
changes; the summary ``hrsg_diagnosis: valve health`` (OK/WARN/ERROR, message, key values)
goes on ``/diagnostics`` every ``summary_period_s`` of sample time and on every level change.

With ``checkpoint_path`` set, the diagnosis state (:mod:`hrsg_diagnosis.checkpoint`) is saved
every ``checkpoint_interval_samples`` samples and at cleanup, and ``configure`` resumes it (a
respawned node keeps its history, trend and forecast; samples up to the saved one are
skipped, the gap after it restarts the windows). A checkpoint of another setup is logged as
unusable and the node starts fresh.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray

from hrsg_core import names
from hrsg_core.health import Level
from hrsg_core.signals import ValveHealth, setpoint_in_force
from hrsg_diagnosis import checkpoint, wording
from hrsg_diagnosis.config import PARAMETER_SPECS, DiagnosisConfig
from hrsg_diagnosis.diagnoser import Diagnoser, make_diagnoser
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import SampledProfile, load_scenario
from hrsg_ros import diagnostics as diag
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import measurement_from_msg, stamp_from_seconds, valve_health_to_msg
from hrsg_ros.entry import run_node
from hrsg_ros.gate import LinkReporter
from hrsg_ros.lifecycle import ShellNode


def summary_values(h: ValveHealth) -> dict[str, object]:
    """The key values of the /diagnostics summary."""
    return {"class": h.fault_class, "confidence": h.class_confidence, "judged": h.judged,
            "phi_hat": h.phi_hat, "phi_confidence": h.phi_confidence,
            "leak_kg_s": h.leak_hat_kg_s, "leak_confidence": h.leak_confidence,
            "time_to_threshold_h": h.time_to_threshold_h, "sample_index": h.sample_index}


class DiagnosisNode(ShellNode):
    """Measurement -> ValveHealth and the /diagnostics summary."""

    def __init__(self) -> None:
        super().__init__(names.NODE_DIAGNOSIS)

    def configure(self) -> None:
        """Parameters, diagnoser, publishers and the measurement input."""
        shell = params.declare_specs(self, params.COMMON_SHELL_SPECS
                                     + params.DIAGNOSIS_SHELL_SPECS)
        overrides = params.declare_scenario_overrides(self)
        algo = params.nested_parameters(params.declare_specs(self, PARAMETER_SPECS))
        where = f"node {self.get_name()} parameters"
        cfg = DiagnosisConfig.from_params(algo, where)
        self._cfg = cfg
        self._diag: Diagnoser = make_diagnoser(cfg, load_model_config(shell["model_config"]
                                                                      or None))
        self._ref: SampledProfile | None = None
        if shell["scenario"]:
            scenario = load_scenario(shell["scenario"], overrides)
            self._ref = SampledProfile(scenario.setpoint, scenario.dt_s)
        self._every: bool = bool(shell["publish_every_sample"])
        depth = shell["qos_depth"]
        self._pub = self.create_lifecycle_publisher(ValveHealthMsg, names.TOPIC_VALVE_HEALTH,
                                                    qos.publisher_qos(depth))
        self._diag_pub = self.create_lifecycle_publisher(
            DiagnosticArray, names.TOPIC_DIAGNOSTICS, qos.diagnostics_qos())
        self._links = LinkReporter(self, {names.TOPIC_VALVE_HEALTH: self._pub})
        self._sub = self.create_subscription(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                             self._on_measurement,
                                             qos.input_qos(shell["timing_mode"], depth))
        self._next = 0
        self._checkpoint: str = shell["checkpoint_path"]
        self._checkpoint_every: int = shell["checkpoint_interval_samples"]
        self._saved_k = -1
        if self._checkpoint and Path(self._checkpoint).is_file():
            self._resume(self._checkpoint)
        self._last_pub_t: float | None = None
        self._last_sum_t: float | None = None
        self._last_key: tuple[str, int, bool] | None = None
        self.last_health: ValveHealth | None = None
        self.get_logger().info(f"valve diagnosis on {names.TOPIC_MEASUREMENT} -> "
                               f"{names.TOPIC_VALVE_HEALTH}")

    def _resume(self, path: str) -> None:
        try:
            self._diag, last = checkpoint.load(path, self._diag)
        except (checkpoint.CheckpointError, OSError) as exc:
            self.get_logger().error(f"checkpoint {path} unusable, starting fresh: {exc}")
            return
        self._next = last + 1
        self._saved_k = last
        self.get_logger().warning(f"resumed from checkpoint {path} (last sample {last})")

    def _save(self, k: int) -> None:
        try:
            checkpoint.save(self._checkpoint, self._diag, k)
        except OSError as exc:
            self.get_logger().error(f"checkpoint {self._checkpoint} not written: {exc}")
        self._saved_k = k

    def release(self) -> None:
        """Checkpoint the last sample taken (if a checkpoint path is set)."""
        if self._checkpoint and self._next - 1 > self._saved_k:
            self._save(self._next - 1)

    def _on_measurement(self, msg: PlantMeasurement) -> None:
        meas = measurement_from_msg(msg)
        if meas.sample_index < self._next:
            return
        self._next = meas.sample_index + 1
        ref = setpoint_in_force(meas, self._ref.at_sample(meas.sample_index)
                                if self._ref is not None else math.nan)
        h = self._diag.step(meas, ref)
        self.last_health = h
        if self._checkpoint and meas.sample_index - self._saved_k >= self._checkpoint_every:
            self._save(meas.sample_index)
        key = (h.fault_class, h.level, h.judged)
        changed = key != self._last_key
        cfg = self._cfg
        if (self._every or changed or self._last_pub_t is None
                or h.t_s - self._last_pub_t >= cfg.publish_period_s - 1e-9):
            self._pub.publish(valve_health_to_msg(h))
            self._last_pub_t = h.t_s
        if ((self._last_key is None or h.level != self._last_key[1])
                or self._last_sum_t is None
                or h.t_s - self._last_sum_t >= cfg.summary_period_s - 1e-9):
            report = wording.summary_report(Level(h.level), h.message, summary_values(h))
            status = diag.to_diagnostic_status(report, wording.DIAG_VALVE_HEALTH, "")
            self._diag_pub.publish(diag.to_diagnostic_array([status],
                                                            stamp_from_seconds(h.t_s)))
            self._last_sum_t = h.t_s
        self._last_key = key


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_diagnosis.node`` and the ``node`` console script)."""
    return run_node(DiagnosisNode, args)


if __name__ == "__main__":
    sys.exit(main())
