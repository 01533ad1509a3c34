"""hrsg_diagnosis in the in-process closed loop (short seeded synthetic scenarios), the observer's
leak extension, and ``hrsg diagnose`` on a committed bag and on bad input."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hrsg_core.paths import config_dir
from hrsg_dev.diagnosis_study import Case, run_case
from hrsg_diagnosis.isolation import HEALTHY, PASSING_VALVE, SENSOR_FAULT_X1, STUCK
from hrsg_harness.closed_loop import ClosedLoop
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario

ROOT = config_dir().parent


def _trace(name: str, overrides: list[str], diagnosis=None):
    loop = ClosedLoop(load_scenario(resolve_scenario(name), overrides), "smc")
    return loop.run(diagnosis=diagnosis, sensor_fault_action=True).trace


def test_leak_input_at_zero_changes_nothing_bit_for_bit():
    from types import SimpleNamespace

    healthy = SimpleNamespace(observer_leak_kg_s=0.0, fault_class=HEALTHY, judged=True, level=0)
    a = _trace("short_test", ["duration_s=200"])
    b = _trace("short_test", ["duration_s=200"], diagnosis=lambda m, r: healthy)
    for col in ("x1_c", "x2_hat_c", "x1_hat_c", "phi_hat", "u_cmd_kg_s"):
        assert np.array_equal(a[col], b[col], equal_nan=True), col


def test_passing_valve_found_and_leak_makes_x2_hat_right():
    case = Case("pv15", "passing_valve_15pct_lowload", PASSING_VALVE, 1200.0)
    fed = run_case(case)
    plain = run_case(case, feed_leak=False)
    last = fed.timeline.records[-1]
    assert last.fault_class == PASSING_VALVE and last.level == 2
    assert "isolate or maintain" in last.message
    assert last.leak_hat_kg_s == pytest.approx(1.2, abs=0.1)
    assert fed.detection_s < 300.0
    assert fed.x2_rmse_c < 0.5 * plain.x2_rmse_c


def test_leak_at_shutdown_x2_hat_rmse_meets_the_issue_target():
    # issue #13: with the leak in the observer, x2_hat RMSE <= 0.5 degC after warm-up (leak
    # appearing while the valve sprays, then the valve closing: both regimes)
    r = run_case(Case("leak15", "leak_15_shutdown", PASSING_VALVE, 600.0))
    assert r.x2_rmse_c <= 0.5
    assert r.detection_s < 60.0 and r.predicted() == PASSING_VALVE


def test_stuck_valve_is_stuck():
    r = run_case(Case("stuck", "stuck_valve", STUCK, 900.0))
    assert r.predicted() == STUCK and r.detection_s < 300.0


def test_frozen_x1_within_30_s_long_before_the_120_sample_rule():
    r = run_case(Case("frozen", "short_test", SENSOR_FAULT_X1, 150.0,
                      overrides=("sensor.x1_frozen_from_s=150",)))
    assert r.detection_s <= 30.0


def test_a_diagnosed_frozen_x1_puts_the_controller_in_its_safe_action_at_once():
    """sensor_fault_action: the safety layer distrusts x1 from the sample after the verdict
    (mode ``hold:measurement-x1-diagnosed``), long before the validator's 120-sample rule."""
    case = Case("frozen", "short_test", SENSOR_FAULT_X1, 150.0,
                overrides=("sensor.x1_frozen_from_s=150",))
    acted, alone = run_case(case), run_case(case, act=False)
    first = acted.first_mode_time("hold:measurement-x1-diagnosed")
    assert first is not None and 150.0 < first <= 150.0 + acted.detection_s + 1.0
    assert alone.first_mode_time("hold:measurement-x1-diagnosed") is None
    assert acted.excursion_c < alone.excursion_c


@pytest.fixture()
def cli():
    from hrsg_bringup.cli import main
    return main


def test_diagnose_bag_writes_png_md_json(tmp_path, cli):
    out = tmp_path / "d"
    assert cli(["diagnose", str(ROOT / "bags" / "leak_15_shutdown"), "--out",
                str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["diagnosis.json", "diagnosis.md",
                                                     "diagnosis.png"]
    js = json.loads((out / "diagnosis.json").read_text())
    assert js["last"]["fault_class"] == PASSING_VALVE
    assert any(u["kind"] == "unjudged" for u in js["unjudged"])     # start-up
    assert "SYNTHETIC" in (out / "diagnosis.md").read_text()


def test_diagnose_refuses_bad_input_and_writes_nothing(tmp_path, cli, capsys):
    empty = tmp_path / "emptybag"
    empty.mkdir()
    out = tmp_path / "o"
    assert cli(["diagnose", str(empty), "--out", str(out)]) == 2
    assert "metadata.yaml" in capsys.readouterr().err
    csv = ROOT / "bags" / "dcs_sample" / "pareh_sar_export_synthetic.csv"
    lines = [ln for ln in csv.read_text().splitlines() if not ln.startswith("#")]
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(",".join(ln.split(",")[:4]) for ln in lines) + "\n")
    assert cli(["diagnose", str(cut), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "missing signals" in err and "u_cmd_kg_s" in err
    assert cli(["diagnose", str(tmp_path / "nope.csv"), "--out", str(out)]) == 2
    assert not out.exists()


def test_diagnose_csv_with_gaps_says_where_it_could_not_judge(tmp_path, cli):
    csv = ROOT / "bags" / "dcs_sample" / "pareh_sar_export_synthetic.csv"
    out = tmp_path / "c"
    assert cli(["diagnose", str(csv), "--out", str(out)]) == 0
    js = json.loads((out / "diagnosis.json").read_text())
    assert js["skipped_samples"] and any(u["kind"] == "gap" for u in js["unjudged"])
    assert math.isfinite(js["last"]["phi_hat"])
