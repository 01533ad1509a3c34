"""Helper process for the ROS tests: publish msg_samples.sample(topic, k) on every sample topic.

    python tests/ros/pub_samples.py --first 0 --count 5 [--period-s 0.02] [--batches 2 --pause-s 1]
    python tests/ros/pub_samples.py --set roundtrip --first 7 --count 1

``--set recorder`` (default): msg_samples.SAMPLE_TOPICS with sample(topic, k); ``--set
roundtrip``: msg_samples.ROUNDTRIP_TOPICS (one per hrsg_msgs type) with fill(cls, k).

Waits until every topic has a subscriber, publishes, waits until every message is acknowledged
(reliable QoS), prints ``publisher: acked first=F count=N`` per batch, and exits 0 (3 if a
subscriber never appeared, 4 if messages were not acknowledged in time).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rclpy  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from msg_samples import ROUNDTRIP_TOPICS, SAMPLE_TOPICS, fill, message_class, sample  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--count", type=int, default=5)
    parser.add_argument("--period-s", type=float, default=0.02)
    parser.add_argument("--batches", type=int, default=1)
    parser.add_argument("--pause-s", type=float, default=0.0)
    parser.add_argument("--wait-s", type=float, default=30.0)
    parser.add_argument("--set", choices=("recorder", "roundtrip"), default="recorder")
    args = parser.parse_args()
    topic_types = SAMPLE_TOPICS if args.set == "recorder" else ROUNDTRIP_TOPICS

    def make(topic: str, k: int) -> object:
        if args.set == "recorder":
            return sample(topic, k)
        return fill(message_class(topic_types[topic]), k)

    rclpy.init()
    node = rclpy.create_node("hrsg_test_publisher")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    pubs = {t: node.create_publisher(message_class(typ), t, qos) for t, typ in topic_types.items()}
    deadline = time.monotonic() + args.wait_s
    while any(node.count_subscribers(t) < 1 for t in pubs):
        if time.monotonic() > deadline:
            missing = [t for t in pubs if node.count_subscribers(t) < 1]
            print(f"publisher: no subscriber on {missing}", flush=True)
            return 3
        rclpy.spin_once(node, timeout_sec=0.05)
    # matched in the graph; give the DDS readers a moment to match the writers too
    for pub in pubs.values():
        while pub.get_subscription_count() < 1:
            rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.3)
    first = args.first
    for batch in range(args.batches):
        for k in range(first, first + args.count):
            for topic, pub in pubs.items():
                pub.publish(make(topic, k))
            time.sleep(args.period_s)
        for topic, pub in pubs.items():
            if not pub.wait_for_all_acked(Duration(seconds=10)):
                print(f"publisher: {topic} not acknowledged", flush=True)
                return 4
        print(f"publisher: acked first={first} count={args.count}", flush=True)
        first += args.count
        if batch + 1 < args.batches:
            time.sleep(args.pause_s)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
