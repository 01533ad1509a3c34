"""What the operator reads: one line per verdict, the passing-valve advice, the /diagnostics
summary (a :class:`hrsg_core.health.HealthReport`). The one home of these texts: the
diagnosis node, the controller node and ``hrsg diagnose`` call these functions."""
from __future__ import annotations

import math
from typing import Any

from hrsg_core.health import HealthReport, Level

#: DiagnosticStatus.name of the diagnosis summary on /diagnostics.
DIAG_VALVE_HEALTH = "hrsg_diagnosis: valve health"


def passing_valve_advice(x1_c: float, x1_ref_c: float, leak_kg_s: float) -> str:
    """The plain statement for a passing valve that keeps the outlet cold."""
    return (f"outlet {x1_ref_c - x1_c:.1f} degC below setpoint, spray closed, leak estimated at "
            f"{leak_kg_s:.2f} kg/s: isolate or maintain")


def _hours(h: float) -> str:
    if not math.isfinite(h):
        return "not approaching" if h == math.inf else "(no trend yet)"
    return f"{h:.1f} h" if h < 72 else f"{h / 24.0:.1f} d"


def verdict_message(fault_class: str, judged: bool, *, phi: float, leak_kg_s: float,
                    x1_c: float, x1_ref_c: float, cold_closed: bool,
                    hours_to_threshold: float = math.nan, phi_threshold: float = math.inf,
                    stiction_s_pct: float = math.nan, stiction_j_pct: float = math.nan,
                    x1_vs_x2_c: float = math.nan) -> str:
    """One line for a verdict (class, key estimate, forecast where there is one); a stiction
    estimate beside another valve class is appended to its line. ``x1_vs_x2_c``: where x2 is
    measured, the x1 transmitter's deviation from the x1 that x2 predicts, degC."""
    if not judged:
        return "not judged: not enough valid data (start-up, gap or bad input)"
    if fault_class == "stiction":
        return "valve " + stiction_text(stiction_s_pct, stiction_j_pct)
    if fault_class == "sensor_fault_x1" and math.isfinite(x1_vs_x2_c):
        return (f"outlet temperature transmitter (x1) reads {x1_vs_x2_c:+.1f} degC off the outlet "
                "temperature the attemperator-outlet transmitter (x2) gives: check the x1 "
                "transmitter")
    line = _class_line(fault_class, phi=phi, leak_kg_s=leak_kg_s, x1_c=x1_c, x1_ref_c=x1_ref_c,
                       cold_closed=cold_closed, hours_to_threshold=hours_to_threshold,
                       phi_threshold=phi_threshold)
    if math.isfinite(stiction_s_pct) and fault_class != "healthy":
        line += "; " + stiction_text(stiction_s_pct, stiction_j_pct)
    return line


def stiction_text(s_pct: float, j_pct: float) -> str:
    """``stiction S = 2.0 %, J = 1.0 % of range: ...`` (the maintenance advice)."""
    return (f"stiction S = {s_pct:.2f} %, J = {j_pct:.2f} % of range (stick-slip): check "
            "packing and positioner at the next opportunity")


def _class_line(fault_class: str, *, phi: float, leak_kg_s: float, x1_c: float,
                x1_ref_c: float, cold_closed: bool, hours_to_threshold: float,
                phi_threshold: float) -> str:
    if fault_class == "passing_valve":
        if cold_closed:
            return "passing valve: " + passing_valve_advice(x1_c, x1_ref_c, leak_kg_s)
        return f"passing valve: leak estimated at {leak_kg_s:.2f} kg/s"
    if fault_class == "loss_of_effectiveness":
        if phi >= phi_threshold:
            return (f"valve loss of effectiveness phi = {phi:.2f}: at or past the maintenance "
                    f"threshold {phi_threshold:g}, maintain")
        return (f"valve loss of effectiveness phi = {phi:.2f}; maintenance threshold in "
                f"{_hours(hours_to_threshold)}")
    if fault_class == "stuck":
        return f"valve stuck: spray does not follow the command (about {leak_kg_s:.2f} kg/s)"
    if fault_class == "sensor_fault_x1":
        return "outlet temperature transmitter (x1) frozen or drifting: check the transmitter"
    if fault_class == "model_mismatch":
        return (f"model mismatch, not a valve fault: the plant model reads phi = {phi:.2f}, leak "
                f"{leak_kg_s:.2f} kg/s while the valve position follows the command; identify "
                "the unit (hrsg identify) and diagnose with its plant.yaml (--plant)")
    if fault_class == "unknown":
        return "the valve model does not explain the data (more spray than commanded)"
    return "valve and outlet transmitter healthy"


def summary_report(level: Level, message: str, values: dict[str, Any]) -> HealthReport:
    """The /diagnostics summary (values formatted as strings)."""
    return HealthReport(level=level, message=message,
                        values={k: (f"{v:.6g}" if isinstance(v, float) else str(v))
                                for k, v in values.items()})
