"""hrsg_core.signals dataclasses <-> hrsg_msgs messages, field for field: one pair per message.

``x_to_msg`` builds the rclpy message; ``x_from_msg`` reads any object with the message's
attributes: an rclpy message, or a decoded bag message seen through :func:`message_view`.
Every numeric field is float64 on both sides, so ``x -> x_to_msg -> x_from_msg`` returns an equal
dataclass (NaN stays NaN). Header stamps carry the sample time (nanoseconds, rounded); messages
without a ``t_s`` field take it as an argument of ``*_to_msg``, and :func:`truth_from_msg` and
:func:`valve_health_from_msg` take it from the stamp unless the caller passes the exact ``t_s``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar, cast

from builtin_interfaces.msg import Time

from hrsg_core.signals import (
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
    ValveHealth,
)
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement, PlantTruth
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg

_NS_PER_S = 1_000_000_000


def stamp_from_seconds(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of a sample time in seconds (rounded to the nanosecond).

    Raises ``ValueError`` for negative or non-finite times (sample times start at 0).
    """
    if not (t_s >= 0.0) or t_s == float("inf"):
        raise ValueError(f"sample time must be finite and >= 0, got {t_s!r}")
    sec, nanosec = divmod(int(round(t_s * _NS_PER_S)), _NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def seconds_from_stamp(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time`` (exact for whole-second stamps)."""
    return stamp.sec + stamp.nanosec / _NS_PER_S


def stamp_nanoseconds(stamp: Time) -> int:
    """Integer nanoseconds of a stamp (for exact comparisons)."""
    return stamp.sec * _NS_PER_S + stamp.nanosec


class _FieldView:
    """Read-only attribute access to a message's plain fields (nested mappings as views)."""

    __slots__ = ("_fields",)

    def __init__(self, fields: Mapping[str, Any]) -> None:
        self._fields = fields

    def __getattr__(self, name: str) -> Any:
        try:
            value = self._fields[name]
        except KeyError:
            raise AttributeError(f"message has no field {name!r}") from None
        return _FieldView(value) if isinstance(value, Mapping) else value


def message_view(fields: Mapping[str, Any]) -> Any:
    """A decoded message's plain fields (``hrsg_bags.reader.BagMessage.fields``) as an object the
    ``*_from_msg`` functions accept (``view.header.stamp.sec``). Raises ``AttributeError`` on a
    field the mapping lacks."""
    return _FieldView(fields)


# Per message: (field, type) of every field the message shares by name with its dataclass
# (``header`` and ``sample_index`` are written by :func:`_new`); the ONE field mapping.
_Fields = tuple[tuple[str, Callable[[Any], Any]], ...]
_MEASUREMENT: _Fields = (("t_s", float), ("dt_s", float), ("x1_c", float), ("u_cmd_kg_s", float),
                         ("valve_pos_kg_s", float), ("valve_pos_valid", bool), ("source", int),
                         ("setpoint_c", float), ("x2_c", float))
#: Fields a message gained after its first schema (hrsg_bags.schemas.SCHEMA_VERSIONS), with the
#: value a message of an older schema (a recorded bag) is read as: the dataclass default.
_ADDED: dict[str, float] = {"setpoint_c": math.nan, "x2_c": math.nan, "stiction_s_pct": math.nan,
                            "stiction_s_std_pct": math.nan, "stiction_j_pct": math.nan,
                            "stiction_confidence": 0.0}
#: PlantMeasurement's disturbance fields, in the order of ``Disturbances.as_tuple()`` (d1..d7).
_DISTURBANCES: tuple[str, ...] = ("d1_kg_s", "d2_kg_s", "d3_k_kg_s", "d4_c", "d5_c", "d6_c_s",
                                  "d7_kg_s")
_TRUTH: _Fields = (("x1_c", float), ("x2_c", float), ("phi", float), ("leak_frac", float),
                   ("u_eff_kg_s", float), ("x1_ref_c", float))
_STATE: _Fields = (("x1_hat_c", float), ("x2_hat_c", float), ("e1_c", float),
                   ("phi_hat_used", float), ("valid", bool))
_FAULT: _Fields = (("phi_hat", float), ("confidence", float), ("learning_active", bool),
                   ("loss", float), ("excitation_kg_s", float), ("status", int))
_COMMAND: _Fields = (("u_kg_s", float), ("v_unclamped_kg_s", float), ("phi_hat_used", float),
                     ("mode", str), ("saturated", bool), ("shadow", bool))
_HEALTH: _Fields = (("fault_class", str), ("class_confidence", float), ("level", int),
                    ("judged", bool), ("phi_hat", float), ("phi_std", float),
                    ("phi_confidence", float), ("leak_hat_kg_s", float), ("leak_std_kg_s", float),
                    ("leak_confidence", float), ("observer_leak_kg_s", float),
                    ("x1_residual_c", float), ("degradation_rate_per_h", float),
                    ("degradation_rate_std_per_h", float), ("time_to_threshold_h", float),
                    ("time_to_threshold_low_h", float), ("time_to_threshold_high_h", float),
                    ("message", str), ("stiction_s_pct", float), ("stiction_s_std_pct", float),
                    ("stiction_j_pct", float), ("stiction_confidence", float))

M = TypeVar("M")


def _new(cls: Callable[[], M], t_s: float, obj: Any, fields: _Fields) -> M:
    msg: Any = cls()
    msg.header.stamp = stamp_from_seconds(t_s)
    msg.sample_index = int(obj.sample_index)
    for name, kind in fields:
        setattr(msg, name, kind(getattr(obj, name)))
    return cast(M, msg)


def _read(msg: Any, fields: _Fields) -> dict[str, Any]:
    out = {"sample_index": int(msg.sample_index)}
    out.update({name: kind(getattr(msg, name) if name not in _ADDED
                           else getattr(msg, name, _ADDED[name])) for name, kind in fields})
    return out


def measurement_to_msg(m: Measurement) -> PlantMeasurement:
    """``Measurement`` -> ``PlantMeasurement``; stamp = ``m.t_s``."""
    msg = _new(PlantMeasurement, m.t_s, m, _MEASUREMENT)
    for name, value in zip(_DISTURBANCES, m.d.as_tuple()):
        setattr(msg, name, float(value))
    return msg


def measurement_from_msg(msg: PlantMeasurement) -> Measurement:
    """``PlantMeasurement`` -> ``Measurement`` (``t_s`` from the field, not the stamp); a
    message of an older schema reads its missing ``setpoint_c`` (schema 1) and ``x2_c``
    (schemas 1-2) as NaN."""
    d = Disturbances(*(float(getattr(msg, name)) for name in _DISTURBANCES))
    return Measurement(d=d, **_read(msg, _MEASUREMENT))


def truth_to_msg(tr: Truth) -> PlantTruth:
    """``Truth`` -> ``PlantTruth``; stamp = ``tr.t_s``."""
    return _new(PlantTruth, tr.t_s, tr, _TRUTH)


def truth_from_msg(msg: PlantTruth, t_s: float | None = None) -> Truth:
    """``PlantTruth`` -> ``Truth``; ``t_s`` from the stamp unless given (the message has none)."""
    t = seconds_from_stamp(msg.header.stamp) if t_s is None else float(t_s)
    return Truth(t_s=t, **_read(msg, _TRUTH))


def state_to_msg(e: StateEstimate, t_s: float) -> StateEstimateMsg:
    """``StateEstimate`` -> message; stamp = ``t_s``, the time of the sample it estimates."""
    return _new(StateEstimateMsg, t_s, e, _STATE)


def state_from_msg(msg: StateEstimateMsg) -> StateEstimate:
    """``hrsg_msgs/StateEstimate`` -> ``StateEstimate``."""
    return StateEstimate(**_read(msg, _STATE))


def fault_to_msg(f: FaultEstimate, t_s: float) -> FaultEstimateMsg:
    """``FaultEstimate`` -> message; stamp = ``t_s``."""
    return _new(FaultEstimateMsg, t_s, f, _FAULT)


def fault_from_msg(msg: FaultEstimateMsg) -> FaultEstimate:
    """``hrsg_msgs/FaultEstimate`` -> ``FaultEstimate``."""
    return FaultEstimate(**_read(msg, _FAULT))


def command_to_msg(c: ValveCommand, t_s: float) -> ValveCommandMsg:
    """``ValveCommand`` -> message; stamp = ``t_s`` (the sample the command answers)."""
    return _new(ValveCommandMsg, t_s, c, _COMMAND)


def command_from_msg(msg: ValveCommandMsg) -> ValveCommand:
    """``hrsg_msgs/ValveCommand`` -> ``ValveCommand``."""
    return ValveCommand(**_read(msg, _COMMAND))


def valve_health_to_msg(h: ValveHealth) -> ValveHealthMsg:
    """``ValveHealth`` -> ``hrsg_msgs/ValveHealth``; stamp = ``h.t_s``."""
    return _new(ValveHealthMsg, h.t_s, h, _HEALTH)


def valve_health_from_msg(msg: ValveHealthMsg, t_s: float | None = None) -> ValveHealth:
    """``hrsg_msgs/ValveHealth`` -> ``ValveHealth``; ``t_s`` from the stamp unless given (the
    message has none)."""
    t = seconds_from_stamp(msg.header.stamp) if t_s is None else float(t_s)
    return ValveHealth(t_s=t, **_read(msg, _HEALTH))
