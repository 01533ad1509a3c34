"""Helper process for the message round-trip test: receive one message per hrsg_msgs type.

    python tests/ros/recv_samples.py [--timeout-s 30]

Subscribes to msg_samples.ROUNDTRIP_TOPICS, prints ``receiver: ready``, then for each topic the
first message as ``receiver: got TOPIC <json of ros_message_to_dict>``, and exits 0 once every
topic delivered (3 on timeout). Floats survive JSON exactly (repr round-trips).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from hrsg_bags.reader import ros_message_to_dict  # noqa: E402
from msg_samples import ROUNDTRIP_TOPICS, message_class  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--timeout-s", type=float, default=30.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("hrsg_test_receiver")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    got: dict[str, dict] = {}

    def on_msg(topic: str, msg: object) -> None:
        if topic not in got:
            got[topic] = ros_message_to_dict(msg)
            print(f"receiver: got {topic} {json.dumps(got[topic])}", flush=True)

    subs = [node.create_subscription(message_class(typ), t, lambda m, t=t: on_msg(t, m), qos)
            for t, typ in ROUNDTRIP_TOPICS.items()]
    print("receiver: ready", flush=True)
    deadline = time.monotonic() + args.timeout_s
    while len(got) < len(ROUNDTRIP_TOPICS):
        if time.monotonic() > deadline:
            missing = sorted(set(ROUNDTRIP_TOPICS) - set(got))
            print(f"receiver: timeout, missing {missing}", flush=True)
            return 3
        rclpy.spin_once(node, timeout_sec=0.05)
    del subs
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
