"""The advisory health level the gateway writes to the DCS (tag ``advisory.health``, Int32).

No ROS, no OPC UA: the gateway node calls :func:`advisory_health` once per sample.
"""
from __future__ import annotations

from hrsg_core.health import Level


def advisory_health(recent_error: bool, invalid_inputs: bool, valve_level: int | None) -> int:
    """0 OK, 1 WARN, 2 ERROR: the worst of

    * ERROR when another node reported ERROR on /diagnostics within the last two samples,
    * WARN when a measurement tag of this sample is invalid (bad, stale, NaN, out of range),
    * the level of the newest hrsg_msgs/ValveHealth (``valve_level``; None: none received),
      capped at ERROR.
    """
    level = Level.ERROR if recent_error else (Level.WARN if invalid_inputs else Level.OK)
    if valve_level is not None:
        level = max(level, Level(min(max(int(valve_level), Level.OK), Level.ERROR)))
    return int(level)
