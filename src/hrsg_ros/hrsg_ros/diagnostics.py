"""HealthReport -> diagnostic_msgs (the only module of the health code that imports ROS messages).

Node shells publish ``to_diagnostic_array([to_diagnostic_status(report, name, hardware_id)],
stamp)`` on ``/diagnostics`` at their declared diagnostics rate.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hrsg_core import names
from hrsg_core.health import HealthReport, HealthThresholds, Level, build_health_report

_LEVEL_BYTES = {Level.OK: DiagnosticStatus.OK, Level.WARN: DiagnosticStatus.WARN,
                Level.ERROR: DiagnosticStatus.ERROR}


def to_diagnostic_status(report: HealthReport, name: str, hardware_id: str) -> DiagnosticStatus:
    """One ``DiagnosticStatus``: level, name (e.g. ``hrsg_controller: safety``), message,
    hardware_id (e.g. the plant/unit id) and the report's values as KeyValue pairs."""
    status = DiagnosticStatus()
    level = _LEVEL_BYTES[Level(report.level)]
    status.level = level if isinstance(level, bytes) else bytes([int(level)])
    status.name = str(name)
    status.message = str(report.message)
    status.hardware_id = str(hardware_id)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in report.values.items()]
    return status


def to_diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp: Any = None) -> DiagnosticArray:
    """A ``DiagnosticArray`` of ``statuses``; ``stamp`` is a builtin_interfaces/Time (e.g.
    ``node.get_clock().now().to_msg()``), left zero if None."""
    array = DiagnosticArray()
    if stamp is not None:
        array.header.stamp = stamp
    array.status = list(statuses)
    return array


#: Environment variable the orchestrator may set when it respawns a node (default 0).
RESPAWN_ENV = "HRSG_RESPAWN_COUNT"

#: Suffix of every node's safety-health status on /diagnostics (``hrsg_pinn: health``).
DIAG_HEALTH_SUFFIX = ": health"


def respawn_count_from_env(environ: Any = None) -> int:
    """``$HRSG_RESPAWN_COUNT`` as a non-negative int (0 when unset or malformed)."""
    env = os.environ if environ is None else environ
    try:
        return max(0, int(str(env.get(RESPAWN_ENV, "0")).strip() or "0"))
    except ValueError:
        return 0


class HealthReporter:
    """Publishes a node's safety health (``<node>: health``) on /diagnostics every ``period_s``.

    ``collect(now_s, running_s, previous)`` returns the :class:`~hrsg_core.health.HealthInputs`
    (``previous``: what ``snapshot()`` returned at the previous report, for the "since the last
    report" deltas). The timer runs on ``clock`` (default: the node clock, i.e. sim time for the
    nodes on ``use_sim_time``: in lockstep it follows /clock). ``running_s`` is steady time since
    the first report, i.e. since the node's clock began running (the first /clock on sim time):
    the startup grace for a node's first input counts from when the graph feeds it, not from
    its process start. Reading the counters changes no state, so the numbers of a run are
    unaffected.
    """

    def __init__(self, node: Any, period_s: float, collect: Callable[[float, float, Any], Any],
                 snapshot: Callable[[], Any], publisher: Any = None, clock: Any = None,
                 hardware_id: str = "", thresholds: Any = None) -> None:
        from rclpy.clock import Clock, ClockType  # lazy: rclpy

        from hrsg_ros.qos import diagnostics_qos  # lazy: rclpy

        self._node = node
        self._collect = collect
        self._snapshot = snapshot
        self._clock = clock if clock is not None else node.get_clock()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._t0_ns: int | None = None   # steady time of the first report
        self._previous: Any = None
        self._name = node.get_name() + DIAG_HEALTH_SUFFIX
        self._hardware_id = hardware_id
        self._thresholds = thresholds if thresholds is not None else HealthThresholds()
        self._pub = publisher if publisher is not None else node.create_publisher(
            DiagnosticArray, names.TOPIC_DIAGNOSTICS, diagnostics_qos())
        self.last_report: HealthReport | None = None
        self._timer = node.create_timer(float(period_s), self.publish, clock=self._clock)

    def publish(self) -> HealthReport:
        """Build and publish one report now (also called by the timer)."""
        now = self._clock.now()
        steady_ns = self._steady.now().nanoseconds
        if self._t0_ns is None:
            self._t0_ns = steady_ns
        running_s = (steady_ns - self._t0_ns) * 1e-9
        inputs = self._collect(now.nanoseconds * 1e-9, running_s, self._previous)
        self._previous = self._snapshot()
        report = build_health_report(inputs, self._thresholds)
        self.last_report = report
        self._pub.publish(to_diagnostic_array(
            [to_diagnostic_status(report, self._name, self._hardware_id)], now.to_msg()))
        return report
