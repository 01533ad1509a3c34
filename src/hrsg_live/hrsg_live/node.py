"""The live view's node: every topic of the graph onto the Foxglove WebSocket, plus the derived
channels (:mod:`hrsg_live.derive`), read-only.

A managed lifecycle node (:class:`hrsg_ros.lifecycle.ShellNode`, name
:data:`hrsg_core.names.NODE_LIVE`), started by ``hrsg run|replay|gateway --live [HOST:]PORT``
(:func:`command`). ``configure``: parameters (:data:`PARAMETER_SPECS`), the setpoint schedule
of ``scenario`` (if given), one raw subscription per topic of
:data:`hrsg_bags.schemas.HRSG_TOPIC_TYPES` (RELIABLE, VOLATILE, KEEP_LAST ``depth``;
/diagnostics TRANSIENT_LOCAL), the server (:class:`hrsg_live.bridge.LiveBridge`) and a link
report of the subscriptions' matched publishers (``hrsg_live: links``), so a graph can wait
for the live view before its data flows. ``activate`` prints ``live: serving ws://HOST:PORT``.

Each message's CDR bytes go to the WebSocket untouched (log time: reception, wall clock ns);
measurement, truth, command (and the shadow recommendation), valve health and /diagnostics are
also decoded for the derived channels (:mod:`hrsg_live.decode`). The node publishes nothing
but /diagnostics: every ``status_period_s`` (steady clock) the status ``hrsg_live: live`` with
the bridge's counters (clients, messages forwarded, ``dropped_queue``, ``outbox_full_reports``;
WARN once anything was dropped or a client fell behind); it also re-sends the latest handover
and health records for clients that connected since. Nothing here waits on a client: a slow
client loses messages, the graph does not slow.
"""
from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hrsg_bags.schemas import HRSG_TOPIC_TYPES, import_message_class
from hrsg_core import names
from hrsg_core.schema import ParamSpec
from hrsg_live.address import LiveAddress
from hrsg_live.bridge import DEFAULT_BACKLOG, DEFAULT_QUEUE_SIZE, LiveBridge, now_ns
from hrsg_live.decode import make_decoders
from hrsg_live.derive import SCHEMAS, LiveDeriver
from hrsg_plant_sim.scenario import SampledProfile, load_scenario
from hrsg_ros import parameters as params
from hrsg_ros.entry import run_node
from hrsg_ros.lifecycle import ShellNode
from hrsg_ros.qos import diagnostics_qos

#: The live node's parameters (declared read-only with these ranges).
PARAMETER_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("host", "address the WebSocket server binds (127.0.0.1: this machine only)", str),
    ParamSpec("port", "TCP port of the WebSocket server", int, 1, 65535),
    ParamSpec("scenario", "scenario file or name whose setpoint schedule gives the control "
              "error (\"\": the setpoint of /hrsg/truth)", str),
    ParamSpec("depth", "KEEP_LAST depth of the subscriptions, messages", int, 1, 100000),
    ParamSpec("queue_size", "hand-over queue to the server, messages (oldest dropped when "
              "full)", int, 16, 10**6),
    ParamSpec("backlog", "outgoing messages buffered per client by foxglove-sdk (oldest dropped "
              "for a client that does not read)", int, 16, 10**6),
    ParamSpec("status_period_s", "period of the hrsg_live: live status on /diagnostics, s "
              "(steady clock)", float, 0.1, 60.0),
)
#: Module of the live node's process.
MODULE = "hrsg_live.node"


def command(address: LiveAddress, scenario: str = "", scenario_overrides: Sequence[str] = (),
            *, depth: int = 1000, queue_size: int = DEFAULT_QUEUE_SIZE,
            backlog: int = DEFAULT_BACKLOG, status_period_s: float = 1.0) -> list[str]:
    """The command line of a live node a session manages (parameters as ``-p`` arguments)."""
    values: dict[str, Any] = {"host": address.host, "port": address.port, "scenario": scenario,
                              "depth": depth, "queue_size": queue_size, "backlog": backlog,
                              "status_period_s": float(status_period_s)}
    argv = [sys.executable, "-m", MODULE, "--ros-args"]
    for key, value in values.items():      # JSON is YAML: quoted strings stay strings
        argv += ["-p", f"{key}:={json.dumps(value)}"]
    if scenario_overrides:
        argv += ["-p", f"scenario_overrides:={json.dumps(list(scenario_overrides))}"]
    return argv


def setpoint_schedule(scenario: str, overrides: Sequence[str]) -> Callable[[int], float] | None:
    """x1_ref at sample k (degC) of ``scenario`` as the controller samples it; None for ""."""
    if not scenario:
        return None

    sc = load_scenario(scenario, list(overrides))
    profile = SampledProfile(sc.setpoint, sc.dt_s)
    return lambda k: profile.at_sample(max(0, k))


class LiveNode(ShellNode):
    """The live view (module docstring)."""

    #: seconds of pending messages served after SIGINT/SIGTERM (the graph's last samples)
    drain_s = 0.3

    def __init__(self) -> None:
        super().__init__(names.NODE_LIVE)
        self.bridge: LiveBridge | None = None
        self.deriver = LiveDeriver()
        self._subs: dict[str, Any] = {}
        self._links: Any = None
        self._status_timer: Any = None

    def configure(self) -> None:
        """Parameters, setpoint schedule, server, subscriptions, link report, status timer."""
        from diagnostic_msgs.msg import DiagnosticArray  # lazy: rclpy

        from hrsg_ros.gate import LinkReporter  # lazy: rclpy

        p = params.declare_specs(self, PARAMETER_SPECS)
        overrides = params.declare_scenario_overrides(self)
        self.deriver = LiveDeriver(setpoint_schedule(p["scenario"], overrides))
        address = LiveAddress(p["host"], p["port"])
        self.bridge = LiveBridge(address, HRSG_TOPIC_TYPES, SCHEMAS,
                                 queue_size=p["queue_size"], backlog=p["backlog"])
        self.bridge.start()
        self._decoders = make_decoders(self.deriver)
        data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p["depth"],
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        for topic, type_name in HRSG_TOPIC_TYPES.items():
            qos = diagnostics_qos() if topic == names.TOPIC_DIAGNOSTICS else data_qos
            self._subs[topic] = self.create_subscription(
                import_message_class(type_name), topic,
                functools.partial(self._on_message, topic), qos, raw=True)
        self._diag = self.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                           diagnostics_qos())
        self._links = LinkReporter(self, {}, diagnostics=self._diag, counts=self.matched,
                                   message="matched publishers per live topic")
        self._status_timer = self.create_timer(p["status_period_s"], self._on_status,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def activate(self) -> None:
        """Announce the address (stdout, flushed)."""
        assert self.bridge is not None
        print(f"live: serving {self.bridge.address.url} ({len(HRSG_TOPIC_TYPES)} topics, "
              f"{len(SCHEMAS)} derived channels, read-only)", flush=True)

    def release(self) -> None:
        """Stop the server."""
        if self.bridge is not None:
            bridge, self.bridge = self.bridge, None
            print(f"live: closed {bridge.address.url} " + " ".join(
                f"{k}={v}" for k, v in bridge.close().items()), flush=True)

    def matched(self) -> dict[str, int]:
        """Per topic, how many publishers the live view's subscription has matched."""
        return {t: s.get_publisher_count() for t, s in self._subs.items()}

    # -- messages ---------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        bridge = self.bridge
        if bridge is None:
            return
        t = now_ns()
        bridge.offer(topic, bytes(data), t)
        decoder = self._decoders.get(topic)
        if decoder is not None:
            for channel, record in decoder(data):
                bridge.offer_json(channel, record, t)

    def _on_status(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # lazy: rclpy

        bridge = self.bridge
        if bridge is None:
            return
        t = now_ns()
        for channel, record in self.deriver.current():
            bridge.offer_json(channel, record, t)
        st = bridge.stats()
        drops = st["dropped_queue"] + st["outbox_full_reports"]
        level = DiagnosticStatus.WARN if drops else DiagnosticStatus.OK
        message = (f"{st['clients']} client(s) on {bridge.address.url}"
                   + (f"; messages lost: {st['dropped_queue']} in the queue, "
                      f"{st['outbox_full_reports']} slow-client report(s)" if drops else ""))
        status = DiagnosticStatus(level=level, name=names.DIAG_LIVE, message=message,
                                  hardware_id=bridge.address.url,
                                  values=[KeyValue(key=k, value=str(v)) for k, v in st.items()])
        self._diag.publish(DiagnosticArray(status=[status]))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_live.node``); the graph session configures and activates
    the node (``--autostart``: it configures and activates itself)."""
    argv = list(sys.argv if args is None else args)
    autostart = "--autostart" in argv
    return run_node(LiveNode, [a for a in argv if a != "--autostart"], autostart=autostart)


if __name__ == "__main__":
    sys.exit(main())
