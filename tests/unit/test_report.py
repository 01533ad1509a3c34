"""The report's target checks and markdown (hrsg_bringup.report), on hand-made metrics."""
from __future__ import annotations

import json

from hrsg_bringup.commands import bench as cmd_bench
from hrsg_bringup.report import render_markdown, report_scenarios, target_checks, valve_range_allows


def _doc(sc: str, ctrl: str, form: str = "default", **m) -> dict:
    base = {"scenario": sc, "controller": ctrl, "formulation": form, "iae_c_s": 100.0,
            "max_abs_err_c": 1.0, "frac_within_1c": 1.0, "valve_travel_kg_s": 10.0,
            "spray_kg": 1000.0, "phi_rmse": 0.01, "phi_converge_s": 60.0,
            "phi_converge_status": "converged", "phi_drift_closed": None, "x2_rmse_c": 0.2}
    base.update(m)
    return base


FACTS = {"abrupt": {"mismatch": False, "faulty": True, "jumps": True, "leak": False,
                    "valve_allows": True, "valve_why": "ok", "duration_s": 100.0},
         "mism": {"mismatch": True, "faulty": True, "jumps": False, "leak": False,
                  "valve_allows": False, "valve_why": "needs 9 kg/s", "duration_s": 100.0}}


def _docs(**smc_overrides) -> dict:
    docs = {}
    for sc in FACTS:
        docs[(sc, "smc", "default")] = _doc(sc, "smc", **smc_overrides.get(sc, {}))
        docs[(sc, "smc-oracle", "default")] = _doc(sc, "smc-oracle", iae_c_s=98.0)
        docs[(sc, "pi", "default")] = _doc(sc, "pi", iae_c_s=200.0, valve_travel_kg_s=8.0)
    return docs


def _status(rows, target_part: str, sc: str) -> str:
    (row,) = [r for r in rows if target_part in r[0] and r[1] == sc]
    return row[3]


def test_all_met_when_numbers_are_good() -> None:
    rows = target_checks(_docs(), FACTS)
    assert _status(rows, "phi RMSE <= 0.03", "abrupt") == "met"
    assert _status(rows, "phi RMSE <= 0.06", "mism") == "met"      # mismatch limit
    assert _status(rows, "after an abrupt", "abrupt") == "met"
    assert not [r for r in rows if "after an abrupt" in r[0] and r[1] == "mism"]  # no jump: no row
    assert _status(rows, "oracle", "abrupt") == "met"
    assert _status(rows, "0.8 x PI", "abrupt") == "met"
    assert _status(rows, "drift", "abrupt") == "n/a"
    assert _status(rows, "100 %", "mism") == "n/a"                # valve range does not allow


def test_bad_numbers_are_marked_not_met() -> None:
    docs = _docs(abrupt={"phi_rmse": 0.031, "phi_converge_s": None,
                         "phi_converge_status": "not_converged", "x2_rmse_c": 0.51,
                         "iae_c_s": 180.0, "frac_within_1c": 0.999, "phi_drift_closed": 0.03},
                 mism={"phi_rmse": 0.07, "valve_travel_kg_s": 12.5})
    rows = target_checks(docs, FACTS)
    for target, sc in [("phi RMSE", "abrupt"), ("after an abrupt", "abrupt"), ("x2 RMSE", "abrupt"),
                       ("oracle", "abrupt"), ("0.8 x PI", "abrupt"), ("100 %", "abrupt"),
                       ("drift", "abrupt"), ("phi RMSE", "mism"), ("0.8 x PI", "mism")]:
        assert _status(rows, target, sc) == "**not met**", (target, sc)
    md = render_markdown(docs, FACTS, wall_s=1.0, figures=[], default_scenario="abrupt")
    assert md.startswith("# Results — synthetic data")
    assert "**not met**" in md and "never (not_converged)" in md


def test_shipped_scenarios_and_valve_range() -> None:
    names = report_scenarios()
    assert "short_test" not in names and "pareh_sar_valve_degradation_1h" in names
    ok, why = valve_range_allows("pareh_sar_valve_degradation_1h")
    assert ok, why
    ok, why = valve_range_allows("leak_15_shutdown")   # spray needed falls below the leak
    assert not ok and "< 0" in why


def test_bench_harness_section_json(capsys) -> None:
    import argparse

    p = argparse.ArgumentParser()
    cmd_bench.add_arguments(p)
    rc = cmd_bench.main(p.parse_args(["--sections", "environment", "harness",
                                      "--scenario", "short_test"]))
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["environment"]["torch_threads"] == 1
    assert out["harness"]["n_samples"] == 400 and out["harness"]["rtf"] > 0
    assert set(cmd_bench.all_sections()) >= {"environment", "components", "harness"}


def test_failed_run_is_reported_not_raised() -> None:
    import pickle

    from hrsg_bringup.report import Job, run_job

    r = run_job(Job("no_such_scenario_xyz", "smc", "default"))
    assert r["doc"] is None and r["error"]["type"] == "ConfigError"
    assert "no_such_scenario_xyz" in r["error"]["message"]
    pickle.loads(pickle.dumps(r))           # must travel back from a worker process
    failed = [{"scenario": "s", "controller": "smc", "formulation": "paper",
               "type": "ConfigError", "message": "a | b"}]
    md = render_markdown(_docs(), FACTS, wall_s=1.0, figures=[], default_scenario="",
                         failed=failed)
    assert "## Failed runs" in md and "a \\| b" in md
