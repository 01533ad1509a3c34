"""Bag recorder: a subscriber in the graph that writes a rosbag2 (v9, MCAP) directory.

As a process::

    python -m hrsg_recorder.recorder --out DIR --all-hrsg
    python -m hrsg_recorder.recorder --out DIR --topics /hrsg/measurement /a:std_msgs/msg/Float64

As a class inside another rclpy process: ``BagRecorder(node, DIR, {topic: type}).start()``,
spin the node, then ``close()``.

Every topic is subscribed with ``raw=True`` (the CDR bytes written untouched), reliable unless
listed as best-effort; an incompatible publisher is reported on stderr. Chunks close at
``chunk_size_bytes`` or every ``chunk_period_s``, so a SIGKILL loses at most the last
``chunk_period_s`` (``python -m hrsg_bags recover DIR`` restores the rest). Options
``--custom-data KEY=VALUE``, ``--expect-samples N``, ``--managed``, ``--report-links``. The
process prints ``recorder: ready``, ``recorder: matched TOPIC publishers=N`` and, on
SIGINT/SIGTERM, ``recorder: closed DIR messages=N``; exit code 0 on a clean close.

Behaviour in full (QoS, times, channels, provenance, link reports): docs/method-notes.md,
"Bags", ``hrsg_recorder/recorder.py``.
"""
from __future__ import annotations

import argparse
import functools
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hrsg_bags import provenance
from hrsg_bags.schemas import (
    HRSG_TOPIC_TYPES,
    OfferedQos,
    TopicSpec,
    import_message_class,
    normalize_type_name,
)
from hrsg_bags.writer import DEFAULT_CHUNK_SIZE_BYTES, BagSummary, BagWriter
from hrsg_core import names
from hrsg_ros.entry import own_args, run_node
from hrsg_ros.gate import LinkReporter
from hrsg_ros.lifecycle import ShellNode

DEFAULT_CHUNK_PERIOD_S = 0.5
DEFAULT_DEPTH = 1000


def _say(text: str, err: bool = False) -> None:
    stream = sys.stderr if err else sys.stdout
    print(f"recorder: {text}", file=stream, flush=True)


class BagRecorder:
    """Records topics of the node's graph into a new bag directory.

    Args:
        node: the rclpy node to create subscriptions on (any clock; the flush timer uses the
            steady clock).
        bag_dir: the bag directory to create (must not exist).
        topics: topic name -> message type (``pkg/msg/Type``).
        chunk_size_bytes: an MCAP chunk is closed when it grows past this size.
        chunk_period_s: and at least this often while messages arrive.
        depth: subscription history depth (keep-last).
        best_effort_topics: topics subscribed best-effort (for best-effort-only publishers).
        log: where status lines go (default: ``recorder: ...`` on stdout/stderr).
    """

    def __init__(self, node: Any, bag_dir: str | Path, topics: Mapping[str, str], *,
                 chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 chunk_period_s: float = DEFAULT_CHUNK_PERIOD_S, depth: int = DEFAULT_DEPTH,
                 best_effort_topics: Sequence[str] = (), compression: str = "none",
                 log: Callable[[str, bool], None] = _say,
                 custom_data: Mapping[str, str] | None = None) -> None:
        if not topics:
            raise ValueError("no topics to record")
        if chunk_period_s <= 0:
            raise ValueError(f"chunk_period_s={chunk_period_s} must be > 0")
        self._node = node
        self._topics = {name: normalize_type_name(t) for name, t in topics.items()}
        self._classes = {name: import_message_class(t) for name, t in self._topics.items()}
        self._best_effort = set(best_effort_topics)
        self._depth = int(depth)
        self._chunk_period_s = float(chunk_period_s)
        self._log = log
        self._writer = BagWriter(bag_dir, chunk_size_bytes=chunk_size_bytes,
                                 compression=compression, custom_data=custom_data)
        self.bag_dir = self._writer.bag_dir
        self._subscriptions: dict[str, Any] = {}
        self._matched: set[str] = set()
        self._timer: Any = None
        self._last_flush = time.monotonic()
        self._pending = False
        self._lock = threading.Lock()
        self._closed = False

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        """Create every subscription and the chunk timer. After this, the recorder is ready."""
        for topic, cls in self._classes.items():
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                reliability=(ReliabilityPolicy.BEST_EFFORT if topic in self._best_effort
                             else ReliabilityPolicy.RELIABLE),
                durability=DurabilityPolicy.VOLATILE)
            events = SubscriptionEventCallbacks(
                incompatible_qos=functools.partial(self._on_incompatible_qos, topic))
            self._subscriptions[topic] = self._node.create_subscription(
                cls, topic, lambda data, info, t=topic: self._on_message(t, data, info), qos,
                raw=True, event_callbacks=events)
        self._timer = self._node.create_timer(min(self._chunk_period_s, 0.1), self._on_timer,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def topics(self) -> dict[str, str]:
        """Recorded topic -> type."""
        return dict(self._topics)

    def matched_publishers(self) -> dict[str, int]:
        """Per topic, how many publishers the recorder's subscription has MATCHED (reader side)."""
        return {t: sub.get_publisher_count() for t, sub in self._subscriptions.items()}

    def message_counts(self) -> dict[str, int]:
        """Per topic, messages written so far (topics without any message: 0)."""
        counts = self._writer.topic_counts()
        return {t: counts.get(t, 0) for t in self._topics}

    def mark_interrupted(self, by: str) -> None:
        """Record in the bag's custom_data that ``by`` (e.g. ``SIGINT``) cut it short, with the
        /hrsg/measurement messages it holds and the stamp of the last
        (:func:`hrsg_bags.provenance.interruption`)."""
        topic = names.TOPIC_MEASUREMENT
        samples = self._writer.topic_counts().get(topic, 0)
        self._writer.update_custom_data(provenance.interruption(
            by, samples, self._writer.last_publish_time_ns(topic)))

    def close(self) -> BagSummary:
        """Destroy subscriptions and timer, then close the bag (summary + metadata.yaml)."""
        with self._lock:
            if self._closed:
                raise RuntimeError(f"recorder for {self.bag_dir} is closed already")
            self._closed = True
        for sub in self._subscriptions.values():
            self._node.destroy_subscription(sub)
        self._subscriptions.clear()
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        for topic, type_name in self._topics.items():
            if not self._writer.has_topic(topic):
                self._writer.add_topic(self._spec(topic, type_name))
        return self._writer.close()

    # -- callbacks --------------------------------------------------------------------------
    def _spec(self, topic: str, type_name: str) -> TopicSpec:
        infos = self._node.get_publishers_info_by_topic(topic)
        offered = [OfferedQos.from_rclpy(i.qos_profile) for i in infos
                   if i.topic_type == type_name]
        type_hash = None
        for info in infos:
            h = getattr(info, "topic_type_hash", None)
            if info.topic_type == type_name and h is not None and getattr(h, "version", -1) == 1:
                type_hash = str(h)
                break
        spec = TopicSpec.local(topic, type_name, offered, type_hash=type_hash)
        local = TopicSpec.local(topic, type_name).type_hash
        if spec.type_hash != local:
            self._log(f"WARNING {topic}: publisher type hash {spec.type_hash} differs from the "
                      f"installed {type_name} ({local}); the bag stores the publisher's", True)
        return spec

    def _on_incompatible_qos(self, topic: str, info: Any) -> None:
        self._log(f"WARNING incompatible QoS on {topic}: a publisher cannot be matched "
                  f"(last policy kind {info.last_policy_kind}); its messages are NOT "
                  "recorded (best-effort publisher? use --best-effort)", True)

    def _on_message(self, topic: str, data: bytes, info: Mapping[str, Any]) -> None:
        if self._closed:
            return
        if not self._writer.has_topic(topic):
            self._writer.add_topic(self._spec(topic, self._topics[topic]))
        received = int(info.get("received_timestamp") or 0) or time.time_ns()
        seq = int(info.get("publication_sequence_number") or 0)
        self._writer.write(topic, data, received, sequence=seq)
        self._pending = True

    def _on_timer(self) -> None:
        if self._closed:
            return
        for topic in self._topics:
            if topic not in self._matched:
                n = self._node.count_publishers(self._subscriptions[topic].topic_name)
                if n > 0:
                    self._matched.add(topic)
                    self._log(f"matched {topic} publishers={n}", False)
        now = time.monotonic()
        if self._pending and now - self._last_flush >= self._chunk_period_s:
            self._writer.flush_chunk()
            self._pending = False
            self._last_flush = now


def command(out: str | Path, topics: Sequence[str], *,
            custom_data: Mapping[str, str] | None = None, expected_samples: int | None = None,
            report_links: bool = True) -> list[str]:
    """The command line of a recorder child a session manages (``--managed``, node name
    :data:`hrsg_core.names.NODE_RECORDER`): bag ``out``, ``topics``, provenance
    ``custom_data``, ``expected_samples`` (:func:`hrsg_bags.provenance.recorder_args`) and,
    with ``report_links``, its matched publishers on /diagnostics."""
    return [sys.executable, "-m", "hrsg_recorder.recorder", "--out", str(out),
            "--node-name", names.NODE_RECORDER, "--managed",
            *(["--report-links"] if report_links else []),
            *provenance.recorder_args(custom_data or {}, expected_samples), "--topics", *topics]


def parse_topics(entries: Sequence[str], all_hrsg: bool) -> tuple[dict[str, str], list[str]]:
    """``/a`` or ``/a:pkg/msg/Type`` entries -> (known topic -> type, topics needing discovery)."""
    topics: dict[str, str] = dict(HRSG_TOPIC_TYPES) if all_hrsg else {}
    unknown: list[str] = []
    for entry in entries:
        name, sep, typ = entry.partition(":")
        if not name.startswith("/"):
            raise ValueError(f"topic {name!r} must be absolute (start with /)")
        if sep:
            topics[name] = normalize_type_name(typ)
        elif name in HRSG_TOPIC_TYPES:
            topics[name] = HRSG_TOPIC_TYPES[name]
        elif name not in topics:
            unknown.append(name)
    return topics, unknown


class RecorderNode(ShellNode):
    """The recorder process's managed lifecycle node (``hrsg_ros.lifecycle.ShellNode``).

    ``configure``: resolve the types of topics given without one (graph discovery, up to
    ``--discover-timeout-s``), create the bag and subscribe; ``activate``: print
    ``recorder: ready``; ``cleanup``/``shutdown``: close the bag (after :attr:`drain_s` of
    callbacks served once the stop signal arrived) and print ``recorder: closed``.
    """

    #: seconds of pending messages drained after SIGINT/SIGTERM, before the bag is closed
    drain_s = 0.5

    def __init__(self, args: argparse.Namespace, topics: dict[str, str],
                 unknown: list[str]) -> None:
        super().__init__(args.node_name)
        self._args = args
        self._topics = dict(topics)
        self._unknown = list(unknown)
        self.recorder: BagRecorder | None = None
        self._links: Any = None

    def configure(self) -> None:
        """Discover missing types, open the bag, subscribe (module docstring)."""
        a = self._args
        deadline = time.monotonic() + a.discover_timeout_s
        while self._unknown:
            known = dict(self.get_topic_names_and_types())
            for name in [n for n in self._unknown if known.get(n)]:
                self._topics[name] = known[name][0]
                self._unknown.remove(name)
            if self._unknown and time.monotonic() > deadline:
                raise ValueError(f"no type for {self._unknown} after {a.discover_timeout_s} s; "
                                 "give /name:pkg/msg/Type")
            time.sleep(0.1)
        self.recorder = BagRecorder(self, a.out, self._topics, chunk_size_bytes=a.chunk_size_bytes,
                                    chunk_period_s=a.chunk_period_s, depth=a.depth,
                                    best_effort_topics=a.best_effort, compression=a.compression,
                                    custom_data=provenance.parse_custom_data(a.custom_data))
        self.recorder.start()
        if a.report_links:
            self._links = LinkReporter(self, {}, counts=self.recorder.matched_publishers,
                                       message="matched publishers per recorded topic")

    def activate(self) -> None:
        """Announce readiness (every subscription exists)."""
        assert self.recorder is not None
        _say(f"recording {len(self._topics)} topics to {self.recorder.bag_dir}: "
             f"{' '.join(sorted(self._topics))}")
        _say("ready")

    def release(self) -> None:
        """Close the bag (summary + metadata.yaml)."""
        if self.recorder is None:
            return
        recorder, self.recorder = self.recorder, None
        if self._links is not None:
            self._links.check()
        samples = recorder.message_counts().get(names.TOPIC_MEASUREMENT, 0)
        if provenance.stop_is_interruption(samples, self._args.expect_samples):
            recorder.mark_interrupted(provenance.BY_STOP)
        summary = recorder.close()
        _say(f"closed {summary.bag_dir} messages={summary.message_count}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m hrsg_recorder.recorder`` (``--managed``: wait for the lifecycle
    manager; default: configure and activate at once)."""


    all_args = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m hrsg_recorder.recorder",
                                     description="record topics into a rosbag2 (MCAP) directory")
    parser.add_argument("--out", required=True, help="bag directory to create (must not exist)")
    parser.add_argument("--topics", nargs="*", default=[],
                        help="topics, /name or /name:pkg/msg/Type (hrsg topics need no type)")
    parser.add_argument("--all-hrsg", action="store_true",
                        help="record every topic of docs/CONTRACTS.md")
    parser.add_argument("--best-effort", nargs="*", default=[],
                        help="topics to subscribe best-effort")
    parser.add_argument("--chunk-size-bytes", type=int, default=DEFAULT_CHUNK_SIZE_BYTES)
    parser.add_argument("--chunk-period-s", type=float, default=DEFAULT_CHUNK_PERIOD_S)
    parser.add_argument("--depth", type=int, default=DEFAULT_DEPTH)
    parser.add_argument("--compression", choices=("none", "lz4"), default="none")
    parser.add_argument("--discover-timeout-s", type=float, default=10.0,
                        help="how long to wait for the type of a topic given without one")
    parser.add_argument("--node-name", default=names.NODE_RECORDER)
    parser.add_argument("--custom-data", nargs="*", default=[], metavar="KEY=VALUE",
                        help="custom_data entries of the bag's metadata.yaml (provenance)")
    parser.add_argument("--expect-samples", type=int, default=None, metavar="N",
                        help="a recording stopped with fewer /hrsg/measurement messages than N "
                             "is marked interrupted (default: every stop is)")
    parser.add_argument("--report-links", action="store_true",
                        help="publish the subscriptions' matched publisher counts on /diagnostics "
                             "(status '<node>: links')")
    parser.add_argument("--managed", action="store_true",
                        help="a lifecycle manager configures and activates the recorder")
    args = parser.parse_args(own_args(all_args))

    try:
        topics, unknown = parse_topics(args.topics, args.all_hrsg)
        provenance.parse_custom_data(args.custom_data)
    except ValueError as exc:
        _say(f"error: {exc}", True)
        return 2
    if not topics and not unknown:
        _say("error: nothing to record (give --topics and/or --all-hrsg)", True)
        return 2
    if Path(args.out).exists():
        _say(f"error: {args.out} exists already; a bag is never overwritten", True)
        return 2
    # SingleThreadedExecutor: the raw callbacks take the message info (reception time,
    # sequence number), which rclpy's events executor does not deliver
    return run_node(lambda: RecorderNode(args, topics, unknown), [names.NODE_RECORDER, *all_args],
                    autostart=not args.managed, executor_factory=SingleThreadedExecutor)


if __name__ == "__main__":
    sys.exit(main())
