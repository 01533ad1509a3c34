"""The replay as a ROS graph (``hrsg replay`` without ``--inprocess``): the chosen nodes and the
player as processes in ONE :class:`~hrsg_ros.session.GraphSession` (lifecycle bring-up,
connection, supervision, stop), their outputs collected by :class:`_Evaluator`, a client of
the session's node. Failures raise :class:`~hrsg_ros.session.GraphError` subclasses or
:class:`~hrsg_replay.plan.ReplayError`.
"""
from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray

from hrsg_bags.provenance import replay_custom_data
from hrsg_core import names
from hrsg_core.names import (
    TOPIC_COMMAND,
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_RECOMMENDATION,
    TOPIC_STATE,
)
from hrsg_live import node as live_node  # foxglove: loaded only with --live
from hrsg_live.address import LiveAddress
from hrsg_msgs.msg import FaultEstimate as FaultMsg
from hrsg_msgs.msg import StateEstimate as StateMsg
from hrsg_msgs.msg import ValveCommand as CommandMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_recorder import recorder as bag_recorder
from hrsg_replay.bag_source import open_source
from hrsg_replay.inprocess import ReplayResult
from hrsg_replay.plan import (
    CONTROLLER,
    NODE_ROS_NAMES,
    OBSERVER,
    PINN,
    PLAYER_MODULE,
    Feeds,
    ReplayConfig,
    ReplayError,
    plan_feeds,
    plan_setpoint,
)
from hrsg_ros import convert as convert
from hrsg_ros import qos as qos_mod
from hrsg_ros import session as gs
from hrsg_ros.gate import (
    format_required_subscribers,
    missing_endpoints,
    reader_unmatched,
    take_links,
)
from hrsg_ros.isolation import claim_domain
from hrsg_ros.procs import ManagedProcess


def replay_run_parameters(cfg: ReplayConfig, feeds: Feeds, setpoint_file: Path) -> dict[str, Any]:
    """The replay's ros__parameters document (node sections win over config/graph.yaml)."""
    doc: dict[str, dict[str, Any]] = {
        names.NODE_OBSERVER: {"timing_mode": "lockstep",
                              "initial_phi_hat": -1.0 if feeds.initial_phi_hat is None
                              else float(feeds.initial_phi_hat)},
        names.NODE_PINN: {"timing_mode": "lockstep", "formulation": cfg.formulation,
                          "estimator": cfg.estimator},
        names.NODE_CONTROLLER: {"timing_mode": "lockstep", "scenario": str(setpoint_file),
                                "controller": cfg.controller, "formulation": cfg.formulation,
                                "shadow": True},
        names.NODE_PLAYER: {"use_sim_time": False},
    }
    return {node: {"ros__parameters": params} for node, params in doc.items()}


def replay_expected_endpoints(nodes: Sequence[str], feeds: Feeds, recorder: bool,
                              live: bool = False) -> dict[str, tuple[set[str], set[str]]]:
    """topic -> (publisher nodes, subscriber nodes) of a connected replay graph (``live``: the
    live view subscribes to every topic)."""
    ros = {k: NODE_ROS_NAMES[k] for k in nodes}
    chosen = set(nodes)
    evaluation = {names.NODE_REPLAY} | ({names.NODE_RECORDER} if recorder else set())
    consumers = {ros[k] for k in chosen}
    # the recorder records /hrsg/measurement, /clock, the replayed outputs and the recorded
    # inputs the player publishes (run_replay_graph's rec_topics)
    rec = {names.NODE_RECORDER} if recorder else set()
    exp: dict[str, tuple[set[str], set[str]]] = {
        TOPIC_MEASUREMENT: ({names.NODE_PLAYER}, consumers | rec),
        names.TOPIC_CLOCK: ({names.NODE_PLAYER}, consumers | rec),
        names.TOPIC_DIAGNOSTICS: ({names.NODE_PLAYER}, {names.NODE_REPLAY}),
    }
    state_subs = {ros[k] for k in chosen & {PINN, CONTROLLER}}
    fault_subs = {ros[k] for k in chosen & {OBSERVER, CONTROLLER}}
    if OBSERVER in chosen:
        exp[TOPIC_STATE] = ({ros[OBSERVER]}, state_subs | evaluation | {names.NODE_PLAYER})
    elif feeds.state_from_recording:
        exp[TOPIC_STATE] = ({names.NODE_PLAYER}, state_subs | rec)
    if PINN in chosen:
        exp[TOPIC_FAULT] = ({ros[PINN]}, fault_subs | evaluation | {names.NODE_PLAYER})
    elif feeds.fault_from_recording:
        exp[TOPIC_FAULT] = ({names.NODE_PLAYER}, fault_subs | rec)
    if CONTROLLER in chosen:
        exp[TOPIC_RECOMMENDATION] = ({ros[CONTROLLER]}, evaluation | {names.NODE_PLAYER})
    if live:
        for _, subs in exp.values():
            subs.add(names.NODE_LIVE)
    return exp


def player_start_subscribers(expected: Mapping[str, tuple[set[str], set[str]]]) -> str:
    """The player's ``--start-subscribers``: subscribers of the topics it publishes (the
    format of the plant's ``start_subscribers``, :mod:`hrsg_ros.gate`)."""
    return format_required_subscribers(
        {t: set(subs) for t, (pubs, subs) in expected.items()
         if names.NODE_PLAYER in pubs and t != names.TOPIC_DIAGNOSTICS})


class _Evaluator:
    """The replay's client of the session: collects the replayed topics, checks the links."""

    def __init__(self, node: Any, n: int, nodes: Sequence[str], depth: int,
                 recorder: bool, feeds: Feeds, live: bool = False) -> None:
        self.node = node
        self.n = n
        self.nodes = tuple(nodes)
        self.finished = False
        self.player_status: dict[str, str] = {}
        #: node -> {topic: matched count} of the link reports on /diagnostics (the replayed
        #: nodes' LinkReporter: matched subscriptions; the recorder's: matched publishers)
        self.links: dict[str, dict[str, int]] = {}
        self.last_progress = time.monotonic()
        self.wrong_topic: list[str] = []
        self.out: dict[str, list[Any]] = {}
        self.received: dict[str, int] = {}
        qos = qos_mod.evaluation_qos(depth)
        produced = {OBSERVER: (TOPIC_STATE, StateMsg, convert.state_from_msg),
                    PINN: (TOPIC_FAULT, FaultMsg, convert.fault_from_msg),
                    CONTROLLER: (TOPIC_RECOMMENDATION, CommandMsg, convert.command_from_msg)}
        self._subs = []
        for key in self.nodes:
            topic, typ, conv = produced[key]
            self.out[topic] = [None] * n
            self.received[topic] = 0
            self._subs.append(node.create_subscription(typ, topic, self._collector(topic, conv),
                                                       qos))
        if CONTROLLER in self.nodes:
            # shadow mode: the controller must not command; a message here is an error
            self._subs.append(node.create_subscription(
                CommandMsg, TOPIC_COMMAND, self._on_wrong_command, qos))
        self._subs.append(node.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                                   self._on_diag, qos_mod.diagnostics_qos()))
        self.expected = replay_expected_endpoints(self.nodes, feeds, recorder, live)

    def _collector(self, topic: str, conv: Callable[[Any], Any]) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            sig = conv(msg)
            k = int(sig.sample_index)
            slots = self.out[topic]
            if 0 <= k < len(slots):
                if slots[k] is None:
                    self.received[topic] += 1
                    self.last_progress = time.monotonic()
                slots[k] = sig
        return cb

    def _on_wrong_command(self, msg: Any) -> None:
        if len(self.wrong_topic) < 3:
            self.wrong_topic.append(f"sample {msg.sample_index}, shadow={msg.shadow}")

    def _on_diag(self, msg: Any) -> None:
        for st in take_links(msg, self.links):
            if st.name == names.DIAG_PLAYER_RUN:
                self.player_status = {kv.key: kv.value for kv in st.values}
                self.last_progress = time.monotonic()
                if st.message == "finished":
                    self.finished = True

    def missing_endpoints(self) -> list[str]:
        """What the replay graph still lacks (empty when ready)."""
        # Like the orchestrator: discovery plus the link reports of every replayed node's
        # publisher (the player checks its own publishers before it accepts start); and the
        # recorder's subscriptions must have matched every publisher, since a volatile reader
        # keeps nothing published before ITS match.
        out = missing_endpoints(self.node, self.expected, self.links,
                                skip_publishers=frozenset({names.NODE_PLAYER}))
        out += reader_unmatched(self.expected, self.links, names.NODE_RECORDER)
        out += reader_unmatched(self.expected, self.links, names.NODE_LIVE)
        for sub in self._subs:
            # (resolved names: a shared run's end in the plain one)
            if not sub.topic_name.endswith(TOPIC_COMMAND) and sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: {names.NODE_REPLAY} subscription not matched")
        return out

    def commanding_controller(self) -> bool:
        """True if the controller node has a publisher on /hrsg/valve_command: in shadow mode
        it must have none (it publishes only /hrsg/valve_recommendation)."""
        if CONTROLLER not in self.nodes:
            return False
        return any(i.node_name == NODE_ROS_NAMES[CONTROLLER]
                   for i in self.node.get_publishers_info_by_topic(TOPIC_COMMAND))

    def complete(self) -> bool:
        return all(v == self.n for v in self.received.values())

    def progress(self) -> str:
        return ", ".join(f"{t.rsplit('/', 1)[-1]} {v}/{self.n}" for t, v in self.received.items())


def player_argv(spec: str, *, tags: str | Path | None, max_samples: int | None,
                dt_s: float | None = None,
                publish_state: bool, publish_fault: bool, pace: Sequence[str], window: int,
                params_files: Sequence[Path], start_subscribers: str = "") -> list[str]:
    """The player process's command line."""
    argv = [sys.executable, "-m", PLAYER_MODULE, "--source", spec, "--window", str(window)]
    if start_subscribers:
        argv += ["--start-subscribers", start_subscribers]
    if tags is not None:
        argv += ["--tags", str(tags)]
    if max_samples is not None:
        argv += ["--max-samples", str(max_samples)]
    if dt_s is not None:
        argv += ["--dt-s", repr(float(dt_s))]
    if publish_state:
        argv.append("--publish-state")
    if publish_fault:
        argv.append("--publish-fault")
    argv += ["--pace", *pace, "--ros-args"]
    for f in params_files:
        argv += ["--params-file", str(f)]
    return argv


def run_replay_graph(spec: str, cfg: ReplayConfig, *, tags: str | Path | None = None,
                     dt_s: float | None = None, max_samples: int | None = None,
                     record_dir: Path | None = None,
                     domain_id: int | None = None, share_domain: bool = False,
                     connect_timeout_s: float = 60.0,
                     stall_timeout_s: float = 120.0, timeout_s: float | None = None,
                     window: int = 16, grace_s: float = 8.0,
                     echo: Callable[[str], None] | None = None,
                     live: LiveAddress | None = None) -> ReplayResult:
    """The replay through the ROS graph (module docstring; ``live``: the live view serves
    every topic there, hrsg_live). Raises
    :class:`~hrsg_ros.session.GraphError` subclasses (naming the failing process and showing
    its last log lines) or :class:`ReplayError`."""
    say = echo if echo is not None else (lambda line: print(line, file=sys.stderr, flush=True))
    source = open_source(spec, tags=tags, dt_s=dt_s, max_samples=max_samples)
    mc = load_model_config()
    feeds = plan_feeds(source, cfg.nodes)
    setpoint = plan_setpoint(source, cfg, mc)
    n = source.n_samples
    depth = gs.shell_depth()
    if window < 1 or window >= depth:
        raise ReplayError(f"--window {window} must be in 1..{depth - 1} "
                          "(qos_depth of config/graph.yaml)")
    if record_dir is not None and Path(record_dir).exists():
        raise ReplayError(f"--record {record_dir} exists already (a bag is never overwritten)")
    requested = gs.requested_domain(domain_id)
    pace = [{OBSERVER: TOPIC_STATE, PINN: TOPIC_FAULT, CONTROLLER: TOPIC_RECOMMENDATION}[k]
            for k in cfg.nodes]
    with claim_domain(requested, share_domain) as lease, gs.Signals() as sigs, \
            tempfile.TemporaryDirectory(prefix="hrsg-replay-") as tmp:
        setpoint_file = setpoint.materialize(Path(tmp))
        run_doc = replay_run_parameters(cfg, feeds, setpoint_file)
        run_file = Path(tmp) / "replay_params.yaml"
        run_file.write_text("# Written by hrsg replay: the replay's node parameters.\n"
                            + gs.dump_parameters(run_doc))
        files = gs.params_files(run_file)
        if cfg.params_file is not None:
            files = files[:-1] + [Path(cfg.params_file), run_file]
        env = gs.child_environment(lease.domain_id)
        say(f"hrsg replay: {source.description}: {n} samples ({len(source.skipped)} skipped), "
            f"nodes {','.join(cfg.nodes)}, lockstep, {lease.describe()}")
        ros_nodes = {NODE_ROS_NAMES[k]: gs.NODE_MODULES[NODE_ROS_NAMES[k]] for k in cfg.nodes}
        with gs.GraphSession("hrsg replay", names.NODE_REPLAY, lease.domain_id, sigs, say,
                          connect_timeout_s, grace_s, namespace=lease.namespace) as session:
            for name, module in ros_nodes.items():
                session.add(ManagedProcess(name, gs.node_argv(module, files), env, echo=say))
            session.add(ManagedProcess(names.NODE_PLAYER, player_argv(
                spec, tags=tags, max_samples=max_samples, dt_s=dt_s,
                publish_state=feeds.state_from_recording,
                publish_fault=feeds.fault_from_recording, pace=pace, window=window,
                params_files=files, start_subscribers=player_start_subscribers(
                    replay_expected_endpoints(cfg.nodes, feeds, record_dir is not None,
                                              live is not None))),
                env, echo=say))
            if record_dir is not None:
                rec_topics = [TOPIC_MEASUREMENT, "/clock", *pace]
                if feeds.state_from_recording:
                    rec_topics.append(TOPIC_STATE)
                if feeds.fault_from_recording:
                    rec_topics.append(TOPIC_FAULT)
                session.add(ManagedProcess(names.NODE_RECORDER, bag_recorder.command(
                    record_dir, rec_topics, custom_data=replay_custom_data(
                        getattr(source, "custom_data", None), synthetic=source.synthetic,
                        description=source.description, nodes=cfg.nodes),
                    expected_samples=n), env, echo=say), last=True)
            if live is not None:
                session.add(ManagedProcess(names.NODE_LIVE, live_node.command(
                    live, str(setpoint_file), depth=depth), env, echo=say), last=True,
                    optional=True)
            ev = _Evaluator(session.node, n, cfg.nodes, depth, record_dir is not None, feeds,
                            live is not None)

            def shadow_guard() -> None:
                if ev.commanding_controller():
                    raise ReplayError(
                        f"{NODE_ROS_NAMES[CONTROLLER]} publishes {TOPIC_COMMAND} in a replay: "
                        f"with parameter shadow: true it must publish only "
                        f"{TOPIC_RECOMMENDATION} (ValveCommand, shadow=true); this controller "
                        "node does not implement the shadow parameter. Replay without "
                        "controller (--nodes observer,pinn) or use --in-process")

            session.launch()
            session.bring_up(noun="replay graph")
            session.start_flow(ev.missing_endpoints, names.SERVICE_PLAYER_START, guard=shadow_guard,
                               noun="replay graph")
            t0 = session.t0
            t_start = time.monotonic()
            say(f"hrsg replay: connected, player started after {t_start - t0:.1f} s")
            ev.last_progress = time.monotonic()
            while True:
                session.spin_once()
                if ev.wrong_topic:
                    raise ReplayError(
                        f"{NODE_ROS_NAMES[CONTROLLER]} published on {TOPIC_COMMAND} during a "
                        f"replay ({'; '.join(ev.wrong_topic)}): it must run in shadow mode "
                        f"(parameter shadow: true -> {TOPIC_RECOMMENDATION}, shadow=true); this "
                        "controller node does not honour it")
                if ev.finished and ev.complete():
                    break
                session.check(f"during the replay ({ev.progress()})")
                now = time.monotonic()
                if timeout_s is not None and now - t_start > timeout_s:
                    raise gs.RunTimeout(f"the replay exceeded --timeout {timeout_s:g} s "
                                     f"({ev.progress()})")
                if now - ev.last_progress > stall_timeout_s:
                    raise gs.RunTimeout(f"the replay stalled for {stall_timeout_s:g} s "
                                     f"({ev.progress()}; player: {ev.player_status})")
            t_done = time.monotonic()
            session.close_processes()
            for p in session.last:
                if p.poll() not in (0, None):
                    raise gs.NodeFailure(p.name, p.poll() or 1, p.tail(), "while closing the bag")
        samples = source.all_samples()
        states = (list(ev.out[TOPIC_STATE]) if OBSERVER in cfg.nodes
                  else [s.state for s in samples])
        faults = (list(ev.out[TOPIC_FAULT]) if PINN in cfg.nodes else [s.fault for s in samples])
        recs = list(ev.out[TOPIC_RECOMMENDATION]) if CONTROLLER in cfg.nodes else None
        wall = float(ev.player_status.get("loop_wall_s", t_done - t_start))
        return ReplayResult(
            source=source, cfg=cfg, feeds=feeds, setpoint=setpoint, samples=samples,
            states=states, faults=faults, recommendations=recs,
            reference_c=setpoint.in_force(samples), wall_s=wall, runner="graph", model_cfg=mc,
            graph={"ros_domain_id": lease.domain_id, "startup_s": t_start - t0,
                   "received": dict(ev.received), "player": dict(ev.player_status),
                   "window": window, "record": str(record_dir) if record_dir else None})
