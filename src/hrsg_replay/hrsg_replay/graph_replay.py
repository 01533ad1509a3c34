"""The replay as a ROS graph: the chosen nodes as processes, fed by the player, outputs collected
by an evaluator node (``hrsg replay`` without ``--inprocess``).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hrsg_core import names
from hrsg_plant_sim.model import load_model_config
from hrsg_replay.bag_source import open_source
from hrsg_replay.replay import (
    CONTROLLER,
    DIAG_PLAYER_RUN,
    EVALUATOR_NODE,
    NODE_ROS_NAMES,
    OBSERVER,
    PINN,
    PLAYER_MODULE,
    PLAYER_NODE,
    RECORDER_NODE,
    SERVICE_PLAYER_START,
    Feeds,
    ReplayConfig,
    ReplayError,
    ReplayResult,
    plan_feeds,
    plan_setpoint,
)
from hrsg_replay.sources import (
    TOPIC_COMMAND,
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_RECOMMENDATION,
    TOPIC_STATE,
)


def replay_run_parameters(cfg: ReplayConfig, feeds: Feeds, setpoint_file: Path) -> dict[str, Any]:
    """The replay's ros__parameters document (node sections win over config/graph.yaml)."""
    doc: dict[str, dict[str, Any]] = {
        "hrsg_observer": {"timing_mode": "lockstep",
                          "initial_phi_hat": -1.0 if feeds.initial_phi_hat is None
                          else float(feeds.initial_phi_hat)},
        "hrsg_pinn": {"timing_mode": "lockstep", "formulation": cfg.formulation},
        "hrsg_controller": {"timing_mode": "lockstep", "scenario": str(setpoint_file),
                            "controller": cfg.controller, "formulation": cfg.formulation,
                            "shadow": True},
        PLAYER_NODE: {"use_sim_time": False},
    }
    return {node: {"ros__parameters": params} for node, params in doc.items()}


def replay_expected_endpoints(nodes: Sequence[str], feeds: Feeds,
                              recorder: bool) -> dict[str, tuple[set[str], set[str]]]:
    """topic -> (publisher nodes, subscriber nodes) of a connected replay graph."""
    from hrsg_ros import graph as graph

    ros = {k: NODE_ROS_NAMES[k] for k in nodes}
    chosen = set(nodes)
    evaluation = {EVALUATOR_NODE} | ({RECORDER_NODE} if recorder else set())
    consumers = {ros[k] for k in chosen}
    # the recorder records /hrsg/measurement, /clock, the replayed outputs and the recorded
    # inputs the player publishes (run_replay_graph's rec_topics)
    rec = {RECORDER_NODE} if recorder else set()
    exp: dict[str, tuple[set[str], set[str]]] = {
        TOPIC_MEASUREMENT: ({PLAYER_NODE}, consumers | rec),
        names.TOPIC_CLOCK: ({PLAYER_NODE}, consumers | rec),
        names.TOPIC_DIAGNOSTICS: ({PLAYER_NODE}, {EVALUATOR_NODE}),
    }
    state_subs = {ros[k] for k in chosen & {PINN, CONTROLLER}}
    fault_subs = {ros[k] for k in chosen & {OBSERVER, CONTROLLER}}
    if OBSERVER in chosen:
        exp[TOPIC_STATE] = ({ros[OBSERVER]}, state_subs | evaluation | {PLAYER_NODE})
    elif feeds.state_from_recording:
        exp[TOPIC_STATE] = ({PLAYER_NODE}, state_subs | rec)
    if PINN in chosen:
        exp[TOPIC_FAULT] = ({ros[PINN]}, fault_subs | evaluation | {PLAYER_NODE})
    elif feeds.fault_from_recording:
        exp[TOPIC_FAULT] = ({PLAYER_NODE}, fault_subs | rec)
    if CONTROLLER in chosen:
        exp[TOPIC_RECOMMENDATION] = ({ros[CONTROLLER]}, evaluation | {PLAYER_NODE})
    return exp


def player_start_subscribers(expected: Mapping[str, tuple[set[str], set[str]]]) -> str:
    """The player's ``--start-subscribers``: subscribers of the topics it publishes (the
    format of the plant's ``start_subscribers``, hrsg_ros.graph)."""
    from hrsg_ros import graph as graph

    return graph.format_required_subscribers(
        {t: set(subs) for t, (pubs, subs) in expected.items()
         if PLAYER_NODE in pubs and t != names.TOPIC_DIAGNOSTICS})


class _Evaluator:
    """The replay process's rclpy node: collects the replayed topics, calls the player's start."""

    def __init__(self, domain_id: int, n: int, nodes: Sequence[str], depth: int,
                 recorder: bool, feeds: Feeds) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from hrsg_msgs.msg import FaultEstimate as FaultMsg
        from hrsg_msgs.msg import StateEstimate as StateMsg
        from hrsg_msgs.msg import ValveCommand as CommandMsg
        from hrsg_ros import convert as convert
        from hrsg_ros import graph as graph

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(EVALUATOR_NODE, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.n = n
        self.nodes = tuple(nodes)
        self.finished = False
        self.player_status: dict[str, str] = {}
        #: node -> {topic: matched count} of the link reports on /diagnostics (the replayed
        #: nodes' LinkReporter: matched subscriptions; the recorder's: matched publishers)
        self.links: dict[str, dict[str, int]] = {}
        self._parse_links = graph.parse_links
        self._diag_topic = names.TOPIC_DIAGNOSTICS
        self.last_progress = time.monotonic()
        self.wrong_topic: list[str] = []
        self.out: dict[str, list[Any]] = {}
        self.received: dict[str, int] = {}
        self._trigger = Trigger
        qos = graph.evaluation_qos(depth)
        produced = {OBSERVER: (TOPIC_STATE, StateMsg, convert.state_from_msg),
                    PINN: (TOPIC_FAULT, FaultMsg, convert.fault_from_msg),
                    CONTROLLER: (TOPIC_RECOMMENDATION, CommandMsg, convert.command_from_msg)}
        self._subs = []
        for node in self.nodes:
            topic, typ, conv = produced[node]
            self.out[topic] = [None] * n
            self.received[topic] = 0
            self._subs.append(self.node.create_subscription(typ, topic, self._collector(topic, conv), qos))
        if CONTROLLER in self.nodes:
            # shadow mode: the controller must not command; a message here is an error
            self._subs.append(self.node.create_subscription(
                CommandMsg, TOPIC_COMMAND, self._on_wrong_command, qos))
        self._subs.append(self.node.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                                        self._on_diag, graph.diagnostics_qos()))
        self.start_client = self.node.create_client(Trigger, SERVICE_PLAYER_START)
        self.expected = replay_expected_endpoints(self.nodes, feeds, recorder)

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
        for st in msg.status:
            links = self._parse_links(st)
            if links is not None:
                self.links[links[0]] = links[1]
                continue
            if st.name == DIAG_PLAYER_RUN:
                self.player_status = {kv.key: kv.value for kv in st.values}
                self.last_progress = time.monotonic()
                if st.message == "finished":
                    self.finished = True

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def missing_endpoints(self) -> list[str]:
        from hrsg_bringup.orchestrator import missing_endpoints

        # Like the orchestrator: discovery plus the link reports of every replayed node's
        # publisher (the player checks its own publishers before it accepts start); and the
        # recorder's subscriptions must have matched every publisher, since a volatile reader
        # keeps nothing published before ITS match.
        out = missing_endpoints(self.node, self.expected, self.links, self._diag_topic,
                                skip_publishers=frozenset({PLAYER_NODE}))
        for topic, (pubs, subs) in self.expected.items():
            if topic == self._diag_topic:
                continue
            if RECORDER_NODE in subs:
                matched = self.links.get(RECORDER_NODE, {}).get(topic)
                if matched is None or matched < len(pubs):
                    out.append(f"{topic}: {RECORDER_NODE} has matched "
                               f"{'no' if matched is None else matched} of {len(pubs)} publishers")
        for sub in self._subs:
            if sub.topic_name != TOPIC_COMMAND and sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: {EVALUATOR_NODE} subscription not matched")
        if not self.start_client.service_is_ready():
            out.append(f"{SERVICE_PLAYER_START}: service not available")
        return out

    def commanding_controller(self) -> bool:
        """True if the controller node has a publisher on /hrsg/valve_command: in shadow mode
        it must have none (it publishes only /hrsg/valve_recommendation)."""
        if CONTROLLER not in self.nodes:
            return False
        return any(i.node_name == NODE_ROS_NAMES[CONTROLLER]
                   for i in self.node.get_publishers_info_by_topic(TOPIC_COMMAND))

    def call_start(self) -> Any:
        return self.start_client.call_async(self._trigger.Request())

    def complete(self) -> bool:
        return all(v == self.n for v in self.received.values())

    def progress(self) -> str:
        return ", ".join(f"{t.rsplit('/', 1)[-1]} {v}/{self.n}" for t, v in self.received.items())

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)


def player_argv(spec: str, *, tags: str | Path | None, max_samples: int | None,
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
    if publish_state:
        argv.append("--publish-state")
    if publish_fault:
        argv.append("--publish-fault")
    argv += ["--pace", *pace, "--ros-args"]
    for f in params_files:
        argv += ["--params-file", str(f)]
    return argv


def run_replay_graph(spec: str, cfg: ReplayConfig, *, tags: str | Path | None = None,
                     max_samples: int | None = None, record_dir: Path | None = None,
                     domain_id: int | None = None, connect_timeout_s: float = 60.0,
                     stall_timeout_s: float = 120.0, timeout_s: float | None = None,
                     window: int = 16, grace_s: float = 8.0,
                     echo: Callable[[str], None] | None = None) -> ReplayResult:
    """The replay through the ROS graph (module docstring). Raises the orchestrator's
    :class:`~hrsg_bringup.orchestrator.GraphError` subclasses (naming the failing process and
    showing its last log lines) or :class:`ReplayError`."""
    from hrsg_bringup.orchestrator import (
        NODE_MODULES,
        ConnectTimeout,
        NodeFailure,
        RunTimeout,
        Signals,
        check_children,
        child_environment,
        dump_parameters,
        node_argv,
        params_files,
        shell_depth,
    )
    from hrsg_ros.procs import DomainLease, ManagedProcess, stop_all

    say = echo if echo is not None else (lambda line: print(line, file=sys.stderr, flush=True))
    source = open_source(spec, tags=tags, max_samples=max_samples)
    mc = load_model_config()
    feeds = plan_feeds(source, cfg.nodes)
    setpoint = plan_setpoint(source, cfg, mc)
    n = source.n_samples
    depth = shell_depth()
    if window < 1 or window >= depth:
        raise ReplayError(f"--window {window} must be in 1..{depth - 1} (qos_depth of config/graph.yaml)")
    if record_dir is not None and Path(record_dir).exists():
        raise ReplayError(f"--record {record_dir} exists already (a bag is never overwritten)")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env_domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
    requested = domain_id if domain_id is not None else (int(env_domain) if env_domain else None)
    pace = [{OBSERVER: TOPIC_STATE, PINN: TOPIC_FAULT, CONTROLLER: TOPIC_RECOMMENDATION}[k]
            for k in cfg.nodes]
    with DomainLease.acquire(requested) as lease, Signals() as sigs, \
            tempfile.TemporaryDirectory(prefix="hrsg-replay-") as tmp:
        setpoint_file = setpoint.materialize(Path(tmp))
        run_doc = replay_run_parameters(cfg, feeds, setpoint_file)
        run_file = Path(tmp) / "replay_params.yaml"
        run_file.write_text("# Written by hrsg replay: the replay's node parameters.\n"
                            + dump_parameters(run_doc))
        files = params_files(run_file)
        if cfg.params_file is not None:
            files = files[:-1] + [Path(cfg.params_file), run_file]
        env = child_environment(lease.domain_id)
        say(f"hrsg replay: {source.description}: {n} samples ({len(source.skipped)} skipped), "
            f"nodes {','.join(cfg.nodes)}, lockstep, ROS_DOMAIN_ID={lease.domain_id}")
        ros_nodes = {NODE_ROS_NAMES[k]: NODE_MODULES[NODE_ROS_NAMES[k]] for k in cfg.nodes}
        nodes = [ManagedProcess(name, node_argv(module, files), env, echo=say)
                 for name, module in ros_nodes.items()]
        player = ManagedProcess(PLAYER_NODE, player_argv(
            spec, tags=tags, max_samples=max_samples, publish_state=feeds.state_from_recording,
            publish_fault=feeds.fault_from_recording, pace=pace, window=window,
            params_files=files, start_subscribers=player_start_subscribers(
                replay_expected_endpoints(cfg.nodes, feeds, record_dir is not None))),
            env, echo=say)
        extra: list[ManagedProcess] = []
        if record_dir is not None:
            rec_topics = [TOPIC_MEASUREMENT, "/clock", *pace]
            if feeds.state_from_recording:
                rec_topics.append(TOPIC_STATE)
            if feeds.fault_from_recording:
                rec_topics.append(TOPIC_FAULT)
            extra.append(ManagedProcess(RECORDER_NODE, [
                sys.executable, "-m", "hrsg_bags.recorder", "--out", str(record_dir),
                "--node-name", RECORDER_NODE, "--report-links", "--topics", *rec_topics],
                env, echo=say))
        procs = nodes + [player] + extra
        ev: _Evaluator | None = None
        try:
            t0 = time.monotonic()
            ev = _Evaluator(lease.domain_id, n, cfg.nodes, depth, record_dir is not None, feeds)
            for p in procs:
                p.start()
                say(f"hrsg replay: started {p.name} (pid {p.pid})")
            # connect, then start the player
            deadline = time.monotonic() + connect_timeout_s
            future = None
            last_reply = ""
            while True:
                ev.spin_once(0.05)
                _check_signal(sigs)
                check_children(procs, "while the replay graph was connecting")
                if ev.commanding_controller():
                    raise ReplayError(
                        f"{NODE_ROS_NAMES[CONTROLLER]} publishes {TOPIC_COMMAND} in a replay: with "
                        f"parameter shadow: true it must publish only {TOPIC_RECOMMENDATION} "
                        "(ValveCommand, shadow=true); this controller node does not implement "
                        "the shadow parameter. Replay without controller (--nodes observer,pinn) "
                        "or use --in-process")
                if future is None:
                    if not ev.missing_endpoints():
                        future = ev.call_start()
                elif future.done():
                    reply = future.result()
                    if reply.success:
                        break
                    last_reply = reply.message
                    future = None
                if time.monotonic() > deadline:
                    detail = "\n".join(f"  {m}" for m in (ev.missing_endpoints()
                                                          or [f"player: {last_reply}"]))
                    raise ConnectTimeout(f"the replay graph did not connect within "
                                         f"{connect_timeout_s:g} s:\n{detail}")
            t_start = time.monotonic()
            say(f"hrsg replay: connected, player started after {t_start - t0:.1f} s")
            ev.last_progress = time.monotonic()
            while True:
                ev.spin_once(0.05)
                _check_signal(sigs)
                if ev.wrong_topic:
                    raise ReplayError(
                        f"{NODE_ROS_NAMES[CONTROLLER]} published on {TOPIC_COMMAND} during a "
                        f"replay ({'; '.join(ev.wrong_topic)}): it must run in shadow mode "
                        f"(parameter shadow: true -> {TOPIC_RECOMMENDATION}, shadow=true); this "
                        "controller node does not honour it")
                if ev.finished and ev.complete():
                    break
                check_children(procs, f"during the replay ({ev.progress()})")
                now = time.monotonic()
                if timeout_s is not None and now - t_start > timeout_s:
                    raise RunTimeout(f"the replay exceeded --timeout {timeout_s:g} s ({ev.progress()})")
                if now - ev.last_progress > stall_timeout_s:
                    raise RunTimeout(f"the replay stalled for {stall_timeout_s:g} s ({ev.progress()}; "
                                     f"player: {ev.player_status})")
            t_done = time.monotonic()
        finally:
            stop_all(nodes + [player], grace_s=grace_s)
            stop_all(extra, grace_s=grace_s)
            if ev is not None:
                ev.close()
        for p in extra:
            if p.poll() not in (0, None):
                raise NodeFailure(p.name, p.poll() or 1, p.tail(), "while closing the bag")
        samples = source.all_samples()
        states = (list(ev.out[TOPIC_STATE]) if OBSERVER in cfg.nodes
                  else [s.state for s in samples])
        faults = (list(ev.out[TOPIC_FAULT]) if PINN in cfg.nodes else [s.fault for s in samples])
        recs = list(ev.out[TOPIC_RECOMMENDATION]) if CONTROLLER in cfg.nodes else None
        wall = float(ev.player_status.get("loop_wall_s", t_done - t_start))
        return ReplayResult(
            source=source, cfg=cfg, feeds=feeds, setpoint=setpoint, samples=samples,
            states=states, faults=faults, recommendations=recs,
            reference_c=setpoint.reference(n), wall_s=wall, runner="graph", model_cfg=mc,
            graph={"ros_domain_id": lease.domain_id, "startup_s": t_start - t0,
                   "received": dict(ev.received), "player": dict(ev.player_status),
                   "window": window, "record": str(record_dir) if record_dir else None})


def _check_signal(sigs: Any) -> None:
    from hrsg_bringup.orchestrator import Interrupted

    if sigs.received is not None:
        raise Interrupted(sigs.received)


