"""Provenance follows the data (hrsg_bags.provenance): a recovered bag is marked interrupted and
keeps what its metadata.yaml said; a bag re-recorded by ``hrsg replay --record`` carries its
source's synthetic label and interruption. All data synthetic (the simulator's)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from hrsg_bags import provenance as prov
from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import read_bag_mcap
from hrsg_bags.recover import recover
from hrsg_bags.schemas import TopicSpec
from hrsg_bags.writer import BagWriter
from hrsg_core.signals import SOURCE_DCS_LOG
from hrsg_msgs.msg import PlantMeasurement
from hrsg_recorder.offline import write_bag

SECOND = 1_000_000_000


def _measurement(k: int) -> PlantMeasurement:
    m = PlantMeasurement()
    m.header.stamp.sec = 10 + k
    m.sample_index = k
    m.t_s = 10.0 + k
    m.dt_s = 1.0
    return m


def test_derived_never_calls_synthetic_data_plant_data() -> None:
    plant = prov.derived(None, synthetic=False)
    assert plant == {prov.SYNTHETIC: "false", prov.DATA: "plant data"}
    by_flag = prov.derived(None, synthetic=True)
    by_label = prov.derived({prov.SYNTHETIC: "TRUE", prov.DATA: "SYNTHETIC reconstruction"},
                            synthetic=False)
    assert by_flag == {prov.SYNTHETIC: "true", prov.DATA: "SYNTHETIC data"}
    assert by_label == {prov.SYNTHETIC: "true", prov.DATA: "SYNTHETIC reconstruction"}
    cut = prov.interruption("SIGINT", 12, 21 * SECOND)
    assert cut == {prov.INTERRUPTED: "true", prov.INTERRUPTED_BY: "SIGINT",
                   prov.INTERRUPTED_SAMPLES: "12", prov.INTERRUPTED_LAST_TIME: "21.0"}
    assert prov.derived(cut, synthetic=True) == {**by_flag, **cut}
    assert prov.stop_is_interruption(11, 12) and not prov.stop_is_interruption(12, 12)
    assert prov.stop_is_interruption(12, None)
    assert prov.parse_custom_data(["a=b=c", "d="]) == {"a": "b=c", "d": ""}
    with pytest.raises(ValueError, match="'nokey' is not KEY=VALUE"):
        prov.parse_custom_data(["nokey"])
    args = prov.recorder_args({"hrsg_synthetic": "true"}, 5)
    assert args == ["--custom-data", "hrsg_synthetic=true", "--expect-samples", "5"]


def test_recovered_killed_writer_is_marked_interrupted(tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message

    bag = tmp_path / "k"
    w = BagWriter(bag, chunk_size_bytes=10_000_000, custom_data={"hrsg_synthetic": "true"})
    w.add_topic(TopicSpec.local("/hrsg/measurement", "hrsg_msgs/msg/PlantMeasurement"))
    for k in range(7):
        w.write("/hrsg/measurement", serialize_message(_measurement(k)), 100 + k)
    w.flush_chunk()
    w.write("/hrsg/measurement", serialize_message(_measurement(7)), 107)
    snapshot = (bag / "k_0.mcap").read_bytes()             # what a SIGKILL leaves on disk
    w.abort()
    (bag / "k_0.mcap").write_bytes(snapshot)
    recover(bag)
    custom = read_metadata(bag)["custom_data"]
    assert custom[prov.RECOVERED] == "true"
    assert custom[prov.INTERRUPTED] == "true"
    assert custom[prov.INTERRUPTED_BY] == prov.BY_RECOVERY
    assert custom[prov.INTERRUPTED_SAMPLES] == "7"
    assert custom[prov.INTERRUPTED_LAST_TIME] == "16.0"   # stamp of sample 6 (t = 10 + 6 s)


def test_recovered_cut_copy_keeps_its_metadata_provenance(tmp_path: Path) -> None:
    bag = tmp_path / "c"
    write_bag(bag, {"/hrsg/measurement": [_measurement(k) for k in range(40)]},
                   chunk_size_bytes=600,
                   custom_data={"hrsg_synthetic": "true", "hrsg_scenario": "abrupt_571"})
    mcap = bag / "c_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-200])             # cut inside the summary section
    with pytest.raises(BagError, match="truncated MCAP"):
        read_bag_mcap(bag)
    report = recover(bag)
    custom = read_metadata(bag)["custom_data"]
    assert custom["hrsg_synthetic"] == "true" and custom["hrsg_scenario"] == "abrupt_571"
    assert custom[prov.INTERRUPTED] == "true"
    assert custom[prov.INTERRUPTED_SAMPLES] == str(report.messages_recovered)
    assert 0 < report.messages_recovered <= 40


def _closed_loop_bag(bag: Path, custom: dict[str, str], plant_sourced: bool = False) -> int:
    from hrsg_bringup.tools.make_bags import record_closed_loop, write_signals_bag
    from hrsg_plant_sim.scenario import load_scenario

    rec = record_closed_loop(load_scenario("short_test", ["duration_s=40", "warmup_s=0"]))
    samples = rec.samples
    if plant_sourced:
        samples = [replace(s, meas=replace(s.meas, source=SOURCE_DCS_LOG)) for s in samples]
    write_signals_bag(bag, samples, rec.closing_truth, custom)
    return len(samples)


@pytest.mark.parametrize("case", ["interrupted_synthetic", "synthetic_by_samples", "plant"])
def test_replay_record_carries_the_source_provenance(case: str, tmp_path: Path) -> None:
    from hrsg_bringup.commands import replay as cmd_replay

    src = tmp_path / "src"
    cut = prov.interruption("SIGTERM", 40, 39 * SECOND)
    custom = {"interrupted_synthetic": {prov.SYNTHETIC: "true", prov.DATA: "SYNTHETIC run",
                                        **cut},
              "synthetic_by_samples": {}, "plant": {}}[case]
    n = _closed_loop_bag(src, custom, plant_sourced=case == "plant")
    out = tmp_path / "out"
    assert cmd_replay.run([str(src), "--in-process", "--nodes", "observer",
                           "--record", str(out)]) == 0
    got = read_metadata(out)["custom_data"]
    assert got[prov.NODES] == "observer" and got[prov.REPLAY_OF].startswith("bag src")
    if case == "plant":
        assert got[prov.SYNTHETIC] == "false" and got[prov.DATA] == "plant data"
    else:
        assert got[prov.SYNTHETIC] == "true" and "plant data" not in got[prov.DATA].lower()
    if case == "interrupted_synthetic":
        assert got[prov.DATA] == "SYNTHETIC run"
        assert {k: got[k] for k in prov.INTERRUPTION_KEYS} == cut
    else:
        assert prov.INTERRUPTED not in got
    assert len(read_bag_mcap(out, topics=["/hrsg/measurement"])["/hrsg/measurement"]) == n


def test_recorder_command_line_of_a_managed_child() -> None:
    import sys

    from hrsg_recorder import recorder

    argv = recorder.command("/tmp/b", ["/hrsg/measurement", "/clock"],
                            custom_data={"hrsg_synthetic": "true"}, expected_samples=7)
    assert argv[:3] == [sys.executable, "-m", "hrsg_recorder.recorder"]
    assert argv[3:] == ["--out", "/tmp/b", "--node-name", "hrsg_recorder", "--managed",
                        "--report-links", "--custom-data", "hrsg_synthetic=true",
                        "--expect-samples", "7", "--topics", "/hrsg/measurement", "/clock"]
    assert "--report-links" not in recorder.command("/tmp/b", ["/clock"], report_links=False)
