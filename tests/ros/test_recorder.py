"""The recorder as a process in a real graph: record, stop by signal, read back with both readers.

A publisher process publishes every hrsg_msgs type, /clock and /diagnostics at known values
(tests/ros/msg_samples.py); ``python -m hrsg_recorder.recorder --all-hrsg`` records them. The
bag is read back with rosbags (typestore from the bag's schemas) and with mcap + mcap_ros2,
and every field is compared with what was published. A SIGKILLed recorder's bag is recovered
with ``python -m hrsg_bags recover`` and read back up to its last complete chunk.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from hrsg_bags import provenance  # noqa: E402
from hrsg_bags.errors import BagError  # noqa: E402
from hrsg_bags.metadata import read_metadata  # noqa: E402
from hrsg_bags.reader import (  # noqa: E402
    mcap_channels,
    read_bag_mcap,
    read_bag_rosbags,
    readers_agree,
    ros_message_to_dict,
)
from hrsg_bags.recover import recover  # noqa: E402
from hrsg_bags.schemas import qos_profiles_from_yaml, type_description_hash  # noqa: E402
from msg_samples import SAMPLE_TOPICS, Proc, assert_same, ros_env, sample  # noqa: E402


@pytest.fixture(autouse=True)
def _reap_helper_processes():
    yield
    Proc.reap()


def _recorder(out: Path, env: dict[str, str], *extra: str) -> Proc:
    rec = Proc([sys.executable, "-m", "hrsg_recorder.recorder", "--out", str(out), "--all-hrsg",
                *extra], env)
    rec.wait_line("recorder: ready", 30)
    return rec


def _publisher(env: dict[str, str], *args: str) -> Proc:
    return Proc([sys.executable, str(HERE / "pub_samples.py"), *args], env)


def _stamp_ns(fields: dict[str, Any]) -> int:
    t = fields["header"]["stamp"] if "header" in fields else fields["clock"]
    return t["sec"] * 1_000_000_000 + t["nanosec"]


def _check_against_published(bag: Path, counts: dict[str, int] | None, t0_ns: int, t1_ns: int,
                             expect_prefix: bool = False) -> dict[str, int]:
    """Both readers return exactly the published messages (or a prefix of them) in order."""
    by_rosbags = read_bag_rosbags(bag)
    by_mcap = read_bag_mcap(bag)
    assert set(by_rosbags) == set(SAMPLE_TOPICS), sorted(by_rosbags)
    assert set(by_mcap) == set(SAMPLE_TOPICS), sorted(by_mcap)
    got: dict[str, int] = {}
    for topic in SAMPLE_TOPICS:
        a, b = by_rosbags[topic], by_mcap[topic]
        assert len(a) == len(b), topic
        if counts is not None and not expect_prefix:
            assert len(a) == counts[topic], f"{topic}: {len(a)} recorded, {counts[topic]} published"
        for k, (ra, rb) in enumerate(zip(a, b)):
            expected = ros_message_to_dict(sample(topic, k))
            assert_same(ra.fields, expected, f"rosbags {topic}[{k}]")
            assert_same(rb.fields, expected, f"mcap {topic}[{k}]")
            assert ra.log_time_ns == rb.log_time_ns
            assert t0_ns <= ra.log_time_ns <= t1_ns, "log time is the (wall-clock) receive time"
            assert rb.publish_time_ns == _stamp_ns(expected), "publish time is the header stamp"
        got[topic] = len(a)
    return got


def _check_metadata(bag: Path, counts: dict[str, int]) -> None:
    raw = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta = raw["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    files = meta["relative_file_paths"]
    assert len(files) == 1 and (bag / files[0]).is_file() and files[0].endswith(".mcap")
    assert meta["message_count"] == sum(counts.values())
    assert meta["files"][0]["message_count"] == meta["message_count"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == set(SAMPLE_TOPICS)
    channels = mcap_channels(bag)
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    for name, entry in topics.items():
        tm = entry["topic_metadata"]
        assert tm["type"] == SAMPLE_TOPICS[name]
        assert entry["message_count"] == counts[name]
        assert tm["serialization_format"] == "cdr"
        # version 9: a list of profiles, policies as names; our publisher offers reliable/volatile
        qos = tm["offered_qos_profiles"]
        assert isinstance(qos, list) and len(qos) == 1, qos
        assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
        assert qos[0]["liveliness"] == "automatic"
        assert set(qos[0]["deadline"]) == {"sec", "nsec"}
        # the type hash is rosidl's, and rosbags computes the same from the bag's own schema
        assert tm["type_description_hash"] == type_description_hash(tm["type"])
        ch = channels[name]
        assert ch["schema_name"] == tm["type"] and ch["schema_encoding"] == "ros2msg"
        assert ch["message_encoding"] == "cdr"
        assert ch["metadata"]["topic_type_hash"] == tm["type_description_hash"]
        assert qos_profiles_from_yaml(ch["metadata"]["offered_qos_profiles"]) == \
            qos_profiles_from_yaml(qos)
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(ch["schema_data"], tm["type"]))
        assert store.hash_rihs01(tm["type"]) == tm["type_description_hash"]


def test_recorder_records_every_type_and_closes_on_sigint(tmp_path: Path, domain: int) -> None:
    env = ros_env(domain)
    bag = tmp_path / "bag"
    t0 = time.time_ns()
    rec = _recorder(bag, env, "--chunk-size-bytes", "2048", "--expect-samples", "6",
                    "--custom-data", "hrsg_synthetic=true", "hrsg_note=a=b")
    pub = _publisher(env, "--count", "6")
    pub.wait_line("publisher: acked", 60)
    assert pub.wait(20) == 0
    rec.p.send_signal(signal.SIGINT)
    assert rec.wait(30) == 0, "\n".join(rec.all)
    t1 = time.time_ns()
    # every expected sample is in: a complete recording, with the provenance it was given
    assert read_metadata(bag)["custom_data"] == {"hrsg_synthetic": "true",
                                                      "hrsg_note": "a=b"}
    assert any(line.startswith("recorder: closed") for line in rec.all), rec.all
    assert any(line.startswith("recorder: matched /hrsg/measurement publishers=1")
               for line in rec.all), rec.all
    counts = {t: 6 for t in SAMPLE_TOPICS}
    _check_against_published(bag, counts, t0, t1)
    _check_metadata(bag, counts)
    ok, text = readers_agree(bag)
    assert ok, text


def test_recorder_closes_cleanly_on_sigterm_with_no_messages(tmp_path: Path, domain: int) -> None:
    env = ros_env(domain)
    bag = tmp_path / "bag"
    rec = _recorder(bag, env)
    rec.p.send_signal(signal.SIGTERM)
    assert rec.wait(30) == 0, "\n".join(rec.all)
    meta = read_metadata(bag)
    assert meta["message_count"] == 0
    # no --expect-samples: nobody said the recording was complete, so it is marked cut short
    assert meta["custom_data"] == provenance.interruption(provenance.BY_STOP, 0, None)
    names = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
    assert names == set(SAMPLE_TOPICS)
    assert all(t["message_count"] == 0 for t in meta["topics_with_message_count"])
    assert read_bag_rosbags(bag) == {t: [] for t in SAMPLE_TOPICS}
    assert read_bag_mcap(bag) == {t: [] for t in SAMPLE_TOPICS}


def test_recorder_stopped_before_the_expected_samples_marks_the_bag(tmp_path: Path,
                                                                   domain: int) -> None:
    env = ros_env(domain)
    bag = tmp_path / "bag"
    rec = _recorder(bag, env, "--expect-samples", "10", "--custom-data", "hrsg_synthetic=true")
    pub = _publisher(env, "--count", "6")
    pub.wait_line("publisher: acked", 60)
    assert pub.wait(20) == 0
    rec.p.send_signal(signal.SIGTERM)
    assert rec.wait(30) == 0, "\n".join(rec.all)
    last = ros_message_to_dict(sample("/hrsg/measurement", 5))["header"]["stamp"]
    last_ns = last["sec"] * 1_000_000_000 + last["nanosec"]
    assert read_metadata(bag)["custom_data"] == {
        "hrsg_synthetic": "true", **provenance.interruption(provenance.BY_STOP, 6, last_ns)}


def test_sigkilled_recorder_bag_recovers_to_last_complete_chunk(tmp_path: Path,
                                                                 domain: int) -> None:
    env = ros_env(domain)
    bag = tmp_path / "bag"
    t0 = time.time_ns()
    rec = _recorder(bag, env, "--chunk-period-s", "0.2", "--chunk-size-bytes", "1000000")
    # batch 1 (k = 0..4), pause > chunk period so it is on disk, batch 2 (k = 5..9), then kill
    pub = _publisher(env, "--count", "5", "--batches", "2", "--pause-s", "1.0",
                     "--period-s", "0.01")
    pub.wait_line("publisher: acked first=0", 60)
    pub.wait_line("publisher: acked first=5", 30)
    rec.p.send_signal(signal.SIGKILL)
    rec.wait(10)
    pub.wait(20)
    t1 = time.time_ns()
    assert not (bag / "metadata.yaml").exists(), "a killed recorder cannot have closed the bag"
    with pytest.raises(BagError, match="metadata.yaml not found"):
        read_bag_rosbags(bag)

    result = subprocess.run([sys.executable, "-m", "hrsg_bags", "recover", str(bag)],
                            capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "recovered" in result.stdout
    assert list(bag.glob("*.mcap.truncated")), "the truncated original is kept"
    # batch 1 was flushed (chunk period 0.2 s < 1 s pause): all of it is back; of batch 2 a
    # prefix per topic (what the last complete chunk held), never a gap or a damaged message.
    got = _check_against_published(bag, None, t0, t1, expect_prefix=True)
    assert all(n >= 5 for n in got.values()), got
    assert all(n <= 10 for n in got.values()), got
    meta = read_metadata(bag)
    assert meta["custom_data"]["hrsg_recovered"] == "true"
    assert meta["custom_data"]["hrsg_interrupted"] == "true"
    assert meta["message_count"] == sum(got.values())
    _check_metadata(bag, got)
    ok, text = readers_agree(bag)
    assert ok, text
    # recovering again is a no-op on a complete bag
    again = recover(bag)
    assert again.already_complete
