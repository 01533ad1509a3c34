"""hrsg_core.signals dataclasses <-> hrsg_msgs messages, field for field.

The ONE place where the graph converts between what the ROS-free cores exchange
(:mod:`hrsg_core.signals`) and what travels on the topics (``hrsg_msgs``). Every node and
the orchestrator use it, so the lockstep graph feeds the cores exactly the numbers the
in-process harness feeds them: every numeric field is float64 on both sides, so a round trip
``x -> x_to_msg -> x_from_msg`` returns an equal dataclass (NaN stays NaN).

Header stamps carry the SAMPLE time ``t_k = k * dt_s`` (nanoseconds, rounded), i.e. sim time
under ``use_sim_time``: the plant publishes /clock = t_k before sample k, and every message
derived from sample k carries the same stamp as the measurement of sample k. Messages other than
the measurement have no ``t_s`` field, so their ``*_to_msg`` takes the sample time explicitly.
``PlantTruth`` has no ``t_s`` field either: :func:`truth_from_msg` takes it from the stamp unless
the caller passes the measurement's exact ``t_s``.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time

from hrsg_core.signals import (
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
)
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement, PlantTruth
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg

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


# --- PlantMeasurement ----------------------------------------------------------------------

def measurement_to_msg(m: Measurement) -> PlantMeasurement:
    """``Measurement`` -> ``PlantMeasurement``; stamp = ``m.t_s``."""
    msg = PlantMeasurement()
    msg.header.stamp = stamp_from_seconds(m.t_s)
    msg.sample_index = int(m.sample_index)
    msg.t_s = float(m.t_s)
    msg.dt_s = float(m.dt_s)
    msg.x1_c = float(m.x1_c)
    d = m.d
    msg.d1_kg_s = float(d.d1)
    msg.d2_kg_s = float(d.d2)
    msg.d3_k_kg_s = float(d.d3)
    msg.d4_c = float(d.d4)
    msg.d5_c = float(d.d5)
    msg.d6_c_s = float(d.d6)
    msg.d7_kg_s = float(d.d7)
    msg.u_cmd_kg_s = float(m.u_cmd_kg_s)
    msg.valve_pos_kg_s = float(m.valve_pos_kg_s)
    msg.valve_pos_valid = bool(m.valve_pos_valid)
    msg.source = int(m.source)
    return msg


def measurement_from_msg(msg: PlantMeasurement) -> Measurement:
    """``PlantMeasurement`` -> ``Measurement`` (``t_s`` from the field, not the stamp)."""
    return Measurement(
        sample_index=int(msg.sample_index),
        t_s=float(msg.t_s),
        dt_s=float(msg.dt_s),
        x1_c=float(msg.x1_c),
        d=Disturbances(d1=float(msg.d1_kg_s), d2=float(msg.d2_kg_s), d3=float(msg.d3_k_kg_s),
                       d4=float(msg.d4_c), d5=float(msg.d5_c), d6=float(msg.d6_c_s),
                       d7=float(msg.d7_kg_s)),
        u_cmd_kg_s=float(msg.u_cmd_kg_s),
        valve_pos_kg_s=float(msg.valve_pos_kg_s),
        valve_pos_valid=bool(msg.valve_pos_valid),
        source=int(msg.source),
    )


# --- PlantTruth ----------------------------------------------------------------------------

def truth_to_msg(tr: Truth) -> PlantTruth:
    """``Truth`` -> ``PlantTruth``; stamp = ``tr.t_s``."""
    msg = PlantTruth()
    msg.header.stamp = stamp_from_seconds(tr.t_s)
    msg.sample_index = int(tr.sample_index)
    msg.x1_c = float(tr.x1_c)
    msg.x2_c = float(tr.x2_c)
    msg.phi = float(tr.phi)
    msg.leak_frac = float(tr.leak_frac)
    msg.u_eff_kg_s = float(tr.u_eff_kg_s)
    msg.x1_ref_c = float(tr.x1_ref_c)
    return msg


def truth_from_msg(msg: PlantTruth, t_s: float | None = None) -> Truth:
    """``PlantTruth`` -> ``Truth``; ``t_s`` from the stamp unless given (the message has none)."""
    return Truth(
        sample_index=int(msg.sample_index),
        t_s=seconds_from_stamp(msg.header.stamp) if t_s is None else float(t_s),
        x1_c=float(msg.x1_c),
        x2_c=float(msg.x2_c),
        phi=float(msg.phi),
        leak_frac=float(msg.leak_frac),
        u_eff_kg_s=float(msg.u_eff_kg_s),
        x1_ref_c=float(msg.x1_ref_c),
    )


# --- StateEstimate -------------------------------------------------------------------------

def state_to_msg(e: StateEstimate, t_s: float) -> StateEstimateMsg:
    """``StateEstimate`` -> message; stamp = ``t_s``, the time of the sample it estimates."""
    msg = StateEstimateMsg()
    msg.header.stamp = stamp_from_seconds(t_s)
    msg.sample_index = int(e.sample_index)
    msg.x1_hat_c = float(e.x1_hat_c)
    msg.x2_hat_c = float(e.x2_hat_c)
    msg.e1_c = float(e.e1_c)
    msg.phi_hat_used = float(e.phi_hat_used)
    msg.valid = bool(e.valid)
    return msg


def state_from_msg(msg: StateEstimateMsg) -> StateEstimate:
    """``hrsg_msgs/StateEstimate`` -> ``StateEstimate``."""
    return StateEstimate(
        sample_index=int(msg.sample_index),
        x1_hat_c=float(msg.x1_hat_c),
        x2_hat_c=float(msg.x2_hat_c),
        e1_c=float(msg.e1_c),
        phi_hat_used=float(msg.phi_hat_used),
        valid=bool(msg.valid),
    )


# --- FaultEstimate -------------------------------------------------------------------------

def fault_to_msg(f: FaultEstimate, t_s: float) -> FaultEstimateMsg:
    """``FaultEstimate`` -> message; stamp = ``t_s``."""
    msg = FaultEstimateMsg()
    msg.header.stamp = stamp_from_seconds(t_s)
    msg.sample_index = int(f.sample_index)
    msg.phi_hat = float(f.phi_hat)
    msg.confidence = float(f.confidence)
    msg.learning_active = bool(f.learning_active)
    msg.loss = float(f.loss)
    msg.excitation_kg_s = float(f.excitation_kg_s)
    msg.status = int(f.status)
    return msg


def fault_from_msg(msg: FaultEstimateMsg) -> FaultEstimate:
    """``hrsg_msgs/FaultEstimate`` -> ``FaultEstimate``."""
    return FaultEstimate(
        sample_index=int(msg.sample_index),
        phi_hat=float(msg.phi_hat),
        confidence=float(msg.confidence),
        learning_active=bool(msg.learning_active),
        loss=float(msg.loss),
        excitation_kg_s=float(msg.excitation_kg_s),
        status=int(msg.status),
    )


# --- ValveCommand --------------------------------------------------------------------------

def command_to_msg(c: ValveCommand, t_s: float) -> ValveCommandMsg:
    """``ValveCommand`` -> message; stamp = ``t_s`` (the sample the command answers)."""
    msg = ValveCommandMsg()
    msg.header.stamp = stamp_from_seconds(t_s)
    msg.sample_index = int(c.sample_index)
    msg.u_kg_s = float(c.u_kg_s)
    msg.v_unclamped_kg_s = float(c.v_unclamped_kg_s)
    msg.phi_hat_used = float(c.phi_hat_used)
    msg.mode = str(c.mode)
    msg.saturated = bool(c.saturated)
    msg.shadow = bool(c.shadow)
    return msg


def command_from_msg(msg: ValveCommandMsg) -> ValveCommand:
    """``hrsg_msgs/ValveCommand`` -> ``ValveCommand``."""
    return ValveCommand(
        sample_index=int(msg.sample_index),
        u_kg_s=float(msg.u_kg_s),
        v_unclamped_kg_s=float(msg.v_unclamped_kg_s),
        phi_hat_used=float(msg.phi_hat_used),
        mode=str(msg.mode),
        saturated=bool(msg.saturated),
        shadow=bool(msg.shadow),
    )
