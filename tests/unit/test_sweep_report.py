"""``hrsg report`` runs its grid on the sweep engine (hrsg_sweep.engine: a real Dask
LocalCluster on 127.0.0.1). SYNTHETIC data."""
from __future__ import annotations


def test_report_grid_runs_on_the_dask_engine() -> None:
    from hrsg_bringup.report import compute_report
    from hrsg_harness.closed_loop import run_closed_loop
    from hrsg_plant_sim.scenario import load_scenario

    lines: list[str] = []
    res = compute_report(scenarios=["short_test"], controllers=["pi", "pid"],
                         formulations=["default"], workers=2, progress=lines.append)
    assert res["failed"] == [] and len(lines) == 2
    assert set(res["docs"]) == {("short_test", "pi", "default"), ("short_test", "pid", "default")}
    here = run_closed_loop(load_scenario("short_test"), "pi", "default")
    assert res["docs"][("short_test", "pi", "default")]["iae_c_s"] == here.metrics["iae_c_s"]
