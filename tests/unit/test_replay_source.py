"""Replay sources (hrsg_replay.sources, bag_source, csv_source) and the replay analysis
without a ROS graph. All data synthetic."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hrsg_bags.reader import read_bag_mcap
from hrsg_bringup.tools.make_bags import bags_dir, record_closed_loop
from hrsg_core.config import ConfigError
from hrsg_core.signals import SOURCE_BAG, SOURCE_DCS_LOG
from hrsg_core.tolerance import EXACT
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario
from hrsg_recorder.offline import write_bag
from hrsg_replay.analysis import (
    REPLAY_COLUMNS,
    lag_minimising_rmse,
    phi_true_series,
    shadow_metrics,
    time_to_within,
)
from hrsg_replay.bag_source import BagSource, open_source
from hrsg_replay.csv_source import CsvSource
from hrsg_replay.figures import REPLAY_FIGURES
from hrsg_replay.inprocess import replay_inprocess
from hrsg_replay.plan import ReplayConfig, ReplayError, parse_nodes, plan_feeds
from hrsg_replay.regression import compare_with_recording
from hrsg_replay.sources import SimulatorSource
from hrsg_ros import convert as convert

CSV = bags_dir() / "dcs_sample" / "pareh_sar_export_synthetic.csv"


def _write_bag(tmp: Path, name: str, n: int, nan_at: int | None = None) -> Path:
    """A short closed-loop recording (write_bag), optionally with one NaN measurement."""
    rec = record_closed_loop(load_scenario("short_test", [f"duration_s={n}", "warmup_s=0"]))
    topics: dict[str, list] = {t: [] for t in ("/hrsg/measurement", "/hrsg/truth",
                                               "/hrsg/state_estimate", "/hrsg/fault_estimate",
                                               "/hrsg/valve_command")}
    for s in rec.samples:
        meas = replace(s.meas, x1_c=math.nan) if s.meas.sample_index == nan_at else s.meas
        t = s.meas.t_s
        topics["/hrsg/measurement"].append(convert.measurement_to_msg(meas))
        topics["/hrsg/truth"].append(convert.truth_to_msg(s.truth))
        topics["/hrsg/state_estimate"].append(convert.state_to_msg(s.est, t))
        topics["/hrsg/fault_estimate"].append(convert.fault_to_msg(s.fault, t))
        topics["/hrsg/valve_command"].append(convert.command_to_msg(s.cmd, t))
    topics["/hrsg/truth"].append(convert.truth_to_msg(rec.closing_truth))
    bag = tmp / name
    write_bag(bag, topics)
    return bag


def test_simulator_source_is_the_plant() -> None:
    sc = load_scenario("short_test", ["duration_s=20", "warmup_s=0"])
    mc = load_model_config()
    a, b = Plant(sc, mc), SimulatorSource(Plant(sc, mc))
    for k in range(sc.n_samples):
        ma, ta = a.measure()
        mb, tb = b.measure()
        assert ma == mb and ta == tb and b.k == k
        a.apply(1.0 + 0.1 * k)
        b.apply(1.0 + 0.1 * k)
    assert b.done and b.closing_truth() is not None
    open_loop = list(SimulatorSource(Plant(sc, mc)).samples())
    assert len(open_loop) == sc.n_samples
    assert len({s.meas.u_cmd_kg_s for s in open_loop}) == 1      # the held command


def test_bag_source_skips_invalid_samples_and_renumbers(tmp_path: Path) -> None:
    bag = _write_bag(tmp_path, "nan_bag", 30, nan_at=10)
    src = BagSource(bag)
    assert src.n_samples == 29 and src.n_source_samples == 30
    assert [s.source_index for s in src.skipped] == [10]
    assert src.skipped[0].reason.startswith("invalid measurement (non-finite")
    samples = src.all_samples()
    assert [s.index for s in samples] == list(range(29))
    assert [s.meas.sample_index for s in samples] == list(range(29))
    assert samples[10].source_index == 11 and samples[10].meas.t_s == 11.0
    assert all(s.state.sample_index == s.index and s.fault.sample_index == s.index
               for s in samples)
    assert all(math.isfinite(s.meas.x1_c) and s.meas.source == SOURCE_BAG for s in samples)
    gaps = src.gaps()
    assert len(gaps) == 1 and gaps[0].after_index == 9 and gaps[0].missing_samples == 1
    assert src.closing_truth().sample_index == 29
    # closed-loop use: the command is recorded, never acted on
    m0, t0 = src.measure()
    src.apply(7.0)
    assert src.applied_commands == [7.0] and src.k == 1 and m0.sample_index == 0


def test_csv_source_counts_and_skips_invalid_samples() -> None:
    src = CsvSource(CSV)
    rep = src.report
    assert rep.ok and src.synthetic
    n_total = len(src.result.measurements)
    assert src.n_samples == rep.samples_valid and len(src.skipped) == n_total - rep.samples_valid
    assert all(s.reason == "missing signals" for s in src.skipped)
    samples = src.all_samples()
    assert [s.index for s in samples] == list(range(len(samples)))
    t = np.array([s.meas.t_s for s in samples])
    assert np.all(np.diff(t) > 0)
    for s in samples:
        m = s.meas
        assert m.source == SOURCE_DCS_LOG
        assert all(math.isfinite(v) for v in (m.x1_c, m.u_cmd_kg_s, *m.d.as_tuple()))
    assert [g.missing_samples for g in src.gaps()] == [47, 24]


def test_open_source_picks_by_spec(tmp_path: Path) -> None:
    bag = _write_bag(tmp_path, "b", 5)
    assert open_source(str(bag)).kind == "bag"
    assert open_source(f"bag:{bag}").kind == "bag"
    assert open_source(f"csv:{CSV}").kind == "csv"
    assert open_source(str(CSV), max_samples=7).n_samples == 7


def test_plan_feeds_requires_recorded_inputs() -> None:
    src = CsvSource(CSV, max_samples=50)
    with pytest.raises(ReplayError, match="recorded /hrsg/fault_estimate"):
        plan_feeds(src, ("observer",))
    with pytest.raises(ReplayError, match="recorded /hrsg/state_estimate"):
        plan_feeds(src, ("pinn", "controller"))
    feeds = plan_feeds(src, ("observer", "pinn", "controller"))
    assert not feeds.state_from_recording and not feeds.fault_from_recording


def test_config_validation() -> None:
    assert parse_nodes("pinn, observer") == ("observer", "pinn")
    with pytest.raises(ConfigError, match="observer, pinn, controller"):
        parse_nodes("observer,plant")
    with pytest.raises(ConfigError, match="smc-oracle|in a replay"):
        ReplayConfig(controller="smc-oracle")


def test_partial_node_sets_reproduce_the_recording(tmp_path: Path) -> None:
    bag = _write_bag(tmp_path, "b", 80)
    for nodes in (("observer",), ("pinn",), ("controller",), ("observer", "pinn", "controller")):
        res = replay_inprocess(BagSource(bag), ReplayConfig(nodes=nodes))
        cmp_ = compare_with_recording(res, tolerance=EXACT)   # recorded here: bit for bit
        assert cmp_.compared and cmp_.exact, (nodes, cmp_.message)
        assert all(r.shadow for r in res.recommendations or [])


def test_replay_across_a_gap_keeps_estimates_finite() -> None:
    src = CsvSource(CSV)
    res = replay_inprocess(src, ReplayConfig())
    for st, fa, rec in zip(res.states, res.faults, res.recommendations):
        assert math.isfinite(st.x1_hat_c) and math.isfinite(st.x2_hat_c)
        assert 0.0 < fa.phi_hat < 1.0 and math.isfinite(rec.u_kg_s)
    after = src.gaps()[0].after_index + 1
    # the PINN restarts its derivative window after the gap: it holds phi_hat meanwhile
    window = 31
    held = res.faults[after:after + window - 1]
    assert all(not f.learning_active for f in held)
    assert len({f.phi_hat for f in held}) == 1


def test_phi_true_series_threshold_and_step() -> None:
    t = np.arange(400.0)
    u = np.where(t < 50, 0.2, 4.0)
    phi = np.where(t < 200, 0.0, 0.5)
    rng = np.random.default_rng(0)
    pos = (1 - phi) * u + rng.normal(0, 0.04, t.size)
    raw, smooth, usable = phi_true_series(t, u, pos, np.ones(t.size, bool), 8.0)
    assert np.all(np.isnan(raw[t < 50])) and not usable[t < 50].any()   # u below 10 % of range
    assert abs(np.nanmedian(smooth[(t > 100) & (t < 190)])) < 0.01
    assert abs(np.nanmedian(smooth[(t > 210) & (t < 390)]) - 0.5) < 0.01
    assert abs(smooth[196]) < 0.02 and abs(smooth[204] - 0.5) < 0.02  # median keeps the step
    assert np.std(smooth[usable & (t > 100) & (t < 190)]) < np.std(raw[(t > 100) & (t < 190)]) / 3


def test_lag_and_time_to_within() -> None:
    t = np.arange(1000.0)
    ref = np.clip((t - 200) / 600, 0, 1) * 0.6
    est = np.concatenate([np.zeros(30), ref[:-30]])
    lag, err = lag_minimising_rmse(t, est, ref, 1.0)
    assert lag == 30.0 and err < 1e-12
    assert lag_minimising_rmse(t, est, np.full(t.size, 0.3), 1.0) == (None, None)
    step = np.where(t < 300, 0.0, 0.5)
    conv = np.where(t < 340, 0.0, 0.5)
    out = time_to_within(t, conv, step)
    assert out["t_event_s"] == 300.0 and out["time_to_within_s"] == 40.0
    assert time_to_within(t, np.zeros(t.size), step)["status"] == "not_within"


def test_shadow_metrics() -> None:
    from hrsg_core.trace import trace_from_columns

    rec = [1.0, 2.0, 3.0, 4.0, math.nan]
    dcs = [1.0, 1.0, 3.5, 4.0, 2.0]
    tr = trace_from_columns({"t_s": range(5), "u_rec_kg_s": rec, "u_cmd_kg_s": dcs})
    m = shadow_metrics(tr, 8.0)
    assert m["n_compared"] == 4 and m["tolerance_kg_s"] == pytest.approx(0.04)
    assert m["frac_more_spray"] == 0.25 and m["frac_less_spray"] == 0.25 and m["frac_same"] == 0.5
    assert m["max_abs_diff_kg_s"] == 1.0 and m["mean_diff_kg_s"] == pytest.approx(0.125)


def test_difference_message_names_topic_time_and_values(tmp_path: Path) -> None:
    bag = _write_bag(tmp_path, "b", 40)
    src = BagSource(bag)
    res = replay_inprocess(src, ReplayConfig(nodes=("observer", "pinn")))
    moved = list(res.faults)
    moved[17] = replace(moved[17], phi_hat=moved[17].phi_hat + 1e-12)
    res.faults = moved
    cmp_ = compare_with_recording(res, tolerance=EXACT)
    assert not cmp_.agrees and len(cmp_.differences) == 1
    msg = cmp_.message
    assert "/hrsg/fault_estimate" in msg and "sample 17 (t = 17 s)" in msg and "phi_hat" in msg
    d = cmp_.differences[0]
    assert repr(d.expected) in msg and repr(d.got) in msg and "+1.000e-12" in msg
    assert cmp_.max_abs_diff()["/hrsg/fault_estimate"] == pytest.approx(1e-12, rel=1e-3)


def test_other_controller_is_a_shadow_comparison_not_a_regression(tmp_path: Path) -> None:
    rec = record_closed_loop(load_scenario("short_test", ["duration_s=40", "warmup_s=0"]))
    ss = rec.samples
    topics = {"/hrsg/measurement": [convert.measurement_to_msg(s.meas) for s in ss],
              "/hrsg/state_estimate": [convert.state_to_msg(s.est, s.meas.t_s) for s in ss],
              "/hrsg/fault_estimate": [convert.fault_to_msg(s.fault, s.meas.t_s) for s in ss],
              "/hrsg/valve_command": [convert.command_to_msg(s.cmd, s.meas.t_s) for s in ss]}
    bag = tmp_path / "b"
    write_bag(bag, topics,
                   custom_data={"hrsg_controller": "smc", "hrsg_formulation": "default"})
    res = replay_inprocess(BagSource(bag), ReplayConfig(controller="pid"))
    cmp_ = compare_with_recording(res)
    assert cmp_.agrees and set(cmp_.compared) == {"/hrsg/state_estimate", "/hrsg/fault_estimate"}
    assert "shadow comparison" in cmp_.not_compared["/hrsg/valve_recommendation"]
    paper = compare_with_recording(replay_inprocess(
        BagSource(bag), ReplayConfig(nodes=("observer", "pinn"), formulation="paper")))
    assert not paper.compared and set(paper.not_compared) == {"/hrsg/state_estimate",
                                                               "/hrsg/fault_estimate"}


def test_replay_csv_command_writes_report_and_metrics(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from hrsg_bringup.commands import replay_csv as cmd_replay_csv

    out = tmp_path / "out"
    tags = bags_dir().parent / "config" / "dcs_tags.yaml"
    code = cmd_replay_csv.run([str(CSV), "--tags", str(tags), "--in-process", "--out", str(out),
                               "--max-samples", "400"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "bad rows (dropped): 1 at lines 107" in printed
    assert "non-monotonic timestamps (dropped): 1 at lines 258" in printed
    assert "columns not in the tag map (ignored): ['AI-999']" in printed
    assert "replay gap after sample 297" in printed
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["data"].startswith("synthetic") and doc["n_samples"] == 400
    assert doc["replay"]["shadow"] is True and doc["shadow"]["n_compared"] > 300
    assert doc["phi_hat_vs_phi_true"]["n_compared"] > 300
    assert doc["phi_true"]["u_min_kg_s"] == pytest.approx(0.8)
    assert (out / "dcs_report.txt").read_text().startswith("DCS log")
    for f in ("trace.csv", *REPLAY_FIGURES):
        assert (out / f).is_file(), f
    from hrsg_core.trace import CORE_COLUMNS, read_trace_csv

    tr = read_trace_csv(out / "trace.csv")
    assert tuple(tr.columns[:len(CORE_COLUMNS)]) == CORE_COLUMNS
    assert set(REPLAY_COLUMNS) <= set(tr.columns)


def test_inprocess_record_writes_the_replay_bag(tmp_path: Path) -> None:
    from hrsg_bringup.commands import replay as cmd_replay

    bag = _write_bag(tmp_path, "b", 30)
    out = tmp_path / "rec"
    assert cmd_replay.run([str(bag), "--in-process", "--record", str(out), "--check"]) == 0
    got = read_bag_mcap(out)
    assert len(got["/hrsg/valve_recommendation"]) == 30
    assert all(m.fields["shadow"] for m in got["/hrsg/valve_recommendation"])
    assert "/hrsg/valve_command" not in got
    assert [m.fields["sample_index"] for m in got["/hrsg/fault_estimate"]] == list(range(30))
    # never overwritten
    assert cmd_replay.run([str(bag), "--in-process", "--record", str(out)]) == 2
