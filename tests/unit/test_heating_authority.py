"""The controller's heating-authority check (hrsg_controller.authority): a passing valve with the
spray closed and the outlet cold is a WARN with the diagnosis's wording; anything else is OK."""
from __future__ import annotations

import math

import pytest

from hrsg_controller.authority import (
    DIAG_HEATING_AUTHORITY,
    AuthorityMonitor,
    assess,
    lost_authority,
)
from hrsg_core.health import Level
from hrsg_core.signals import ValveHealth
from hrsg_diagnosis.wording import passing_valve_advice


def _health(fault_class: str, leak_kg_s: float, judged: bool, level: int,
            sample_index: int = -1) -> ValveHealth:
    """A valve diagnosis with what the check reads; the rest NaN/empty."""
    nan = math.nan
    return ValveHealth(sample_index, 0.0, fault_class, 1.0, level, judged, nan, nan, 0.0,
                       leak_kg_s, nan, 0.0, 0.0, nan, nan, nan, nan, nan, nan, "")


PASSING = _health("passing_valve", 1.2, True, 2, 100)


def test_passing_valve_closed_and_cold_is_a_warn_with_the_diagnosis_wording() -> None:
    r = assess(PASSING, 535.0, 540.0, 0.0, 0.0, 1.0, sample_index=120)
    assert r.level == Level.WARN
    assert r.message == "passing valve, cannot heat: " + passing_valve_advice(535.0, 540.0, 1.2)
    assert "5.0 degC below setpoint, spray closed, leak estimated at 1.20 kg/s" in r.message
    assert r.message.endswith("isolate or maintain")
    assert r.values["leak_kg_s"] == "1.2" and r.values["sample_index"] == "120"
    assert r.values["valve_class"] == "passing_valve" and r.values["valve_level"] == "2"
    assert DIAG_HEATING_AUTHORITY == "hrsg_controller: heating authority"


@pytest.mark.parametrize("valve, x1, u, why", [
    (None, 535.0, 0.0, "no valve health received"),
    (_health("passing_valve", 1.2, False, 0), 535.0, 0.0, "not judged"),
    (_health("loss_of_effectiveness", 0.0, True, 1), 535.0, 0.0, "no passing valve"),
    (_health("healthy", 0.0, True, 0), 535.0, 0.0, "no passing valve"),
    (PASSING, 539.5, 0.0, "keeps the setpoint"),     # within the 1 degC margin
    (PASSING, 541.0, 0.0, "keeps the setpoint"),     # too hot: cooling still works
    (PASSING, 535.0, 0.05, "spray is open"),         # the controller still sprays
])
def test_anything_else_is_ok_with_the_reason(valve, x1, u, why) -> None:
    r = assess(valve, x1, 540.0, u, 0.0, 1.0)
    assert r.level == Level.OK and why in r.message
    assert not lost_authority(valve, x1, 540.0, u, 0.0, 1.0)


def test_margin_and_closed_end_are_the_callers() -> None:
    assert lost_authority(PASSING, 537.0, 540.0, 0.0, 0.0, 2.5)
    assert not lost_authority(PASSING, 537.0, 540.0, 0.0, 0.0, 3.5)
    assert lost_authority(PASSING, 535.0, 540.0, 0.5, 0.5, 1.0)      # u_min 0.5 kg/s
    assert not lost_authority(PASSING, 535.0, 540.0, 0.51, 0.5, 1.0)
    assert not lost_authority(PASSING, math.nan, 540.0, 0.0, 0.0, 1.0)


def test_monitor_reports_on_level_change_and_keeps_the_newest_valve_health() -> None:
    mon = AuthorityMonitor(1.0, 0.0)
    first = mon.on_sample(0, 535.0, 540.0, 0.0)
    assert first is not None and first.level == Level.OK          # the first report always
    assert mon.on_sample(1, 535.0, 540.0, 0.0) is None             # same level: nothing new
    mon.on_valve_health(PASSING)
    mon.on_valve_health(_health("healthy", 0.0, True, 0, 99))   # older: ignored
    warn = mon.on_sample(2, 535.0, 540.0, 0.0)
    assert warn is not None and warn.level == Level.WARN
    assert mon.on_sample(3, 534.0, 540.0, 0.0) is None
    assert mon.last_report is not None and "6.0 degC below" in mon.last_report.message
    back = mon.on_sample(4, 540.0, 540.0, 0.0)
    assert back is not None and back.level == Level.OK
    with pytest.raises(ValueError, match="margin"):
        AuthorityMonitor(-1.0, 0.0)


def test_only_a_judged_sensor_fault_at_error_makes_x1_unusable() -> None:
    from hrsg_controller.authority import x1_diagnosed_faulty

    assert x1_diagnosed_faulty(_health("sensor_fault_x1", 0.0, True, 2))
    assert not x1_diagnosed_faulty(_health("sensor_fault_x1", 0.0, False, 2))
    assert not x1_diagnosed_faulty(_health("sensor_fault_x1", 0.0, True, 1))
    assert not x1_diagnosed_faulty(_health("passing_valve", 0.0, True, 2))
