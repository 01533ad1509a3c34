"""Heating authority: does a passing valve leave the one-sided controller unable to heat?

The spray controller can only cool: with the command at the closed end of the valve range, a
passing valve keeps spraying its leak and the outlet stays below the setpoint. :func:`assess`
says so as a :class:`~hrsg_core.health.HealthReport` (advice only: the command is not
changed): WARN with the diagnosis's wording (:func:`hrsg_diagnosis.wording.passing_valve_advice`)
when all of

* the latest valve health is judged and of class ``passing_valve``,
* the controller's command is at the closed end (``u_kg_s <= u_min_kg_s`` within float rounding),
* the measured outlet is more than ``margin_c`` below the setpoint,

and OK otherwise (with why). :func:`x1_diagnosed_faulty` is the one rule by which a diagnosed
outlet-transmitter fault makes the measurement unusable for the controller (the node's
``sensor_fault_action``, the harness's ``sensor_fault_action``). No ROS: the controller node
feeds it /hrsg/valve_health and its own samples.
"""
from __future__ import annotations

from hrsg_core import names
from hrsg_core.health import HealthReport, Level
from hrsg_core.signals import ValveHealth
from hrsg_diagnosis.isolation import PASSING_VALVE, SENSOR_FAULT_X1
from hrsg_diagnosis.wording import passing_valve_advice

#: DiagnosticStatus.name of the controller's heating-authority status on /diagnostics.
DIAG_HEATING_AUTHORITY = f"{names.NODE_CONTROLLER}: heating authority"
#: Float rounding allowed when comparing the command with the closed end, kg/s.
_CLOSED_TOL_KG_S = 1e-9


def lost_authority(valve: ValveHealth | None, x1_c: float, x1_ref_c: float, u_kg_s: float,
                   u_min_kg_s: float, margin_c: float) -> bool:
    """True when the three conditions of the module docstring hold (NaN inputs: False)."""
    if valve is None or not valve.judged or valve.fault_class != PASSING_VALVE:
        return False
    closed = u_kg_s <= u_min_kg_s + _CLOSED_TOL_KG_S
    return bool(closed and x1_c < x1_ref_c - margin_c)


def x1_diagnosed_faulty(h: ValveHealth) -> bool:
    """True when the diagnosis ``h`` judged the outlet transmitter faulty at ERROR: the
    controller's safety layer then treats the measurement as unusable (``SafeController.step``)."""
    return bool(h.judged and h.fault_class == SENSOR_FAULT_X1 and h.level >= Level.ERROR)


def assess(valve: ValveHealth | None, x1_c: float, x1_ref_c: float, u_kg_s: float,
           u_min_kg_s: float, margin_c: float, sample_index: int = -1) -> HealthReport:
    """The heating-authority report of one controller sample (module docstring).

    ``x1_c``, ``x1_ref_c`` in degC (measured outlet, setpoint); ``u_kg_s`` the command sent,
    ``u_min_kg_s`` the closed end of the valve range, kg/s; ``margin_c`` >= 0, degC.
    """
    values = {"sample_index": str(sample_index), "x1_c": f"{x1_c:.3f}",
              "x1_ref_c": f"{x1_ref_c:.3f}", "u_kg_s": f"{u_kg_s:.6g}",
              "valve_class": "none" if valve is None else valve.fault_class,
              "valve_judged": "none" if valve is None else str(valve.judged).lower(),
              "valve_level": "none" if valve is None else str(int(valve.level)),
              "valve_sample_index": "none" if valve is None else str(valve.sample_index)}
    if valve is not None:
        values["leak_kg_s"] = f"{valve.leak_hat_kg_s:.6g}"
    if lost_authority(valve, x1_c, x1_ref_c, u_kg_s, u_min_kg_s, margin_c):
        assert valve is not None
        return HealthReport(Level.WARN, "passing valve, cannot heat: "
                            + passing_valve_advice(x1_c, x1_ref_c, valve.leak_hat_kg_s), values)
    if valve is None:
        why = "no valve health received yet"
    elif not valve.judged:
        why = "valve health not judged yet"
    elif valve.fault_class != PASSING_VALVE:
        why = f"valve {valve.fault_class}: no passing valve"
    else:
        why = "passing valve, but the loop keeps the setpoint or the spray is open"
    return HealthReport(Level.OK, why, values)


class AuthorityMonitor:
    """The newest valve health and the report of the newest controller sample.

    :meth:`on_valve_health` keeps the newest valve health (by sample index);
    :meth:`on_sample` assesses one controller sample and returns the report when its level
    differs from the previous sample's (None otherwise); :attr:`last_report` is what a periodic
    status repeats (None before the first sample).
    """

    def __init__(self, margin_c: float, u_min_kg_s: float) -> None:
        if not margin_c >= 0.0:
            raise ValueError(f"heating-authority margin must be >= 0 degC, got {margin_c}")
        self.margin_c = float(margin_c)
        self.u_min_kg_s = float(u_min_kg_s)
        self.valve: ValveHealth | None = None
        self.last_report: HealthReport | None = None

    def on_valve_health(self, h: ValveHealth) -> None:
        """Keep ``h`` unless an already kept one is of a later sample."""
        if self.valve is None or h.sample_index >= self.valve.sample_index:
            self.valve = h

    def on_sample(self, sample_index: int, x1_c: float, x1_ref_c: float,
                  u_kg_s: float) -> HealthReport | None:
        """Assess the sample; the report if its level changed, else None."""
        report = assess(self.valve, x1_c, x1_ref_c, u_kg_s, self.u_min_kg_s, self.margin_c,
                        sample_index)
        changed = self.last_report is None or report.level != self.last_report.level
        self.last_report = report
        return report if changed else None
