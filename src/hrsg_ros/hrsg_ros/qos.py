"""QoS profiles of the graph, one function per role (the reasoning: docs/graph.md, "QoS").

* data publishers: RELIABLE + TRANSIENT_LOCAL + KEEP_LAST(qos_depth), both modes;
* lockstep inputs: the same; realtime inputs: the same with depth :data:`SENSOR_DEPTH`;
* the plant's valve-command input: RELIABLE (realtime: KEEP_LAST(1), VOLATILE);
* evaluation readers (orchestrator, recorder, evaluator): RELIABLE, full depth, both modes;
* /clock: RELIABLE, VOLATILE, KEEP_LAST(1); /diagnostics: RELIABLE, TRANSIENT_LOCAL,
  KEEP_LAST(10).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hrsg_core.names import LOCKSTEP

#: Depth of the realtime inputs (that of rclpy.qos.qos_profile_sensor_data).
SENSOR_DEPTH = 5


def publisher_qos(depth: int) -> QoSProfile:
    """Data publishers, both modes: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(depth)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def input_qos(mode: str, depth: int) -> QoSProfile:
    """Inputs of the control nodes: lockstep as :func:`publisher_qos`; realtime the same with
    depth :data:`SENSOR_DEPTH`."""
    return publisher_qos(depth if mode == LOCKSTEP else SENSOR_DEPTH)


def command_input_qos(mode: str, depth: int) -> QoSProfile:
    """The plant's valve-command input: always RELIABLE; realtime keeps only the newest."""
    if mode == LOCKSTEP:
        return publisher_qos(depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def evaluation_qos(depth: int) -> QoSProfile:
    """Evaluation readers (orchestrator trace, recorder, replay evaluator): every sample."""
    return publisher_qos(depth)


def clock_qos() -> QoSProfile:
    """/clock publisher: RELIABLE, VOLATILE, KEEP_LAST(1)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """/diagnostics: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(10)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
