"""bags/ and hrsg_bringup.tools.make_bags: regeneration, contents, provenance (SYNTHETIC).

The event bags are synthetic reconstructions (config/scenarios), regenerated here into a temp
dir and compared with the committed ones by :func:`hrsg_bags.compare.compare_bags`: layout,
metadata, provenance, topics, counts and stamps exactly, float fields within the cross-machine
tolerance (docs/CONTRACTS.md; the committed bags may come from another CPU). ``bags/SHA256SUMS``
checks the integrity of the shipped files, not the arithmetic. A failure means the code,
config/ or a numerical library changed the numbers beyond last-bit noise (or the file format):
if intended, run ``python -m hrsg_bringup.tools.make_bags --force`` and commit the bags.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hrsg_bags.compare import compare_bags
from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import read_bag_mcap, readers_agree, ros_message_to_dict
from hrsg_bringup.tools.make_bags import (
    BAG_TOPICS,
    EVENT_BAGS,
    REGENERATION_REASON,
    SUMS_FILE,
    DeterministicCdr,
    SampleSignals,
    bag_files,
    bags_dir,
    make_event_bag,
    read_sums,
    record_closed_loop,
    repo_root,
    sha256_file,
    write_signals_bag,
)
from hrsg_core.tolerance import CROSS_MACHINE
from hrsg_core.trace import COLUMNS
from hrsg_harness.closed_loop import ClosedLoop
from hrsg_plant_sim.scenario import load_scenario
from hrsg_replay.bag_source import BagSource
from hrsg_ros import convert as convert

BAGS = bags_dir()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype.kind == "f":
        return bool(np.array_equal(a, b, equal_nan=True))
    return list(a) == list(b)


@pytest.mark.parametrize("name", EVENT_BAGS)
def test_regenerating_agrees_with_the_committed_bag(name: str, tmp_path: Path) -> None:
    committed = BAGS / name
    assert committed.is_dir(), f"{committed} missing: run python -m hrsg_bringup.tools.make_bags"
    summary, _ = make_event_bag(name, tmp_path)
    cmp_ = compare_bags(committed, summary.bag_dir, CROSS_MACHINE)
    assert cmp_.agrees, (f"regenerated {name} differs from the committed bag beyond the "
                         f"{CROSS_MACHINE.describe()}:\n  " + "\n  ".join(cmp_.problems[:12])
                         + "\nif intended, regenerate with "
                         "python -m hrsg_bringup.tools.make_bags --force")
    worst = cmp_.largest()
    assert worst is not None
    print(f"{name}: largest difference {worst[2]:.3g} ({worst[0]} {worst[1]}, "
          f"{100 * worst[3]:.2g} % of its tolerance)")


def test_sha256sums_verify_the_shipped_files() -> None:
    """bags/SHA256SUMS lists every shipped bag file with its digest (integrity, not arithmetic)."""
    sums = read_sums(BAGS / SUMS_FILE)
    listed = set()
    for name in EVENT_BAGS:
        for f in bag_files(BAGS / name):
            rel = f"{name}/{f.name}"
            listed.add(rel)
            assert sums.get(rel) == sha256_file(f), f"bags/{SUMS_FILE} does not match {rel}"
    assert set(sums) == listed, f"bags/{SUMS_FILE} lists {sorted(set(sums) - listed)} too"


def test_a_moved_value_in_a_regenerated_bag_is_named(tmp_path: Path) -> None:
    """One float field of one message moved by ten times its tolerance: named with its index."""
    src = BagSource(BAGS / "abrupt_571", max_samples=300)
    a_dir, b_dir = tmp_path / "a" / "bag", tmp_path / "b" / "bag"
    samples = []
    for s in src.all_samples():
        samples.append(SampleSignals(s.meas, s.truth, s.state, s.fault, s.command))
    write_signals_bag(a_dir, samples, src.closing_truth(), dict(src.custom_data))
    moved = list(samples)
    k = 217
    st = moved[k].est
    moved[k] = replace(moved[k], est=replace(st, x2_hat_c=st.x2_hat_c + 1e-3))
    write_signals_bag(b_dir, moved, src.closing_truth(), dict(src.custom_data))
    assert compare_bags(a_dir, a_dir, CROSS_MACHINE).agrees
    cmp_ = compare_bags(a_dir, b_dir, CROSS_MACHINE)
    assert cmp_.problems == [f"/hrsg/state_estimate message {k}: x2_hat_c expected "
                             f"{st.x2_hat_c!r}, got {st.x2_hat_c + 1e-3!r}"]


def test_recording_loop_equals_the_harness() -> None:
    sc = load_scenario("short_test")
    rec = record_closed_loop(sc, "smc", "default")
    ref = ClosedLoop(sc, "smc", "default").run().trace
    for c in COLUMNS:
        assert _same(rec.trace[c], ref[c]), f"column {c}: make_bags' loop differs from the harness"
    assert len(rec.samples) == sc.n_samples
    assert rec.closing_truth.sample_index == sc.n_samples


def test_deterministic_cdr_round_trips_through_rclpy() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    rec = record_closed_loop(load_scenario("short_test", ["duration_s=5", "warmup_s=0"]))
    s = rec.samples[3]
    cdr = DeterministicCdr()
    for msg in (convert.measurement_to_msg(s.meas), convert.truth_to_msg(s.truth),
                convert.state_to_msg(s.est, s.meas.t_s), convert.fault_to_msg(s.fault, s.meas.t_s),
                convert.command_to_msg(s.cmd, s.meas.t_s)):
        data = cdr.serialize(msg)
        assert data == cdr.serialize(msg)
        back = deserialize_message(data, type(msg))
        assert _nan_equal(ros_message_to_dict(back), ros_message_to_dict(msg))
        assert len(data) == len(serialize_message(msg))


def _nan_equal(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


@pytest.mark.parametrize("name", EVENT_BAGS)
def test_bag_contents_and_provenance(name: str) -> None:
    bag = BAGS / name
    meta = read_metadata(bag)
    sc = load_scenario(name)
    n = sc.n_samples
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert set(counts) == set(BAG_TOPICS)
    assert counts["/hrsg/truth"] == n + 1 and all(counts[t] == n for t in BAG_TOPICS
                                                  if t != "/hrsg/truth")
    custom = meta["custom_data"]
    assert custom["hrsg_synthetic"] == "true" and "NOT plant data" in custom["hrsg_data"]
    assert custom["hrsg_scenario"] == name and custom["hrsg_controller"] == "smc"
    assert custom["hrsg_reason"] == REGENERATION_REASON   # why they were last regenerated
    # no wall clock: every time is a sample time; no path of this machine anywhere
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0
    assert meta["duration"]["nanoseconds"] == int(round(n * sc.dt_s * 1e9))
    text = (bag / "metadata.yaml").read_text()
    assert str(repo_root()) not in text and "/tmp" not in text and "/home" not in text
    raw = next(bag.glob("*.mcap")).read_bytes()
    assert str(repo_root()).encode() not in raw
    size = sum(f.stat().st_size for f in bag_files(bag))
    assert size < 3_000_000, f"{name} is {size} bytes"
    msgs = read_bag_mcap(bag, topics=["/hrsg/measurement", "/clock"])
    for m in msgs["/hrsg/measurement"]:
        stamp = m.fields["header"]["stamp"]
        ns = stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
        assert m.log_time_ns == m.publish_time_ns == ns == int(round(m.fields["t_s"] * 1e9))
    ok, detail = readers_agree(bag)
    assert ok, detail


def test_measured_valve_position_gives_phi_true() -> None:
    """The 1-h degradation bag carries command and noisy position: 1 - pos/cmd tracks phi."""
    src = BagSource(BAGS / "pareh_sar_valve_degradation_1h")
    s = src.all_samples()
    u = np.array([x.meas.u_cmd_kg_s for x in s])
    pos = np.array([x.meas.valve_pos_kg_s for x in s])
    phi = np.array([x.truth.phi for x in s])
    u_eff = np.array([x.truth.u_eff_kg_s for x in s])
    assert all(x.meas.valve_pos_valid for x in s)
    noise = pos - u_eff
    assert 0.03 < float(np.std(noise)) < 0.05        # config/plant.yaml position_noise_kg_s 0.04
    last = slice(-300, None)
    assert abs(float(np.median(1.0 - pos[last] / u[last])) - float(np.mean(phi[last]))) < 0.02
    assert phi[0] == 0.0 and phi[-1] > 0.55


def test_field_converters_match_convert() -> None:
    """The bag reader's decoded fields, read by hrsg_ros.convert through message_view, equal
    the rclpy messages deserialized from the same bytes."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from hrsg_msgs.msg import (
        FaultEstimate,
        PlantMeasurement,
        PlantTruth,
        StateEstimate,
        ValveCommand,
    )

    pairs = {"/hrsg/measurement": (PlantMeasurement, convert.measurement_from_msg),
             "/hrsg/truth": (PlantTruth, convert.truth_from_msg),
             "/hrsg/state_estimate": (StateEstimate, convert.state_from_msg),
             "/hrsg/fault_estimate": (FaultEstimate, convert.fault_from_msg),
             "/hrsg/valve_command": (ValveCommand, convert.command_from_msg)}
    bag = BAGS / "abrupt_571"
    decoded = read_bag_mcap(bag, topics=list(pairs))
    seen = {t: 0 for t in pairs}
    with open(next(bag.glob("*.mcap")), "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=list(pairs)):
            typ, from_msg = pairs[channel.topic]
            i = seen[channel.topic]
            if i < 950:
                a = from_msg(deserialize_message(message.data, typ))
                b = from_msg(convert.message_view(decoded[channel.topic][i].fields))
                assert _nan_equal(a.__dict__, b.__dict__), (channel.topic, i, a, b)
            seen[channel.topic] += 1
    assert all(v > 900 for v in seen.values())


def test_existing_bag_is_not_overwritten(tmp_path: Path) -> None:
    (tmp_path / "abrupt_571").mkdir()
    with pytest.raises(BagError, match="exists already"):
        make_event_bag("abrupt_571", tmp_path)


def test_readme_describes_every_bag_as_synthetic() -> None:
    text = (BAGS / "README.md").read_text()
    assert "SYNTHETIC" in text and "not plant data" in text.lower()
    for name in EVENT_BAGS:
        assert name in text
    assert "python -m hrsg_bringup.tools.make_bags" in text
