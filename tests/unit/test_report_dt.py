"""The report's per-sample-period tables after faults and their target checks."""
from __future__ import annotations

import pytest

from hrsg_bringup.report_dt import (
    MAX_DURATION_S,
    PeriodJob,
    compute_periods,
    period_scenarios,
    period_targets,
    run_period_job,
    sample_period_section,
)
from hrsg_core.config import ConfigError


def _row(iae: float) -> dict:
    return {"iae_c_s": iae, "max_abs_err_c": 1.0, "valve_travel_kg_s": 30.0,
            "valve_reversals_per_h": 100.0, "phi_rmse": 0.01, "phi_converge_s": 40.0}


# abrupt: smc/oracle 2.0 at 1 s (met) but 3.0 at 5 s (not met); smc/pi-ff 0.5 and 0.6 (met)
ROWS = {("abr", "smc", 1.0): _row(100.0), ("abr", "smc-oracle", 1.0): _row(50.0),
        ("abr", "pi-ff", 1.0): _row(200.0), ("abr", "pi-ff-ftc", 1.0): _row(90.0),
        ("abr", "smc", 5.0): _row(120.0), ("abr", "smc-oracle", 5.0): _row(40.0),
        ("abr", "pi-ff", 5.0): _row(200.0),
        ("slow", "smc", 1.0): _row(90.0), ("slow", "pi-ff", 1.0): _row(100.0),
        ("slow", "smc-oracle", 1.0): _row(80.0)}
KINDS = {"abr": "abrupt", "slow": "slow"}


def _check(checks, start: str, scenario: str):
    hits = [c for c in checks if c[0].startswith(start) and c[1] == scenario]
    assert len(hits) == 1, (start, scenario, checks)
    return hits[0]


def test_targets_hold_only_when_met_at_every_period() -> None:
    checks = period_targets(ROWS, KINDS)
    orc = _check(checks, "smc IAE <= 2.5 x smc-oracle", "abr")
    assert orc[3] == "**not met**" and "1 s: x2.00" in orc[2] and "5 s: x3.00" in orc[2]
    assert _check(checks, "smc IAE <= 0.8 x pi-ff", "abr")[3] == "met"
    assert _check(checks, "smc IAE <= 0.8 x pi-ff", "slow")[2] == "1 s: x0.90"
    assert _check(checks, "smc IAE <= 0.8 x pi-ff", "slow")[3] == "**not met**"
    assert not [c for c in checks if c[1] == "slow" and "oracle" in c[0]]


def test_section_has_a_table_per_scenario_with_every_period_and_ratio() -> None:
    md = sample_period_section({"rows": ROWS, "failed": [
        {"scenario": "abr", "controller": "pi-ff-ftc", "dt_s": 5.0, "type": "X",
         "message": "boom"}]}, KINDS)
    assert "### `abr` (abrupt fault)" in md and "### `slow` (slow fault)" in md
    assert "| 5 | smc-oracle | 40 |" in md and "| x3.00 |" in md
    assert "Run failed: abr pi-ff-ftc dt 5 s: X: boom" in md
    assert sample_period_section(None, KINDS) == ""
    assert sample_period_section({"rows": {}, "failed": []}, KINDS) == ""


def test_period_scenarios_are_the_faulty_ones_of_bounded_length() -> None:
    kinds = {"a": "abrupt", "h": "none", "long": "slow", "leak": "leak"}
    dur = {"a": 1800.0, "h": 1800.0, "long": MAX_DURATION_S + 1.0, "leak": 2400.0}
    assert period_scenarios(kinds, dur) == ["a", "leak"]


def test_a_period_job_runs_the_scenario_at_that_period() -> None:
    r = run_period_job(PeriodJob("short_test", "smc", 2.0))
    assert r["error"] is None and r["row"]["iae_c_s"] > 0.0
    assert r["row"]["phi_rmse"] < 0.05
    bad = run_period_job(PeriodJob("short_test", "smc", 20.0))
    assert bad["row"] is None and bad["error"]["type"] == "ConfigError"


def test_periods_outside_the_range_are_refused_before_running() -> None:
    with pytest.raises(ConfigError, match="dt_s"):
        compute_periods(["short_test"], 1, periods_s=(1.0, 30.0))
