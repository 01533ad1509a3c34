"""What the gateway writes to the DCS's advisory tags beyond the plain values: the health level
(tag ``advisory.health``, Int32) and the valve diagnosis's class as an Int32 code (optional tag
``advisory.valve_class``).

No ROS, no OPC UA: the gateway node calls these once per sample.
"""
from __future__ import annotations

from hrsg_core.health import Level
from hrsg_core.signals import ValveHealth
from hrsg_diagnosis import isolation

#: Int32 code of each valve diagnosis class on ``advisory.valve_class`` (a DCS shows integer
#: states; fixed here, so a DCS display configured once stays right). See
#: :data:`NO_VALVE_CLASS` for "no verdict".
VALVE_CLASS_CODES: dict[str, int] = {
    isolation.HEALTHY: 0, isolation.LOSS_OF_EFFECTIVENESS: 1, isolation.PASSING_VALVE: 2,
    isolation.STUCK: 3, isolation.SENSOR_FAULT_X1: 4, isolation.UNKNOWN: 5,
    isolation.MODEL_MISMATCH: 6, isolation.STICTION: 7,
}
#: ``advisory.valve_class`` while there is no verdict: no ValveHealth yet, or not judged
#: (start-up, a gap, bad input).
NO_VALVE_CLASS = -1


def valve_class_code(h: ValveHealth | None) -> int:
    """The Int32 code of a valve diagnosis's ``fault_class`` (:data:`VALVE_CLASS_CODES`);
    :data:`NO_VALVE_CLASS` when none arrived (None) or it is not judged. An unknown class name
    raises ValueError (a class added to the diagnosis needs a code here)."""
    if h is None or not h.judged:
        return NO_VALVE_CLASS
    try:
        return VALVE_CLASS_CODES[h.fault_class]
    except KeyError:
        raise ValueError(f"valve class {h.fault_class!r} has no advisory code (known: "
                         f"{sorted(VALVE_CLASS_CODES)})") from None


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
