"""Replay regression: the bags of bags/ replayed with the current code reproduce the estimates
recorded at their creation within the cross-machine tolerance (hrsg_core.tolerance,
docs/CONTRACTS.md; the bags may have been made on another CPU).

* In-process (:func:`hrsg_replay.inprocess.replay_inprocess`) on every full bag, all nodes.
* A deliberately perturbed copy must fail, and the failure message must name the topic, the
  sample, its time and both values.
* Through the ROS graph (nodes as processes, :mod:`hrsg_replay.player`) on prefixes of the
  bags (``max_samples``) and of the DCS sample export: equal to the in-process replay, bit for
  bit. Each graph test runs in its own ROS domain (tests/ros/graph_helpers.lease).

All data synthetic (bags/README.md).
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from graph_helpers import lease  # noqa: E402
from hrsg_bags.metadata import read_metadata  # noqa: E402
from hrsg_bringup.commands import replay as cmd_replay  # noqa: E402
from hrsg_bringup.tools.make_bags import EVENT_BAGS, SampleSignals, bags_dir, write_signals_bag  # noqa: E402
from hrsg_replay.bag_source import BagSource  # noqa: E402
from hrsg_replay.csv_source import CsvSource  # noqa: E402
from hrsg_replay.graph_replay import run_replay_graph  # noqa: E402
from hrsg_replay.inprocess import ReplayResult, replay_inprocess  # noqa: E402
from hrsg_replay.plan import ReplayConfig  # noqa: E402
from hrsg_replay.regression import compare_results, compare_with_recording  # noqa: E402

BAGS = bags_dir()
CSV = BAGS / "dcs_sample" / "pareh_sar_export_synthetic.csv"
REGENERATE = ("if the change is intended, regenerate the bags: "
              "python -m hrsg_bringup.tools.make_bags --force")


@pytest.mark.parametrize("name", EVENT_BAGS)
def test_inprocess_replay_reproduces_the_recording(name: str) -> None:
    src = BagSource(BAGS / name)
    res = replay_inprocess(src, ReplayConfig())
    cmp_ = compare_with_recording(res)
    assert set(cmp_.compared) == {"/hrsg/state_estimate", "/hrsg/fault_estimate",
                                  "/hrsg/valve_recommendation"}
    assert cmp_.agrees, f"{name}: {cmp_.message}\n{REGENERATE}"
    print(f"{name}: {cmp_.largest_text()}")
    assert all(r.shadow for r in res.recommendations)


def _perturbed_copy(tmp: Path, n: int) -> Path:
    """abrupt_571's first n samples with measurement x1 of sample 250 moved by +0.05 degC and
    the recorded phi_hat of sample 120 moved by +1e-3 (ten times its tolerance)."""
    src = BagSource(BAGS / "abrupt_571", max_samples=n)
    samples = []
    for s in src.all_samples():
        meas, fault = s.meas, s.fault
        if s.index == 250:
            meas = replace(meas, x1_c=meas.x1_c + 0.05)
        if s.index == 120:
            fault = replace(fault, phi_hat=fault.phi_hat + 1e-3)
        samples.append(SampleSignals(meas, s.truth, s.state, fault, s.command))
    out = tmp / "abrupt_571_perturbed"
    write_signals_bag(out, samples, src.closing_truth(), dict(src.custom_data))
    return out


def test_a_perturbed_copy_fails_loudly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _perturbed_copy(tmp_path, 400)
    res = replay_inprocess(BagSource(bag), ReplayConfig())
    cmp_ = compare_with_recording(res)
    assert not cmp_.agrees
    first = {}
    for d in cmp_.differences:
        first.setdefault(d.topic, d)
    # the recorded estimate that was moved: exactly one value, at sample 120
    fault = first["/hrsg/fault_estimate"]
    assert (fault.index, fault.field, fault.t_s) == (120, "phi_hat", 120.0)
    assert fault.expected - fault.got == pytest.approx(1e-3, rel=1e-3)
    # the moved measurement moves every estimate from sample 250 on
    assert first["/hrsg/state_estimate"].index == 250
    # and nothing of the recommendation before it; the default law's PV filter, gap and play
    # operators may keep a one-sample 0.05 degC blip within the recommendation's tolerance
    assert all(d.index >= 250 for d in cmp_.differences
               if d.topic == "/hrsg/valve_recommendation")
    msg = cmp_.message
    assert "/hrsg/fault_estimate" in msg and "/hrsg/state_estimate" in msg
    assert "sample 120 (t = 120 s)" in msg and "sample 250 (t = 250 s)" in msg
    assert repr(fault.expected) in msg and repr(fault.got) in msg
    # the command line says the same and exits 1
    code = cmd_replay.run([str(bag), "--in-process", "--check", "--nodes", "observer,pinn"])
    err = capsys.readouterr().err
    assert code == 1
    assert "replayed differs from recorded" in err and "sample 120 (t = 120 s)" in err
    assert repr(fault.got) in err


def _graph(spec: str, nodes: tuple[str, ...], n: int, **kw: object) -> ReplayResult:
    with lease() as dom:
        return run_replay_graph(spec, ReplayConfig(nodes=nodes), max_samples=n,
                                   domain_id=dom.domain_id, connect_timeout_s=60.0,
                                   stall_timeout_s=60.0, echo=lambda line: None, **kw)


def test_graph_replay_equals_inprocess_and_the_recording(tmp_path: Path) -> None:
    n = 150
    out_bag = tmp_path / "replay_bag"
    g = _graph(f"bag:{BAGS / 'abrupt_571'}", ("observer", "pinn"), n, record_dir=out_bag)
    ref = replay_inprocess(BagSource(BAGS / "abrupt_571", max_samples=n),
                              ReplayConfig(nodes=("observer", "pinn")))
    same = compare_results(ref, g)          # one machine, one build: bit for bit
    assert same.exact, same.message
    rec = compare_with_recording(g)
    assert rec.agrees, rec.message
    assert set(rec.compared) == {"/hrsg/state_estimate", "/hrsg/fault_estimate"}, rec.message
    assert g.graph["received"] == {"/hrsg/state_estimate": n, "/hrsg/fault_estimate": n}
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(out_bag)["topics_with_message_count"]}
    assert counts["/hrsg/measurement"] == n and counts["/hrsg/fault_estimate"] == n
    assert counts["/hrsg/state_estimate"] == n


def test_graph_replay_feeds_recorded_state_to_the_pinn() -> None:
    n = 60
    g = _graph(f"bag:{BAGS / 'leak_15_shutdown'}", ("pinn",), n)
    assert g.feeds.state_from_recording and not g.feeds.fault_from_recording
    rec = compare_with_recording(g)
    assert set(rec.compared) == {"/hrsg/fault_estimate"} and rec.agrees, rec.message


def test_graph_replay_of_the_dcs_export_across_a_gap() -> None:
    n = 320            # the first gap (47 samples of TI-402) follows replay sample 297
    g = _graph(f"csv:{CSV}", ("observer", "pinn"), n)
    ref = replay_inprocess(CsvSource(CSV, max_samples=n), ReplayConfig(nodes=("observer", "pinn")))
    assert [gp.after_index for gp in g.source.gaps()] == [297]
    same = compare_results(ref, g)
    assert same.exact, same.message      # both computed here from the same inputs: bit for bit


def test_graph_shadow_recommendation_equals_the_recorded_command() -> None:
    n = 80
    g = _graph(f"bag:{BAGS / 'abrupt_571'}", ("observer", "pinn", "controller"), n)
    assert g.recommendations is not None and all(r.shadow for r in g.recommendations)
    rec = compare_with_recording(g)
    assert "/hrsg/valve_recommendation" in rec.compared and rec.agrees, rec.message
    ref = replay_inprocess(BagSource(BAGS / "abrupt_571", max_samples=n), ReplayConfig())
    assert compare_results(ref, g).exact   # graph vs in-process, both here: bit for bit
