"""The report's controller and estimator tables and their target checks."""
from __future__ import annotations

import math

from hrsg_bringup.report_peers import (
    EstimatorJob,
    controller_table,
    estimator_table,
    fault_kind,
    peer_targets,
    render_peers,
    run_estimator_job,
)


def _doc(iae: float, travel: float) -> dict:
    return {"iae_c_s": iae, "valve_travel_kg_s": travel}


def _row(rmse: float, conv: list, p99: float = 300.0) -> dict:
    return {"phi_rmse": rmse, "converge_s": conv, "converge_status": "converged",
            "drift_closed": None, "iae_c_s": 1.0, "p50_us": 100.0, "p99_us": p99}


DOCS = {("abr", "smc", "default"): _doc(100.0, 30.0),
        ("abr", "pi-ff", "default"): _doc(400.0, 40.0),
        ("abr", "smc-oracle", "default"): _doc(30.0, 25.0),
        ("slow", "smc", "default"): _doc(80.0, 60.0),
        ("slow", "pi-ff", "default"): _doc(90.0, 20.0),
        ("slow", "smc-oracle", "default"): _doc(70.0, 60.0)}
ROWS = {("abr", "pinn"): _row(0.006, [39.0]), ("abr", "rls"): _row(0.004, [50.0]),
        ("abr", "ekf"): _row(0.008, [32.0], p99=6000.0),
        ("slow", "pinn"): _row(0.010, []), ("slow", "rls"): _row(0.020, []),
        ("slow", "ekf"): _row(0.030, [])}
KINDS = {"abr": "abrupt", "slow": "slow"}


def _status(checks, target_start: str, scenario: str) -> str:
    hits = [c for c in checks if c[0].startswith(target_start) and c[1] == scenario]
    assert len(hits) == 1, (target_start, scenario, checks)
    return hits[0][3]


def test_targets_are_judged_with_their_figures() -> None:
    checks = peer_targets(DOCS, ROWS, KINDS)
    assert _status(checks, "default estimator phi RMSE", "abr") == "**not met**"   # rls 0.004
    assert _status(checks, "default estimator convergence", "abr") == "**not met**"  # ekf 32
    assert _status(checks, "default estimator phi RMSE", "slow") == "met"
    assert _status(checks, "under faults", "abr") == "met"          # x0.25, travel x0.75
    assert _status(checks, "under faults", "slow") == "**not met**"  # travel x3
    assert _status(checks, "abrupt fault: smc IAE <= 2.5", "abr") == "**not met**"  # x3.33
    assert _status(checks, "slow fault: smc IAE <= 1.1", "slow") == "**not met**"  # x1.143
    p99 = {c[0]: c[3] for c in checks if c[1] == "all"}
    assert p99["ekf update p99 < 5 ms"] == "**not met**" and p99["rls update p99 < 5 ms"] == "met"


def test_tables_show_every_run_and_a_dash_for_missing_ones() -> None:
    ctl = controller_table(DOCS, ["abr"])
    assert ctl[2].startswith("| abr | 100 / 30") and "—" in ctl[2]      # no pi, pid rows
    est = estimator_table(ROWS, ["abr"])
    assert len(est) == 2 + 3 and "| abr | ekf | 0.008" in est[-1] and "| 32 |" in est[-1]
    md = render_peers(DOCS, {"rows": ROWS, "failed": []}, ["abr", "slow"], KINDS)
    assert "## Controllers side by side" in md and "## Fault estimators side by side" in md
    assert "| abrupt fault: smc IAE <= 2.5 x smc-oracle | abr | x3.333 | **not met** |" in md


def test_shipped_fault_kinds() -> None:
    assert fault_kind("abrupt_571") == "abrupt"
    assert fault_kind("pareh_sar_valve_degradation_1h") == "slow"
    assert fault_kind("healthy") == "none"
    assert fault_kind("leak_15_shutdown") == "leak"


def test_estimator_job_measures_a_short_run() -> None:
    r = run_estimator_job(EstimatorJob("short_test", "rls"))
    assert r["error"] is None
    row = r["row"]
    assert row["phi_rmse"] < 0.05 and len(row["converge_s"]) == 1
    assert 0.0 < row["p50_us"] <= row["p99_us"] and math.isfinite(row["p99_us"])
    bad = run_estimator_job(EstimatorJob("short_test", "ukf"))
    assert bad["row"] is None and "--estimator" in bad["error"]["message"]
