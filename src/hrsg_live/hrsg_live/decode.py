"""CDR bytes of the graph's topics -> the derived channels' updates (:mod:`hrsg_live.derive`).

Decodes with rclpy's ``deserialize_message`` into the generated message classes and converts
with :mod:`hrsg_ros.convert` (each message's one field mapping); no rclpy context is needed.
Used by the live node and by ``hrsg view``.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hrsg_core import names
from hrsg_live.derive import LiveDeriver, Status, Update

Decoder = Callable[[bytes], list[Update]]


def _statuses(msg: Any) -> list[Status]:
    return [Status(s.name, s.level[0] if isinstance(s.level, bytes) else int(s.level),
                   s.message, {kv.key: kv.value for kv in s.values})
            for s in msg.status]


def make_decoders(deriver: LiveDeriver) -> dict[str, Decoder]:
    """topic -> bytes-to-updates for measurement, truth, command, shadow recommendation, valve
    health and /diagnostics (the topics the derived channels read)."""
    from diagnostic_msgs.msg import DiagnosticArray  # lazy: rclpy
    from rclpy.serialization import deserialize_message  # lazy: rclpy

    from hrsg_msgs.msg import PlantMeasurement, PlantTruth, ValveCommand, ValveHealth  # lazy: rclpy
    from hrsg_ros import convert  # lazy: rclpy

    d = deriver

    def decode(cls: Any, conv: Callable[[Any], Any],
               feed: Callable[[Any], list[Update]]) -> Decoder:
        return lambda data: feed(conv(deserialize_message(data, cls)))

    return {
        names.TOPIC_MEASUREMENT: decode(PlantMeasurement, convert.measurement_from_msg,
                                        d.on_measurement),
        names.TOPIC_TRUTH: decode(PlantTruth, convert.truth_from_msg, d.on_truth),
        names.TOPIC_COMMAND: decode(ValveCommand, convert.command_from_msg, d.on_command),
        names.TOPIC_RECOMMENDATION: decode(ValveCommand, convert.command_from_msg, d.on_command),
        names.TOPIC_VALVE_HEALTH: decode(ValveHealth, convert.valve_health_from_msg,
                                         d.on_valve_health),
        names.TOPIC_DIAGNOSTICS: decode(DiagnosticArray, _statuses, d.on_statuses),
    }
