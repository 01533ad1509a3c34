"""The start gate: link reports, required subscribers and the ONE start-readiness check.

A data source (the plant, the replay player) publishes nothing before its ``~/start`` service
(std_srvs/Trigger) is called and :meth:`StartGate.unmatched` is empty: every node listed in
``start_subscribers`` is a discovered subscriber of its topic, each of the source's publishers
has matched as many subscriptions as the graph shows subscribers (/hrsg/measurement: at least
one), and each listed input subscription has a matched publisher. Every publisher reports its
matched counts on /diagnostics (:class:`LinkReporter`); the session waits for them
(:func:`missing_endpoints`) before it calls the start service.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from hrsg_core.config import ConfigError
from hrsg_core.names import DIAG_LINKS_SUFFIX, TOPIC_DIAGNOSTICS, TOPIC_MEASUREMENT
from hrsg_ros.qos import diagnostics_qos


def parse_required_subscribers(text: str) -> dict[str, set[str]]:
    """``"/hrsg/truth=a,b;/clock=c"`` -> ``{"/hrsg/truth": {"a", "b"}, "/clock": {"c"}}``.

    The plant's ``start_subscribers`` parameter ("" = none).
    """
    out: dict[str, set[str]] = {}
    for item in filter(None, (part.strip() for part in text.split(";"))):
        topic, sep, nodes = item.partition("=")
        if not sep or not topic.startswith("/"):
            raise ConfigError("start_subscribers", item, "expected /topic=node[,node...]")
        out.setdefault(topic, set()).update(n for n in nodes.split(",") if n)
    return out


def format_required_subscribers(required: dict[str, set[str]]) -> str:
    """Inverse of :func:`parse_required_subscribers` (sorted)."""
    return ";".join(f"{topic}={','.join(sorted(nodes))}"
                    for topic, nodes in sorted(required.items()) if nodes)


class LinkReporter:
    """Publishes on /diagnostics how many subscriptions each of a node's publishers has matched.

    Status ``<node>: links``, one key/value per topic (value: the matched count), sent whenever
    a count changes (checked every 0.1 s on a steady timer). ``counts`` overrides what is
    counted (the recorder reports its subscriptions' matched publishers).
    """

    def __init__(self, node: Node, publishers: Mapping[str, Any], diagnostics: Any | None = None,
                 counts: Callable[[], dict[str, int]] | None = None,
                 message: str = "matched subscriptions per topic") -> None:
        self._node = node
        self._publishers = dict(publishers)
        self._counts = counts
        self._message = message
        self._diag = diagnostics if diagnostics is not None else node.create_publisher(
            DiagnosticArray, TOPIC_DIAGNOSTICS, diagnostics_qos())
        self._last: dict[str, int] | None = None
        self._timer = node.create_timer(0.1, self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def counts(self) -> dict[str, int]:
        """Matched subscriptions per published topic (or ``counts()``), now."""
        if self._counts is not None:
            return self._counts()
        return {topic: pub.get_subscription_count() for topic, pub in self._publishers.items()}

    def check(self) -> None:
        """Publish the counts if they changed since the last report."""
        counts = self.counts()
        if counts == self._last:
            return
        self._last = counts
        status = DiagnosticStatus(level=DiagnosticStatus.OK,
                                  name=self._node.get_name() + DIAG_LINKS_SUFFIX,
                                  message=self._message)
        status.values = [KeyValue(key=t, value=str(n)) for t, n in counts.items()]
        self._diag.publish(DiagnosticArray(status=[status]))


def parse_links(status: Any) -> tuple[str, dict[str, int]] | None:
    """``(node, {topic: matched})`` of a link status, None for any other DiagnosticStatus."""
    if not status.name.endswith(DIAG_LINKS_SUFFIX):
        return None
    try:
        counts = {kv.key: int(kv.value) for kv in status.values}
    except ValueError:
        return None
    return status.name[:-len(DIAG_LINKS_SUFFIX)], counts


def take_links(array: Any, links: dict[str, dict[str, int]]) -> list[Any]:
    """Store the link reports of a DiagnosticArray in ``links`` (node -> topic -> matched
    count, :func:`parse_links`; a newer report of a node replaces its last one) and return the
    array's other statuses, in order."""
    rest = []
    for status in array.status:
        parsed = parse_links(status)
        if parsed is None:
            rest.append(status)
        else:
            links[parsed[0]] = parsed[1]
    return rest


class StartGate:
    """The ``~/start`` service of a data source and its readiness check.

    ``publishers``: topic -> publisher of the source; ``required``: topic -> subscriber node
    names that must be discovered (:func:`parse_required_subscribers`); ``inputs``: the
    subscriptions that need a matched publisher. ``start()`` starts the source and returns the
    reply text; ``state()`` is the source's run state (only ``waiting`` can start);
    ``active()`` is False while the node is not in the lifecycle state ``active``.
    """

    def __init__(self, node: Node, publishers: Mapping[str, Any], required: Mapping[str, set[str]],
                 inputs: Sequence[Any], start: Callable[[], str], state: Callable[[], str],
                 active: Callable[[], bool]) -> None:
        self._node = node
        self._publishers = dict(publishers)
        self._required = {t: set(n) for t, n in required.items()}
        self._inputs = list(inputs)
        self._start = start
        self._state = state
        self._active = active
        self.service = node.create_service(Trigger, "~/start", self._on_start)

    def unmatched(self) -> list[str]:
        """Why the graph is not ready yet (empty when it is)."""
        why = []
        for topic, pub in self._publishers.items():
            seen_nodes = {i.node_name for i in self._node.get_subscriptions_info_by_topic(topic)}
            missing = sorted(self._required.get(topic, set()) - seen_nodes)
            if missing:
                why.append(f"{topic}: subscriber {', '.join(missing)} not discovered")
            # the publisher's resolved name: count_subscribers applies no remap rule
            matched = pub.get_subscription_count()
            seen = self._node.count_subscribers(pub.topic_name)
            need = max(seen, 1) if topic == TOPIC_MEASUREMENT else seen
            if matched < need:
                why.append(f"{topic}: {matched} of {need} subscribers matched")
        for sub in self._inputs:
            if sub.get_publisher_count() < 1:
                why.append(f"{sub.topic_name}: no publisher matched")
        return why

    def ready(self) -> bool:
        """True when the source may start now (active, waiting, nothing unmatched)."""
        return self._active() and self._state() == "waiting" and not self.unmatched()

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self._active():
            response.success, response.message = False, "not active (lifecycle)"
        elif self._state() != "waiting":
            response.success, response.message = True, f"already {self._state()}"
        else:
            why = self.unmatched()
            if why:
                response.success, response.message = False, "not connected: " + "; ".join(why)
            else:
                response.success, response.message = True, self._start()
        return response


#: The node name rmw reports for an endpoint whose participant has not announced its nodes
#: (yet): a process still starting, or a DDS participant that is no ROS node.
_NODE_NAME_UNKNOWN = "_NODE_NAME_UNKNOWN_"
_UNIDENTIFIED = "not identified yet: a process still starting, or a non-ROS DDS participant; "


def reader_unmatched(expected: Mapping[str, tuple[set[str], set[str]]],
                     links: Mapping[str, Mapping[str, int]], reader: str) -> list[str]:
    """Topics on which subscriber node ``reader`` (one that reports its subscriptions' matched
    publishers, as ``python -m hrsg_recorder.recorder --report-links``) has not yet matched every
    expected publisher. A volatile reader keeps nothing published before ITS side matched,
    so a recorder must be matched on its own side before the data flows. /diagnostics is
    not checked."""
    out: list[str] = []
    for topic, (pubs, subs) in expected.items():
        if topic == TOPIC_DIAGNOSTICS or reader not in subs:
            continue
        matched = links.get(reader, {}).get(topic)
        if matched is None or matched < len(pubs):
            out.append(f"{topic}: {reader} has matched "
                       f"{'no' if matched is None else matched} of {len(pubs)} publishers")
    return out


def missing_endpoints(node: Node, expected: Mapping[str, tuple[set[str], set[str]]],
                      links: Mapping[str, Mapping[str, int]],
                      skip_publishers: frozenset[str] = frozenset()) -> list[str]:
    """What a graph still lacks before its data may flow (empty when ready).

    ``expected`` maps topic -> (publisher node names, subscriber node names). An endpoint must
    be discovered by ``node``, and each publisher's link report (``links``: node -> topic ->
    matched subscriber count, from /diagnostics) must show all its subscribers matched.
    Publishers in ``skip_publishers`` are checked for discovery only; /diagnostics for
    discovery only. A publisher of a data topic (any but /diagnostics) from a node outside
    ``expected`` is reported too: its messages would mix into the run's.
    """
    out: list[str] = []
    for topic, (pubs, subs) in expected.items():
        have_p = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
        have_s = {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}
        out += [f"{topic}: no publisher {p}" for p in sorted(pubs - have_p)]
        out += [f"{topic}: no subscriber {s}" for s in sorted(subs - have_s)]
        if topic != TOPIC_DIAGNOSTICS:
            out += [f"{topic}: publisher {p} is not part of this run ("
                    + (_UNIDENTIFIED if p == _NODE_NAME_UNKNOWN else "")
                    + "another graph on this ROS domain? give each run its own ROS_DOMAIN_ID "
                    "or namespace)" for p in sorted(have_p - pubs)]
    for topic, (pubs, subs) in expected.items():
        if topic == TOPIC_DIAGNOSTICS:
            continue
        for name in sorted(pubs - skip_publishers):
            matched = links.get(name, {}).get(topic)
            if matched is None or matched < len(subs):
                out.append(f"{topic}: publisher {name} has matched "
                           f"{'no' if matched is None else matched} of {len(subs)} subscribers")
    return out


class SourceRun:
    """Run state of a data source node (plant, player): ``waiting`` -> ``running`` ->
    ``finished``, with the start and end of its loop on the steady clock.

    ``publish_status()``: the node's run-status publication, called at start and finish.
    """

    def __init__(self, node: Node, publish_status: Callable[[], None]) -> None:
        self._node = node
        self._publish_status = publish_status
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.state = "waiting"
        self.t_start_ns = 0
        self.t_end_ns = 0

    def start(self, first_step: Callable[[], None]) -> None:
        """Running from now: log, publish the status, then take ``first_step()``."""
        self.state = "running"
        self.t_start_ns = self.steady.now().nanoseconds
        self._node.get_logger().info("started")
        self._publish_status()
        first_step()

    def finish(self, last_step: Callable[[], None] | None = None) -> None:
        """The loop ends now; ``last_step()`` (if any), then finished and the status."""
        self.t_end_ns = self.steady.now().nanoseconds
        if last_step is not None:
            last_step()
        self.state = "finished"
        self._publish_status()

    def elapsed_s(self) -> float:
        """Steady seconds since the start."""
        return (self.steady.now().nanoseconds - self.t_start_ns) * 1e-9

    @property
    def wall_s(self) -> float:
        """Steady seconds from start to finish."""
        return (self.t_end_ns - self.t_start_ns) * 1e-9
