"""HealthReport -> diagnostic_msgs (the only module of the health code that imports ROS messages).

Node shells publish ``to_diagnostic_array([to_diagnostic_status(report, name, hardware_id)],
stamp)`` on ``/diagnostics`` at their declared diagnostics rate.
"""
from __future__ import annotations

from typing import Any, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hrsg_plant_sim.health import HealthReport, Level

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
