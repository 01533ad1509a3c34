"""Health reports from counters, and their diagnostic_msgs form."""
from __future__ import annotations

import math

import pytest

from hrsg_core.health import (
    HealthInputs,
    HealthThresholds,
    Level,
    build_health_report,
    counter_delta,
    counters_snapshot,
    health_inputs,
)
from hrsg_core.signals import Disturbances, Measurement
from hrsg_core.validation import MeasurementValidator, load_validation_config

NOMINAL = Disturbances(10.0, 60.0, 0.0, 505.0, 170.0, 0.0, 62.0)


def meas(k: int, x1: float) -> Measurement:
    return Measurement(k, float(k), 1.0, x1, NOMINAL, 2.0)


def test_levels() -> None:
    ok = build_health_report(HealthInputs(input_age_s=0.5, stale_after_s=5.0, running_s=10))
    assert ok.level is Level.OK and ok.message == "ok"
    stale = build_health_report(HealthInputs(input_age_s=6.0, stale_after_s=5.0))
    assert stale.level is Level.ERROR and "stale" in stale.message
    never = build_health_report(HealthInputs(running_s=30.0, startup_grace_s=10.0))
    assert never.level is Level.ERROR and "no input" in never.message
    young = build_health_report(HealthInputs(running_s=3.0, startup_grace_s=10.0))
    assert young.level is Level.OK
    warn = build_health_report(HealthInputs(input_age_s=0.0, stale_after_s=5.0,
                                            rejected_since_last=2, fallback_engaged=True,
                                            degraded_reason="estimate-invalid"))
    assert warn.level is Level.WARN
    assert "2 input sample(s) rejected" in warn.message and "estimate-invalid" in warn.message
    assert warn.values["fallback_engaged"] == "true"
    th = HealthThresholds(max_consecutive_restores=3, max_respawns=2)
    one = HealthInputs(input_age_s=0, stale_after_s=1, restores_since_last=1, restores=1,
                       consecutive_restores=1)
    assert build_health_report(one, th).level is Level.WARN
    assert build_health_report(HealthInputs(input_age_s=0, stale_after_s=1,
                                            consecutive_restores=3), th).level is Level.ERROR
    assert build_health_report(HealthInputs(input_age_s=0, stale_after_s=1, respawn_count=1),
                               th).level is Level.WARN
    assert build_health_report(HealthInputs(input_age_s=0, stale_after_s=1, respawn_count=2),
                               th).level is Level.ERROR
    idle = HealthThresholds(learning_idle_warn_s=100.0)
    assert build_health_report(HealthInputs(input_age_s=0, stale_after_s=1, learning_active=False,
                                            learning_idle_s=200.0), idle).level is Level.WARN


def test_counter_delta() -> None:
    assert counter_delta({"a": 3}, {"a": 5, "b": 1}) == {"a": 2, "b": 1}
    assert counter_delta({"a": 9}, {"a": 2}) == {"a": 2}   # counters were reset
    assert counter_delta(None, {"a": 2}) == {"a": 2}


def test_health_inputs_from_a_validator() -> None:
    v = MeasurementValidator(load_validation_config("hrsg_observer", u_max_kg_s=8.0))
    v.check(meas(0, 540.0), 0.0)
    v.check(meas(1, math.nan), 1.0)
    snap = counters_snapshot(validator=v)
    first = health_inputs(now_s=1.5, running_s=2.0, validator=v)
    assert first.rejected_by_reason["non-finite"] == 1 and first.rejected_since_last == 1
    assert first.input_age_s == pytest.approx(1.5) and first.stale_after_s == 5.0
    r = build_health_report(first)
    assert r.level is Level.WARN and r.values["rejected.non-finite"] == "1"
    v.check(meas(2, 540.1), 2.0)
    second = health_inputs(now_s=2.0, running_s=3.0, validator=v, previous_counters=snap)
    assert second.rejected_since_last == 0
    assert build_health_report(second).level is Level.OK
    late = health_inputs(now_s=20.0, running_s=21.0, validator=v, previous_counters=snap)
    assert build_health_report(late).level is Level.ERROR


def test_to_diagnostic_status() -> None:
    pytest.importorskip("diagnostic_msgs")
    from diagnostic_msgs.msg import DiagnosticStatus

    from hrsg_ros.diagnostics import to_diagnostic_array, to_diagnostic_status

    report = build_health_report(HealthInputs(input_age_s=9.0, stale_after_s=5.0))
    status = to_diagnostic_status(report, "hrsg_controller: safety", "hrsg-unit-1")
    assert status.level == DiagnosticStatus.ERROR
    assert status.name == "hrsg_controller: safety" and status.hardware_id == "hrsg-unit-1"
    values = {kv.key: kv.value for kv in status.values}
    assert values["input_age_s"] == "9.000" and values["stale_after_s"] == "5.000"
    array = to_diagnostic_array([status])
    assert len(array.status) == 1
