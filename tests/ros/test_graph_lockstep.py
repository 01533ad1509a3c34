"""The lockstep node graph (four processes) gives EXACTLY the in-process harness's numbers.

Same cores, same order of operations (docs/CONTRACTS.md), float64 messages: every trace column
and every metric (wall-clock ones aside) must be bit-identical, for several scenarios,
controllers and formulations.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from graph_helpers import lease
from hrsg_bringup.orchestrator import GraphRunConfig, run_graph
from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.scenario import load_scenario

WALL_CLOCK_METRICS = {"wall_s", "rtf"}

CASES = [
    # (scenario, controller, formulation, overrides)
    ("short_test", "smc", "default", ("duration_s=160",)),
    ("abrupt_571", "pid", "default", ("duration_s=160", "warmup_s=20",
                                      "sensor.x2_measured=true", "sensor.x2_lag_s=3")),
    ("short_test", "smc-oracle", "paper", ("duration_s=130", "seed=5")),
]


def _differences(a: np.ndarray, b: np.ndarray) -> int:
    if a.dtype.kind == "f":
        return int(np.sum(~((a == b) | (np.isnan(a) & np.isnan(b)))))
    return int(np.sum(a != b))


@pytest.mark.parametrize("scenario, controller, formulation, overrides", CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CASES])
def test_lockstep_graph_equals_harness(scenario: str, controller: str, formulation: str,
                                       overrides: tuple[str, ...]) -> None:
    with lease() as dom:
        graph_run = run_graph(GraphRunConfig(scenario=scenario, controller=controller,
                                             formulation=formulation, overrides=overrides,
                                             domain_id=dom.domain_id, timeout_s=120.0),
                              echo=lambda line: None)
    harness = run_closed_loop(load_scenario(scenario, list(overrides)), controller, formulation)
    n = harness.trace.n_samples
    assert graph_run.trace.n_samples == n
    assert graph_run.received["/hrsg/measurement"] == n
    assert graph_run.received["/hrsg/truth"] == n + 1  # closing truth included
    assert graph_run.received["/hrsg/valve_command"] == n
    assert graph_run.trace.columns == harness.trace.columns
    differing = {c: _differences(harness.trace[c], graph_run.trace[c])
                 for c in harness.trace.columns}
    assert {c: d for c, d in differing.items() if d} == {}
    # Something happened: the run is not trivially equal (the controller acted, phi_hat moved;
    # the measured x2 went through the messages).
    assert np.nanmax(harness.trace["u_cmd_kg_s"]) > 0.0
    assert (np.isfinite(graph_run.trace["x2_meas_c"]).all()
            == ("sensor.x2_measured=true" in overrides))
    for key, value in harness.metrics.items():
        if key in WALL_CLOCK_METRICS:
            continue
        other = graph_run.metrics[key]
        if isinstance(value, float) and math.isnan(value):
            assert isinstance(other, float) and math.isnan(other), key
        else:
            assert other == value, key
    assert graph_run.metrics["rtf"] is not None and graph_run.metrics["rtf"] > 1.0


def test_hrsg_run_writes_what_hrsg_sim_writes(tmp_path: Path) -> None:
    """``hrsg run --out`` and ``hrsg sim --out``: identical trace.csv, metrics.json equal but for
    wall-clock figures and the run's ``graph`` block; ``--record`` got every sample."""
    from hrsg_bags.metadata import read_metadata
    from hrsg_bringup.commands import run as cmd_run
    from hrsg_bringup.commands import sim as cmd_sim

    n = 110
    common = ["--scenario", "short_test", "--controller", "smc", "--set", f"duration_s={n}",
              "--no-compare", "--no-plots"]
    bag = tmp_path / "bag"
    with lease() as dom:
        assert cmd_run.run(common + ["--out", str(tmp_path / "run"), "--domain-id",
                                     str(dom.domain_id), "--record", str(bag)]) == 0
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(bag)["topics_with_message_count"]}
    assert counts == {"/hrsg/measurement": n, "/hrsg/truth": n + 1, "/hrsg/state_estimate": n,
                      "/hrsg/fault_estimate": n, "/hrsg/valve_command": n, "/clock": n,
                      "/diagnostics": counts["/diagnostics"]}
    assert counts["/diagnostics"] >= 1
    assert cmd_sim.run(common + ["--out", str(tmp_path / "sim")]) == 0
    run_csv, sim_csv = tmp_path / "run" / "trace.csv", tmp_path / "sim" / "trace.csv"
    assert run_csv.read_bytes() == sim_csv.read_bytes()
    run_doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    sim_doc = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert run_doc.pop("graph")["mode"] == "lockstep"
    for key in WALL_CLOCK_METRICS:
        run_doc.pop(key)
        sim_doc.pop(key)
    assert run_doc == sim_doc
    params = yaml.safe_load((tmp_path / "run" / "run_params.yaml").read_text())
    assert params["hrsg_controller"]["ros__parameters"]["controller"] == "smc"


DIAGNOSIS_CASES = [
    # (scenario, overrides, x1 frozen from sample (-1: no), class at the end, sample checked)
    ("leak_15_shutdown", ("duration_s=760",), -1, "passing_valve", 700),
    ("short_test", ("duration_s=300",), 150, "sensor_fault_x1", 200),
]


@pytest.mark.slow
@pytest.mark.parametrize("scenario, overrides, freeze, last_class, late_k", DIAGNOSIS_CASES,
                         ids=[c[0] for c in DIAGNOSIS_CASES])
def test_lockstep_graph_with_diagnosis_equals_harness(tmp_path: Path, scenario: str,
                                                      overrides: tuple[str, ...], freeze: int,
                                                      last_class: str, late_k: int) -> None:
    """``hrsg run --diagnosis``: the diagnosis node publishes ValveHealth for every sample, the
    observer adds its leak of sample k-1, the controller distrusts a diagnosed frozen x1 from
    sample k+1 (plant test hook ``freeze_x1_from``; in the harness the same hook on the
    measurement), and the trace equals the harness fed by the same diagnosis (``hrsg sim
    --diagnosis``) bit for bit; the bag holds every ValveHealth."""
    from hrsg_bags.metadata import read_metadata
    from hrsg_bringup.commands.sim import DiagnosisFeed
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_ros.fault_hooks import MeasurementHookConfig, MeasurementHooks

    hook = (f"hrsg_plant_sim.test_hooks.freeze_x1_from={freeze}",) if freeze >= 0 else ()
    bag = tmp_path / "bag"
    with lease() as dom:
        graph_run = run_graph(GraphRunConfig(scenario=scenario, overrides=overrides + hook,
                                             domain_id=dom.domain_id, timeout_s=180.0,
                                             diagnosis=True, record_dir=bag),
                              echo=lambda line: None)
    sc = load_scenario(scenario, list(overrides))
    runs = {}
    for label, fed in (("diagnosis", True), ("paper", False)):
        loop = ClosedLoop(sc, "smc", "default")
        hooks = MeasurementHooks(MeasurementHookConfig(freeze_x1_from=freeze))
        measure = loop.plant.measure

        def hooked(measure=measure, hooks=hooks):  # type: ignore[no-untyped-def]
            meas, truth = measure()
            return hooks.apply(meas), truth

        loop.plant.measure = hooked  # type: ignore[method-assign]
        feed = DiagnosisFeed(loop.model_cfg) if fed else None
        runs[label] = (loop.run(diagnosis=feed, sensor_fault_action=fed), feed)
    harness, feed = runs["diagnosis"]
    paper = runs["paper"][0]
    n = sc.n_samples
    differing = {c: _differences(harness.trace[c], graph_run.trace[c])
                 for c in harness.trace.columns}
    assert {c: d for c, d in differing.items() if d} == {}
    # the diagnosis acted: observer (leak) or controller (x1 distrusted) differ from the paper's
    late = harness.trace["sample_index"] >= late_k
    assert (np.max(np.abs(harness.trace["x2_hat_c"][late] - paper.trace["x2_hat_c"][late])) > 0.5
            or any(m.endswith("x1-diagnosed") for m in harness.trace["mode"][late]))
    vh = graph_run.valve_health
    assert feed is not None and vh is not None and vh["sample_index"] == n - 1
    assert vh["fault_class"] == last_class == feed.timeline.records[-1].fault_class
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(bag)["topics_with_message_count"]}
    assert counts["/hrsg/valve_health"] == n
