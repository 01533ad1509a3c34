"""Issue 2: every hrsg_msgs type crosses a process boundary with every field intact.

Two separate processes on loopback, with this test's own ROS_DOMAIN_ID: pub_samples.py
publishes each hrsg_msgs type with a non-default value in every field (msg_samples.fill walks
get_fields_and_field_types(), so a new field or a new .msg is covered without editing this
test), recv_samples.py receives them; every field is compared exactly.
"""
from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from hrsg_bags.reader import ros_message_to_dict  # noqa: E402
from msg_samples import (  # noqa: E402
    HRSG_MSG_TYPES,
    ROUNDTRIP_TOPICS,
    Proc,
    assert_same,
    fill,
    message_class,
    ros_env,
)

K = 7


@pytest.fixture(autouse=True)
def _reap_helper_processes():
    yield
    Proc.reap()


def _leaves(d: object, path: str = "") -> dict[str, object]:
    if isinstance(d, dict):
        out: dict[str, object] = {}
        for k, v in d.items():
            out.update(_leaves(v, f"{path}.{k}"))
        return out
    return {path: d}


def test_every_msg_file_is_built_and_covered() -> None:
    assert set(HRSG_MSG_TYPES) >= {"PlantMeasurement", "PlantTruth", "StateEstimate",
                                   "FaultEstimate", "ValveCommand"}
    module = importlib.import_module("hrsg_msgs.msg")
    for name in HRSG_MSG_TYPES:
        assert hasattr(module, name), f"hrsg_msgs/msg/{name}.msg is not built (colcon build)"


def test_samples_are_non_default_in_every_field() -> None:
    for typ in ROUNDTRIP_TOPICS.values():
        cls = message_class(typ)
        filled = _leaves(ros_message_to_dict(fill(cls, K)))
        default = _leaves(ros_message_to_dict(cls()))
        assert filled.keys() == default.keys()
        same = [p for p in filled if filled[p] == default[p]]
        assert not same, f"{typ}: fields left at their default: {same}"


def test_each_hrsg_msgs_type_round_trips_between_processes(domain: int) -> None:
    env = ros_env(domain)
    recv = Proc([sys.executable, str(HERE / "recv_samples.py"), "--timeout-s", "40"], env)
    recv.wait_line("receiver: ready", 30)
    pub = Proc([sys.executable, str(HERE / "pub_samples.py"), "--set", "roundtrip",
                "--first", str(K), "--count", "1"], env)
    assert recv.wait(60) == 0, "\n".join(recv.all)
    assert pub.wait(30) == 0, "\n".join(pub.all)
    received: dict[str, dict] = {}
    for line in recv.all:
        if line.startswith("receiver: got "):
            topic, payload = line[len("receiver: got "):].split(" ", 1)
            received[topic] = json.loads(payload)
    assert set(received) == set(ROUNDTRIP_TOPICS)
    for topic, typ in ROUNDTRIP_TOPICS.items():
        cls = message_class(typ)
        expected = ros_message_to_dict(fill(cls, K))
        assert set(received[topic]) == set(cls.get_fields_and_field_types())
        assert_same(received[topic], expected, typ)
