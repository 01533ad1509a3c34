"""hrsg_bags without a ROS graph: bag format, both readers, crash recovery."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosgraph_msgs.msg import Clock

from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import (
    messages,
    read_bag_mcap,
    read_bag_rosbags,
    readers_agree,
    ros_message_to_dict,
)
from hrsg_bags.recover import recover
from hrsg_bags.schemas import (
    OfferedQos,
    TopicSpec,
    interface_file,
    message_definition,
    qos_profiles_from_yaml,
    qos_profiles_to_yaml,
    stamp_field,
    type_description_hash,
)
from hrsg_bags.writer import BagWriter
from hrsg_msgs.msg import FaultEstimate, PlantMeasurement, ValveCommand
from hrsg_recorder.offline import write_bag


def _measurement(k: int) -> PlantMeasurement:
    m = PlantMeasurement()
    m.header.stamp.sec = 100 + k
    m.header.stamp.nanosec = 250_000_000
    m.header.frame_id = "hrsg"
    m.sample_index = k
    m.t_s = float(k)
    m.dt_s = 1.0
    m.x1_c = 540.0 + 0.1 * k
    m.d1_kg_s = 10.0
    m.valve_pos_kg_s = math.nan if k % 3 == 0 else 2.0 + k
    m.valve_pos_valid = k % 3 != 0
    m.source = PlantMeasurement.SOURCE_SIMULATOR
    return m


def _command(k: int) -> ValveCommand:
    c = ValveCommand()
    c.header.stamp.sec = 100 + k
    c.sample_index = k
    c.u_kg_s = 1.5 + k
    c.v_unclamped_kg_s = -3.0
    c.phi_hat_used = 0.25
    c.mode = "smc"
    c.saturated = bool(k % 2)
    return c


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def test_write_bag_reads_back_identically_with_both_readers(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    meas = [_measurement(k) for k in range(20)]
    cmds = [(5_000 + k, _command(k)) for k in range(20)]       # explicit log times
    clock = [Clock(clock=_measurement(k).header.stamp) for k in range(3)]
    summary = write_bag(bag, {"/hrsg/measurement": meas, "/hrsg/valve_command": cmds,
                                    "/clock": clock, "/hrsg/truth": []}, chunk_size_bytes=1024)
    assert summary.message_count == 43
    assert summary.topic_counts == {"/hrsg/measurement": 20, "/hrsg/valve_command": 20,
                                    "/clock": 3, "/hrsg/truth": 0}
    for read in (read_bag_rosbags, read_bag_mcap):
        got = read(bag)
        assert set(got) == {"/hrsg/measurement", "/hrsg/valve_command", "/clock", "/hrsg/truth"}
        assert got["/hrsg/truth"] == []
        for k, m in enumerate(got["/hrsg/measurement"]):
            assert _same(m.fields, ros_message_to_dict(meas[k]))
            assert m.log_time_ns == (100 + k) * 1_000_000_000 + 250_000_000   # default: stamp
        for k, m in enumerate(got["/hrsg/valve_command"]):
            assert _same(m.fields, ros_message_to_dict(cmds[k][1]))
            assert m.log_time_ns == 5_000 + k
        assert [m.fields["clock"]["sec"] for m in got["/clock"]] == [100, 101, 102]
    mc = read_bag_mcap(bag)
    # publish time = header stamp even where the log time was given explicitly
    assert [m.publish_time_ns for m in mc["/hrsg/valve_command"]] == \
        [(100 + k) * 1_000_000_000 for k in range(20)]
    with open(bag / "b_0.mcap", "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None and len(s.chunk_indexes) > 3, "small chunk size gives several chunks"
    ok, text = readers_agree(bag)
    assert ok, text

def test_messages_streams_a_window_of_topics_in_log_time_order(tmp_path: Path) -> None:
    bag = tmp_path / "b"
    meas = [_measurement(k) for k in range(30)]
    cmds = [((100 + k) * 1_000_000_000 + 500_000_000, _command(k)) for k in range(30)]
    write_bag(bag, {"/hrsg/measurement": meas, "/hrsg/valve_command": cmds},
              chunk_size_bytes=1024)
    everything = list(messages(bag))
    assert len(everything) == 60
    assert [m.log_time_ns for _, m in everything] == sorted(m.log_time_ns for _, m in everything)
    assert [t for t, _ in everything[:4]] == ["/hrsg/measurement", "/hrsg/valve_command"] * 2
    start, stop = 110 * 1_000_000_000, 119 * 1_000_000_000 + 250_000_000   # 10..18: stop excluded
    window = list(messages(bag, topics=["/hrsg/measurement"], start=start, stop=stop))
    assert [m.fields["sample_index"] for _, m in window] == list(range(10, 19))
    assert all(t == "/hrsg/measurement" and start <= m.log_time_ns < stop for t, m in window)
    assert _same(window[0][1].fields, ros_message_to_dict(meas[10]))
    whole = read_bag_mcap(bag)
    assert [m for t, m in everything if t == "/hrsg/valve_command"] == \
        whole["/hrsg/valve_command"]
    for bad in ({"start": -1}, {"stop": 1.5}, {"start": True}):
        with pytest.raises(ValueError, match="log time must be an int"):
            next(messages(bag, **bad))



def test_metadata_is_rosbag2_version_9_jazzy(tmp_path: Path) -> None:
    bag = tmp_path / "m"
    qos = OfferedQos(history="keep_last", depth=7, reliability="best_effort",
                           durability="transient_local", deadline_ns=1_500_000_000)
    write_bag(bag, {"/hrsg/measurement": [_measurement(0), _measurement(5)]},
                    qos={"/hrsg/measurement": [qos, OfferedQos()]},
                    custom_data={"scenario": "healthy"})
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy" and meta["custom_data"] == {"scenario": "healthy"}
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 100_250_000_000
    assert meta["duration"]["nanoseconds"] == 5_000_000_000
    assert meta["relative_file_paths"] == ["m_0.mcap"]
    tm = meta["topics_with_message_count"][0]["topic_metadata"]
    assert tm["type_description_hash"] == \
        "RIHS01_c46ae1ac7f4ee4c5be62e6eeca7ce2df9dd1af50dbf91e110c4320f6e6102bd6"   # schema 3
    first = tm["offered_qos_profiles"][0]
    assert first == {"history": "keep_last", "depth": 7, "reliability": "best_effort",
                     "durability": "transient_local", "deadline": {"sec": 1, "nsec": 500_000_000},
                     "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": "automatic",
                     "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
                     "avoid_ros_namespace_conventions": False}
    # rosbags parses the same profiles from metadata.yaml and the channel (its reader matches them)
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        conn = reader.connections[0]
        assert len(conn.ext.offered_qos_profiles) == 2
        assert conn.ext.offered_qos_profiles[0].depth == 7
        assert conn.digest == tm["type_description_hash"]
    # the MCAP carries the same metadata as a rosbag2 record, as Jazzy's plugin writes it
    with open(bag / "m_0.mcap", "rb") as f:
        records = list(make_reader(f).iter_metadata())
    assert [r.name for r in records] == ["rosbag2"]
    assert yaml.safe_load(records[0].metadata["serialized_metadata"]) == meta


def test_qos_yaml_round_trip_and_version_8_integers() -> None:
    profiles = (OfferedQos(), OfferedQos(history="keep_all", reliability="best_effort"))
    assert qos_profiles_from_yaml(qos_profiles_to_yaml(profiles)) == profiles
    assert qos_profiles_from_yaml("") == () and qos_profiles_to_yaml(()) == "[]"
    v8 = ("- history: 1\n  depth: 10\n  reliability: 2\n  durability: 1\n"
          "  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n"
          "  liveliness_lease_duration: {sec: 0, nsec: 0}\n"
          "  avoid_ros_namespace_conventions: false")
    (q,) = qos_profiles_from_yaml(v8)
    assert (q.history, q.reliability, q.durability, q.liveliness) == \
        ("keep_last", "best_effort", "transient_local", "automatic")


def test_message_definition_is_rosbag2_concatenation() -> None:
    text = message_definition("hrsg_msgs/msg/FaultEstimate")
    own = interface_file("hrsg_msgs/msg/FaultEstimate", ".msg").read_text()
    header = interface_file("std_msgs/msg/Header", ".msg").read_text()
    time_msg = interface_file("builtin_interfaces/msg/Time", ".msg").read_text()
    sep = "=" * 80
    assert text == (own + f"\n{sep}\nMSG: std_msgs/Header\n" + header
                    + f"\n{sep}\nMSG: builtin_interfaces/Time\n" + time_msg)
    assert stamp_field(text) == "header"
    assert stamp_field(message_definition("rosgraph_msgs/Clock")) == "time"
    with pytest.raises(BagError):
        message_definition("hrsg_msgs/msg/NoSuchType")


@pytest.mark.parametrize("type_name", [
    "hrsg_msgs/msg/PlantMeasurement", "hrsg_msgs/msg/PlantTruth", "hrsg_msgs/msg/StateEstimate",
    "hrsg_msgs/msg/FaultEstimate", "hrsg_msgs/msg/ValveCommand", "rosgraph_msgs/msg/Clock",
    "diagnostic_msgs/msg/DiagnosticArray"])
def test_schema_hash_from_bag_text_matches_rosidl(type_name: str) -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name), type_name))
    assert store.hash_rihs01(type_name) == type_description_hash(type_name)


def test_readers_use_the_bags_own_schema(tmp_path: Path) -> None:
    """A type that is installed nowhere decodes from the schema stored in the bag."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    definition = "float64 temperature_c\nstring tag\nint32[] counts\n"
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(definition, "nowhere_msgs/msg/Reading"))
    cls = store.types["nowhere_msgs/msg/Reading"]
    spec = TopicSpec("/r", "nowhere_msgs/msg/Reading", definition, "RIHS01_" + "0" * 64)
    import numpy as np

    with BagWriter(tmp_path / "c") as w:
        w.add_topic(spec)
        for k in range(3):
            raw = store.serialize_cdr(cls(temperature_c=500.5 + k, tag=f"TI-{k}",
                                          counts=np.array([k, -k], dtype=np.int32)),
                                      "nowhere_msgs/msg/Reading")
            w.write("/r", raw, 10 + k)
    for read in (read_bag_rosbags, read_bag_mcap):
        got = read(tmp_path / "c")["/r"]
        assert [m.fields for m in got] == [
            {"temperature_c": 500.5 + k, "tag": f"TI-{k}", "counts": [k, -k]} for k in range(3)]
        assert [m.log_time_ns for m in got] == [10, 11, 12]


def _write_reference(bag: Path, n: int, chunk_size: int) -> list[FaultEstimate]:
    msgs = []
    for k in range(n):
        f = FaultEstimate()
        f.header.stamp.sec = 1000 + k
        f.sample_index = k
        f.phi_hat = 0.01 * k
        f.confidence = 0.5
        f.learning_active = bool(k % 2)
        f.loss = math.nan if k % 4 == 0 else 1e-3 * k
        f.excitation_kg_s = 2.0
        f.status = k % 4
        msgs.append(f)
    write_bag(bag, {"/hrsg/fault_estimate": msgs}, chunk_size_bytes=chunk_size)
    return msgs


def test_recover_truncated_file_keeps_every_complete_chunk(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    msgs = _write_reference(ref, 60, 700)
    data = (ref / "ref_0.mcap").read_bytes()
    with open(ref / "ref_0.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 5
    ends = sorted((c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in chunks)
    cuts = sorted({e for e, _ in ends} | {e - 1 for e, _ in ends} | {e + 7 for e, _ in ends}
                  | set(range(20, len(data), 211)) | {len(data) - 30})
    for i, cut in enumerate(cuts):
        bag = tmp_path / f"cut{i}"
        bag.mkdir()
        (bag / f"cut{i}_0.mcap").write_bytes(data[:cut])
        report = recover(bag)
        complete = [t for e, t in ends if e <= cut]
        expected = [m for m in msgs if complete and
                    m.header.stamp.sec * 1_000_000_000 <= complete[-1]]
        assert report.complete_chunks == len(complete), cut
        assert report.messages_recovered == len(expected), cut
        for read in (read_bag_rosbags, read_bag_mcap):
            got = read(bag).get("/hrsg/fault_estimate", [])
            assert len(got) == len(expected), (cut, read.__name__)
            for m, want in zip(got, expected):
                assert _same(m.fields, ros_message_to_dict(want))
        meta = read_metadata(bag)
        assert meta["message_count"] == len(expected)
        assert meta["custom_data"]["hrsg_recovered"] == "true"
        assert (bag / f"cut{i}_0.mcap.truncated").read_bytes() == data[:cut]
        if expected:
            tm = meta["topics_with_message_count"][0]["topic_metadata"]
            assert tm["type_description_hash"] == type_description_hash(tm["type"])
            assert tm["offered_qos_profiles"] == [OfferedQos().to_yaml_dict()]


def test_recover_killed_writer_up_to_last_flushed_chunk(tmp_path: Path) -> None:
    """A writer that died without close(): what flush_chunk() pushed is back, the rest is not."""
    from rclpy.serialization import serialize_message

    bag = tmp_path / "k"
    w = BagWriter(bag, chunk_size_bytes=10_000_000)
    w.add_topic(TopicSpec.local("/hrsg/measurement", "hrsg_msgs/msg/PlantMeasurement"))
    for k in range(7):
        w.write("/hrsg/measurement", serialize_message(_measurement(k)), 10 + k)
    w.flush_chunk()
    for k in range(7, 12):
        w.write("/hrsg/measurement", serialize_message(_measurement(k)), 10 + k)
    snapshot = (bag / "k_0.mcap").read_bytes()           # what a SIGKILL would leave on disk
    w.abort()
    (bag / "k_0.mcap").write_bytes(snapshot)
    with pytest.raises(BagError, match="metadata.yaml not found"):
        read_bag_rosbags(bag)
    report = recover(bag, keep_original=False)
    assert report.messages_recovered == 7 and report.complete_chunks == 1
    assert not list(bag.glob("*.truncated"))
    for read in (read_bag_rosbags, read_bag_mcap):
        got = read(bag)["/hrsg/measurement"]
        assert [m.fields["sample_index"] for m in got] == list(range(7))
        assert [m.log_time_ns for m in got] == list(range(10, 17))
    assert [m.publish_time_ns for m in read_bag_mcap(bag)["/hrsg/measurement"]] == \
        [(100 + k) * 1_000_000_000 + 250_000_000 for k in range(7)]


def test_chunks_closed_by_size_reach_the_disk_at_once(tmp_path: Path) -> None:
    """No flush_chunk() call: chunks the size limit closed are still on disk at a kill."""
    from rclpy.serialization import serialize_message

    bag = tmp_path / "s"
    w = BagWriter(bag, chunk_size_bytes=1500)
    w.add_topic(TopicSpec.local("/hrsg/measurement", "hrsg_msgs/msg/PlantMeasurement"))
    n = 40
    for k in range(n):
        w.write("/hrsg/measurement", serialize_message(_measurement(k)), 10 + k)
    snapshot = (bag / "s_0.mcap").read_bytes()           # the process "dies" here
    w.abort()
    (bag / "s_0.mcap").write_bytes(snapshot)
    report = recover(bag)
    assert report.complete_chunks >= 3
    assert 3 * 10 <= report.messages_recovered < n, report.text()
    for read in (read_bag_rosbags, read_bag_mcap):
        got = read(bag)["/hrsg/measurement"]
        assert [m.fields["sample_index"] for m in got] == list(range(report.messages_recovered))


def test_recover_stops_at_a_corrupt_chunk(tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    msgs = _write_reference(ref, 40, 700)
    with open(ref / "ref_0.mcap", "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    bad = bytearray((ref / "ref_0.mcap").read_bytes())
    victim = chunks[2]
    bad[victim.chunk_start_offset + victim.chunk_length - 10] ^= 0xFF   # inside chunk 3's data
    bag = tmp_path / "bad"
    bag.mkdir()
    (bag / "bad_0.mcap").write_bytes(bytes(bad))
    report = recover(bag)
    assert report.complete_chunks == 2
    assert "CRC" in report.stop_reason.upper() or "crc" in report.stop_reason
    end_ns = chunks[1].message_end_time
    expected = [m for m in msgs if m.header.stamp.sec * 1_000_000_000 <= end_ns]
    for read in (read_bag_rosbags, read_bag_mcap):
        assert len(read(bag)["/hrsg/fault_estimate"]) == len(expected)


def test_recover_leaves_complete_bags_and_rejects_non_mcap(tmp_path: Path) -> None:
    ref = tmp_path / "ok"
    _write_reference(ref, 5, 4096)
    before = (ref / "ok_0.mcap").read_bytes()
    assert recover(ref).already_complete
    assert (ref / "ok_0.mcap").read_bytes() == before
    forced = recover(ref, force=True)
    assert forced.messages_recovered == 5 and not forced.already_complete
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="not an MCAP"):
        recover(junk)
    with pytest.raises(BagError):
        recover(tmp_path / "missing")


def test_writer_refuses_to_overwrite_and_rejects_unknown_topics(tmp_path: Path) -> None:
    write_bag(tmp_path / "x", {"/hrsg/measurement": [_measurement(1)]})
    with pytest.raises(BagError, match="exists"):
        write_bag(tmp_path / "x", {"/hrsg/measurement": [_measurement(1)]})
    with pytest.raises(BagError, match="type unknown"):
        write_bag(tmp_path / "y", {"/not/known": []})
    with BagWriter(tmp_path / "z") as w:
        with pytest.raises(BagError, match="not added"):
            w.write("/hrsg/measurement", b"\x00\x01\x00\x00", 1)
    shutil.rmtree(tmp_path / "z")


def test_cli_recover_and_info(tmp_path: Path) -> None:
    import subprocess
    import sys

    ref = tmp_path / "cli"
    _write_reference(ref, 30, 600)
    data = (ref / "cli_0.mcap").read_bytes()
    (ref / "cli_0.mcap").write_bytes(data[: len(data) // 2])
    (ref / "metadata.yaml").unlink()
    out = subprocess.run([sys.executable, "-m", "hrsg_bags", "recover", str(ref)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout and "/hrsg/fault_estimate" in out.stdout
    info = subprocess.run([sys.executable, "-m", "hrsg_bags", "info", str(ref)],
                          capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    assert "readers agree" in info.stdout
