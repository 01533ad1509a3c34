"""``hrsg run``: the four nodes as separate processes, supervised, with a trace-building observer.

What :func:`run_graph` does, in order:

1. Loads the scenario (with ``--set`` overrides) to know ``n_samples``; takes a ROS domain
   (the user's ``ROS_DOMAIN_ID``/``--domain-id``, else a free random one in 1..101, see
   :class:`~hrsg_ros.procs.DomainLease`) and keeps DDS on loopback
   (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set it).
2. Writes the run's parameter file ``run_params.yaml`` (timing mode, scenario, controller,
   formulation, rate, node parameter overrides), and starts ``python -m <pkg>.node
   --ros-args --params-file config/graph.yaml --params-file config/nodes.yaml --params-file
   config/safety.yaml --params-file run_params.yaml`` for the plant, SMO, PINN and controller
   (and the recorder with ``--record``), each in its own process group, their output lines
   prefixed ``[hrsg_observer] ...``.
3. Its own rclpy node (``hrsg_orchestrator``) subscribes to every data topic. It waits until the
   graph is connected: on every topic the expected publisher and subscriber nodes are visible
   and its own subscriptions are matched; then it calls ``/hrsg_plant_sim/start``, which the
   plant refuses until its own publishers are matched (retried until the connect timeout).
   No fixed sleeps: everything is a poll of graph state with a deadline.
4. It feeds every received message (converted back by :mod:`hrsg_ros.convert`) into a
   :class:`~hrsg_core.trace.TraceBuilder`, until the plant reports ``finished`` on
   /diagnostics and (lockstep) every sample of every topic has arrived, or (realtime) a short
   drain deadline has passed.
5. Stops the children (SIGINT, grace period, SIGTERM, SIGKILL), and returns the trace, the
   metrics (:func:`hrsg_core.metrics.compute_metrics`) and the plant's run statistics.

Failures raise :class:`GraphError` subclasses with a message naming the node and its last log
lines: a child that exits (:class:`NodeFailure`), a graph that does not connect
(:class:`ConnectTimeout`), a run that stalls or exceeds ``timeout_s`` (:class:`RunTimeout`).
SIGINT/SIGTERM during the run raise :class:`Interrupted` after the children are stopped. In
every case no child process outlives :func:`run_graph`.
"""
from __future__ import annotations

import importlib.util
import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from rclpy.node import Node

from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.trace import Trace, TraceBuilder
from hrsg_plant_sim.scenario import Scenario, load_scenario, resolve_scenario
from hrsg_ros import graph as graph
from hrsg_ros.procs import DomainLease, ManagedProcess, stop_all

CONTROLLERS: tuple[str, ...] = ("smc", "pid", "pi", "smc-oracle", "smc-nofault")
FORMULATIONS: tuple[str, ...] = ("paper", "default")

#: Node name -> python module of its process.
NODE_MODULES: dict[str, str] = {
    names.NODE_PLANT: "hrsg_plant_sim.node",
    names.NODE_OBSERVER: "hrsg_observer.node",
    names.NODE_PINN: "hrsg_pinn.node",
    names.NODE_CONTROLLER: "hrsg_controller.node",
}
#: Node name of the recorder process (hrsg_bags.recorder), when recording.
RECORDER_NODE = "hrsg_recorder"
RECORDER_MODULE = "hrsg_bags.recorder"

#: Topics the recorder records (everything the graph carries).
RECORDED_TOPICS: tuple[str, ...] = (
    names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH, names.TOPIC_STATE, names.TOPIC_FAULT,
    names.TOPIC_COMMAND, names.TOPIC_CLOCK, names.TOPIC_DIAGNOSTICS,
)


#: The output topic of each node ``--respawn`` may restart (its recovery is measured on it).
RESPAWN_OUTPUT: dict[str, str] = {
    names.NODE_OBSERVER: names.TOPIC_STATE,
    names.NODE_PINN: names.TOPIC_FAULT,
    names.NODE_CONTROLLER: names.TOPIC_COMMAND,
}
#: DiagnosticStatus.name of the orchestrator's respawn records on /diagnostics.
DIAG_RESPAWN = f"{names.NODE_ORCHESTRATOR}: respawn"
#: Environment variable giving a child its respawn count (0 = first start).
ENV_RESPAWN_COUNT = "HRSG_RESPAWN_COUNT"



def missing_endpoints(node: Node, expected: Mapping[str, tuple[set[str], set[str]]],
                      links: Mapping[str, Mapping[str, int]], diagnostics_topic: str,
                      skip_publishers: frozenset[str] = frozenset()) -> list[str]:
    """What a graph still lacks before its data may flow (empty when ready).

    ``expected`` maps topic -> (publisher node names, subscriber node names). An endpoint must
    be discovered by ``node``, and each publisher's own link report (``links``: node -> topic ->
    matched subscriber count, from /diagnostics) must show all its subscribers matched —
    discovery here does not mean the others matched, and a volatile reader keeps nothing sent
    before its match. Publishers in ``skip_publishers`` are checked for discovery only.
    """
    out: list[str] = []
    for topic, (pubs, subs) in expected.items():
        have_p = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
        have_s = {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}
        out += [f"{topic}: no publisher {p}" for p in sorted(pubs - have_p)]
        out += [f"{topic}: no subscriber {s}" for s in sorted(subs - have_s)]
    for topic, (pubs, subs) in expected.items():
        if topic == diagnostics_topic:
            continue
        for name in sorted(pubs - skip_publishers):
            matched = links.get(name, {}).get(topic)
            if matched is None or matched < len(subs):
                out.append(f"{topic}: publisher {name} has matched "
                           f"{'no' if matched is None else matched} of {len(subs)} subscribers")
    return out

class GraphError(RuntimeError):
    """``hrsg run`` failed; the message says which node and shows its last log lines."""


class NodeFailure(GraphError):
    """A node process exited before the run finished."""

    def __init__(self, node: str, status: int, tail: Sequence[str], when: str) -> None:
        self.node = node
        self.status = status
        self.tail = list(tail)
        how = (f"was killed by signal {signal.Signals(-status).name}" if status < 0
               else f"exited with status {status}")
        lines = "\n".join(f"  [{node}] {line}" for line in self.tail[-15:]) or "  (no output)"
        super().__init__(f"node {node} {how} {when}; its last log lines:\n{lines}")


class ConnectTimeout(GraphError):
    """The graph did not connect within the connect timeout."""


class RunTimeout(GraphError):
    """The run stalled or exceeded its time limit."""


class Interrupted(GraphError):
    """SIGINT or SIGTERM arrived; the children were stopped."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}; all nodes stopped")


@dataclass(frozen=True)
class GraphRunConfig:
    """One ``hrsg run``.

    ``overrides``: ``--set key=value`` items. A key starting with a node name
    (``hrsg_controller.smc_default.k_kg_s=2``) sets that node's parameter; every other key is a
    scenario override (``duration_s=120``, ``noise.x1_c=0.2``).
    """

    scenario: str
    controller: str = "smc"
    formulation: str = "default"
    mode: str = names.LOCKSTEP
    rate: float = 1.0
    overrides: tuple[str, ...] = ()
    record_dir: Path | None = None
    timeout_s: float | None = None
    connect_timeout_s: float = 60.0
    stall_timeout_s: float = 60.0
    domain_id: int | None = None
    grace_s: float = 8.0
    node_parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: realtime only: nodes restarted when their process exits (docs/reliability.md)
    respawn: tuple[str, ...] = ()
    respawn_delay_s: float = 1.0
    max_respawns: int = 3

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ConfigError("--controller", self.controller, f"must be one of {list(CONTROLLERS)}")
        if self.formulation not in FORMULATIONS:
            raise ConfigError("--formulation", self.formulation, f"must be one of {list(FORMULATIONS)}")
        if self.mode not in names.TIMING_MODES:
            raise ConfigError("--mode", self.mode, f"must be one of {list(names.TIMING_MODES)}")
        if not (0.01 <= self.rate <= 1000.0):
            raise ConfigError("--rate", str(self.rate), "must be in [0.01, 1000]")
        from hrsg_harness.preflight import check_respawn

        check_respawn(self.mode, self.respawn, self.respawn_delay_s, self.max_respawns)


@dataclass
class GraphRunResult:
    """What a graph run produced."""

    scenario: Scenario
    trace: Trace
    metrics: dict[str, Any]
    wall_s: float                  # start service accepted -> plant finished (loop time)
    startup_s: float               # processes started -> plant started
    plant_stats: dict[str, str]    # the plant's final /diagnostics values
    received: dict[str, int]       # messages received per topic
    domain_id: int
    cpu_s: dict[str, float]        # CPU time of each node process at the end of the run
    run_params: dict[str, Any]     # the run's ros__parameters document (run_params.yaml)
    params_files: list[Path]       # the --params-file list every node got, in order
    respawns: list[dict[str, Any]] = field(default_factory=list)  # one entry per respawn


def split_overrides(items: Sequence[str]) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """``--set`` items -> (scenario overrides, {node: {param: value}})."""
    scenario: list[str] = []
    nodes: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        head, dot, rest = key.strip().partition(".")
        if sep and dot and head in NODE_MODULES:
            nodes.setdefault(head, {})[rest] = yaml.safe_load(text)
        else:
            scenario.append(item)
    return scenario, nodes


#: The topics the plant publishes (its start check covers their subscribers).
PLANT_TOPICS: tuple[str, ...] = (names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH, names.TOPIC_CLOCK)


def expected_endpoints(oracle: bool, recorder: bool) -> dict[str, tuple[set[str], set[str]]]:
    """topic -> (publisher nodes, subscriber nodes) of a connected graph."""
    control = {names.NODE_OBSERVER, names.NODE_PINN, names.NODE_CONTROLLER}
    me = {names.NODE_ORCHESTRATOR}
    table = {
        names.TOPIC_MEASUREMENT: ({names.NODE_PLANT}, control | me),
        names.TOPIC_TRUTH: ({names.NODE_PLANT}, me | ({names.NODE_CONTROLLER} if oracle else set())),
        names.TOPIC_STATE: ({names.NODE_OBSERVER}, {names.NODE_PINN, names.NODE_CONTROLLER} | me),
        names.TOPIC_FAULT: ({names.NODE_PINN}, {names.NODE_OBSERVER, names.NODE_CONTROLLER} | me),
        names.TOPIC_COMMAND: ({names.NODE_CONTROLLER}, {names.NODE_PLANT} | me),
        # every node on sim time has a /clock subscription (rclpy's TimeSource)
        names.TOPIC_CLOCK: ({names.NODE_PLANT}, set(control)),
        # run status and every node's link status (LinkReporter)
        names.TOPIC_DIAGNOSTICS: ({names.NODE_PLANT} | control, set(me)),
    }
    if recorder:
        for topic in RECORDED_TOPICS:
            table[topic][1].add(RECORDER_NODE)
    return table


def shell_depth() -> int:
    """qos_depth of config/graph.yaml (the orchestrator uses the nodes' depth)."""
    return int(load_ros_parameters("/**", config_path("graph.yaml"))["qos_depth"])


def run_parameters(cfg: GraphRunConfig, scenario_file: Path, scenario_overrides: Sequence[str],
                   node_params: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The run's ros__parameters file (node-specific sections: they win over graph.yaml's)."""
    common = {"timing_mode": cfg.mode, "scenario": str(scenario_file),
              "scenario_overrides": list(scenario_overrides)}
    doc: dict[str, Any] = {
        names.NODE_PLANT: dict(common, rate=float(cfg.rate),
                               start_subscribers=graph.format_required_subscribers(
                                   {t: subs for t, (_, subs) in expected_endpoints(
                                       cfg.controller == "smc-oracle", cfg.record_dir is not None
                                   ).items() if t in PLANT_TOPICS})),
        names.NODE_OBSERVER: {"timing_mode": cfg.mode},
        names.NODE_PINN: {"timing_mode": cfg.mode, "formulation": cfg.formulation},
        names.NODE_CONTROLLER: dict(common, controller=cfg.controller, formulation=cfg.formulation),
    }
    for node, params in list(cfg.node_parameters.items()) + list(node_params.items()):
        doc.setdefault(node, {}).update(params)
    out = {}
    for node, params in doc.items():
        # An empty list is "unset" for rclpy's parameter parser; drop it.
        out[node] = {"ros__parameters": {k: v for k, v in params.items() if v != []}}
    return out


class _NoAliasDumper(yaml.SafeDumper):
    """YAML without anchors/aliases (rcl's parameter-file parser rejects aliased sequences)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_parameters(doc: Mapping[str, Any]) -> str:
    """A ros__parameters document as YAML rcl can read."""
    return yaml.dump(dict(doc), Dumper=_NoAliasDumper, sort_keys=False)


class _Observer:
    """The orchestrator's rclpy node: trace subscriptions, graph checks, start client.

    Built lazily inside :func:`run_graph` after the domain is chosen (rclpy imported here so the
    module imports without a ROS environment for ``--help``).
    """

    def __init__(self, domain_id: int, scenario: Scenario, depth: int, oracle: bool,
                 recorder: bool, say: Callable[[str], None]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from hrsg_msgs.msg import (
            FaultEstimate,
            PlantMeasurement,
            PlantTruth,
            StateEstimate,
            ValveCommand,
        )
        from hrsg_ros import convert as convert

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(names.NODE_ORCHESTRATOR, context=self.context)
        self.executor = graph.make_executor(self.context)
        self.executor.add_node(self.node)
        n = scenario.n_samples
        self.n = n
        self.builder = TraceBuilder(n)
        self.seen = {topic: [False] * (n + 1 if topic == names.TOPIC_TRUTH else n)
                     for topic in (names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH, names.TOPIC_STATE,
                                   names.TOPIC_FAULT, names.TOPIC_COMMAND)}
        self.received = {topic: 0 for topic in self.seen}
        self.last_progress = time.monotonic()
        self.plant_status: dict[str, str] = {}
        self.links: dict[str, dict[str, int]] = {}
        self.finished = False
        self._trigger = Trigger
        qos = graph.evaluation_qos(depth)

        def on(topic: str, to_signal: Callable[[Any], Any], record: Callable[[Any], None]):
            def callback(msg: Any) -> None:
                sig = to_signal(msg)
                k = sig.sample_index
                flags = self.seen[topic]
                if k > self.last_index[topic]:
                    self.last_index[topic] = k
                if self.respawns:
                    self._note_resume(topic, k)
                if 0 <= k < len(flags):
                    if not flags[k]:
                        flags[k] = True
                        self.received[topic] += 1
                        self.last_progress = time.monotonic()
                    record(sig)
            return callback

        b = self.builder
        self._subs = [
            self.node.create_subscription(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                          on(names.TOPIC_MEASUREMENT, convert.measurement_from_msg,
                                             b.record_measurement), qos),
            self.node.create_subscription(PlantTruth, names.TOPIC_TRUTH,
                                          on(names.TOPIC_TRUTH, convert.truth_from_msg,
                                             b.record_truth), qos),
            self.node.create_subscription(StateEstimate, names.TOPIC_STATE,
                                          on(names.TOPIC_STATE, convert.state_from_msg,
                                             b.record_state), qos),
            self.node.create_subscription(FaultEstimate, names.TOPIC_FAULT,
                                          on(names.TOPIC_FAULT, convert.fault_from_msg,
                                             b.record_fault), qos),
            self.node.create_subscription(ValveCommand, names.TOPIC_COMMAND,
                                          on(names.TOPIC_COMMAND, convert.command_from_msg,
                                             self._record_command), qos),
            self.node.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                          self._on_diagnostics, graph.diagnostics_qos()),
        ]
        self.start_client = self.node.create_client(Trigger, names.SERVICE_PLANT_START)
        self.expected = expected_endpoints(oracle, recorder)
        self._diag_types = (DiagnosticArray,)
        self._pub_diag = self.node.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                                    graph.diagnostics_qos())
        self.respawns: list[dict[str, Any]] = []
        self.last_index = {topic: -1 for topic in self.seen}
        self._progress_every = max(1, n // 10)
        self._say = say

    def _note_resume(self, topic: str, k: int) -> None:
        """Respawn bookkeeping: first output of the respawned node, first new command."""
        now = time.monotonic()
        for r in self.respawns:
            if r["node_output_s"] is None and topic == RESPAWN_OUTPUT[r["node"]] \
                    and now >= r["t_started"] and k > r["k_at_exit"]:
                r["node_output_s"] = now - r["t_exit"]
                self._say(f"hrsg run: {r['node']} back: first {topic} (sample {k}) "
                          f"{r['node_output_s']:.2f} s after its exit was seen")
            if r["command_s"] is None and topic == names.TOPIC_COMMAND and now >= r["t_started"] \
                    and k > r["k_at_exit"]:
                r["command_s"] = now - r["t_exit"]
                r["k_resumed"] = k

    def publish_respawn(self, node: str, count: int, max_count: int, status: int,
                        pid: int | None) -> None:
        """DiagnosticStatus ``hrsg_orchestrator: respawn`` on /diagnostics (the recorder keeps it)."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        st = DiagnosticStatus(level=DiagnosticStatus.WARN, name=DIAG_RESPAWN,
                              message=f"respawned {node} ({count}/{max_count}) after exit {status}",
                              hardware_id=node)
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("node", node), ("respawn_count", count), ("max_respawns", max_count),
            ("exit_status", status), ("pid", pid), ("last_command_index",
                                                    self.last_index[names.TOPIC_COMMAND]))]
        self._pub_diag.publish(self._diag_types[0](status=[st]))

    def _record_command(self, cmd: Any) -> None:
        self.builder.record_command(cmd)
        done = self.received[names.TOPIC_COMMAND]
        if done % self._progress_every == 0:
            self._say(f"hrsg run: {done}/{self.n} samples")

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            links = graph.parse_links(status)
            if links is not None:
                self.links[links[0]] = links[1]
                continue
            if status.name == names.DIAG_PLANT_RUN:
                self.plant_status = {kv.key: kv.value for kv in status.values}
                if status.message == "finished":
                    self.finished = True
                self.last_progress = time.monotonic()

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def missing_endpoints(self) -> list[str]:
        """What the graph still lacks (empty when every expected endpoint is visible)."""
        out = missing_endpoints(self.node, self.expected, self.links, names.TOPIC_DIAGNOSTICS)
        for sub in self._subs:
            if sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: orchestrator subscription not matched")
        if not self.start_client.service_is_ready():
            out.append(f"{names.SERVICE_PLANT_START}: service not available")
        return out

    def call_start(self) -> Any:
        return self.start_client.call_async(self._trigger.Request())

    def complete(self) -> bool:
        """Every sample of every topic received (closing truth included)."""
        return all(self.received[t] == len(flags) for t, flags in self.seen.items())

    def progress(self) -> str:
        return ", ".join(f"{t.rsplit('/', 1)[-1]} {self.received[t]}/{len(self.seen[t])}"
                         for t in self.seen)

    def stalled_at(self) -> str:
        """Which node's output is missing for the first incomplete sample."""
        producers = [(names.TOPIC_MEASUREMENT, names.NODE_PLANT), (names.TOPIC_STATE, names.NODE_OBSERVER),
                     (names.TOPIC_FAULT, names.NODE_PINN), (names.TOPIC_COMMAND, names.NODE_CONTROLLER)]
        for k in range(self.n):
            for topic, node in producers:
                if not self.seen[topic][k]:
                    return f"sample {k}: no {topic} from {node}"
        return "all samples received"

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self._rclpy.try_shutdown(context=self.context)


def child_environment(domain_id: int) -> dict[str, str]:
    """The children's environment: ours + domain, loopback discovery, unbuffered output."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
    return env


def params_files(run_params_file: Path) -> list[Path]:
    """The parameter files every node gets, in order.

    config/graph.yaml comes FIRST because it holds the only ``/**`` section: rcl ranks the
    sections of all files by their first appearance, and a ``/**`` section seen after a node's
    own section would override it. With ``/**`` first, a node's own section always wins, and
    for the same key of the same section the later file wins (run_params.yaml last).
    """
    files = [config_path("graph.yaml"), config_path("nodes.yaml")]
    safety = config_path("safety.yaml")
    if safety.is_file():
        files.append(safety)
    return files + [run_params_file]


def run_preflight(scenario_file: Path, scenario_overrides: Sequence[str],
                  run_params: Mapping[str, Any]) -> list[str]:
    """hrsg_harness.preflight over every file the nodes will read (if that module exists).

    Raises ConfigError for the first problem; returns the warnings.
    """
    if importlib.util.find_spec("hrsg_harness.preflight") is None:
        return []
    from hrsg_harness.preflight import preflight

    return list(preflight(scenario_file, scenario_overrides, run_params=run_params).warnings)


def node_argv(module: str, params_files: Sequence[Path]) -> list[str]:
    argv = [sys.executable, "-m", module, "--ros-args"]
    for f in params_files:
        argv += ["--params-file", str(f)]
    return argv


def recorder_available() -> bool:
    return importlib.util.find_spec(RECORDER_MODULE) is not None


class Signals:
    """SIGINT/SIGTERM -> a flag the supervision loop checks (main thread only)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.received = signum

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def run_graph(cfg: GraphRunConfig, echo: Callable[[str], None] | None = None) -> GraphRunResult:
    """Run the node graph once (module docstring). Raises :class:`GraphError` subclasses."""
    say = echo if echo is not None else (lambda line: print(line, file=sys.stderr, flush=True))
    scen_over, node_over = split_overrides(cfg.overrides)
    scenario_file = resolve_scenario(cfg.scenario).resolve()
    scenario = load_scenario(scenario_file, scen_over)
    if cfg.record_dir is not None and not recorder_available():
        raise GraphError(f"--record needs {RECORDER_MODULE}, which is not installed in this tree")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env_domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
    requested = cfg.domain_id if cfg.domain_id is not None else (int(env_domain) if env_domain else None)
    depth = shell_depth()
    oracle = cfg.controller == "smc-oracle"
    doc = run_parameters(cfg, scenario_file, scen_over, node_over)
    for warning in run_preflight(scenario_file, scen_over, doc):
        say(f"hrsg run: warning: {warning}")
    with DomainLease.acquire(requested) as lease, Signals() as sigs, \
            tempfile.TemporaryDirectory(prefix="hrsg-run-") as tmp:
        if names.NODE_PINN in cfg.respawn:
            # a respawned PINN resumes from its last checkpoint (hrsg_pinn.node reads it at start)
            pinn = doc.setdefault(names.NODE_PINN, {"ros__parameters": {}})["ros__parameters"]
            if not pinn.get("safety.checkpoint_path"):
                pinn["safety.checkpoint_path"] = str(Path(tmp) / "pinn_checkpoint.pt")
        params_file = Path(tmp) / "run_params.yaml"
        params_file.write_text(
            "# Written by hrsg run: the run's node parameters (win over config/graph.yaml).\n"
            + dump_parameters(doc))
        files = params_files(params_file)
        env = child_environment(lease.domain_id)
        env[ENV_RESPAWN_COUNT] = "0"
        if cfg.respawn:
            # UDP loopback only: a SIGKILLed child leaves no shared-memory segment behind that
            # a restarted one (or its peers) could trip over (docs/reliability.md)
            env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
        say(f"hrsg run: scenario {scenario.name} ({scenario.n_samples} samples of {scenario.dt_s} s), "
            f"controller {cfg.controller}, formulation {cfg.formulation}, {cfg.mode} mode"
            + (f" at rate {cfg.rate}" if cfg.mode == names.REALTIME else "")
            + f", ROS_DOMAIN_ID={lease.domain_id}")
        nodes = [ManagedProcess(name, node_argv(module, files), env, echo=say)
                 for name, module in NODE_MODULES.items()]
        extra: list[ManagedProcess] = []
        if cfg.record_dir is not None:
            extra.append(ManagedProcess(RECORDER_NODE, [
                sys.executable, "-m", RECORDER_MODULE, "--out", str(cfg.record_dir),
                "--node-name", RECORDER_NODE, "--topics", *RECORDED_TOPICS], env, echo=say))
        procs = nodes + extra
        obs: _Observer | None = None
        try:
            t0 = time.monotonic()
            obs = _Observer(lease.domain_id, scenario, depth, oracle, cfg.record_dir is not None, say)
            for p in procs:
                p.start()
                say(f"hrsg run: started {p.name} (pid {p.pid})")
            _supervise_connect(cfg, obs, procs, sigs, say)
            t_started = time.monotonic()
            say(f"hrsg run: graph connected, plant started after {t_started - t0:.1f} s")
            cpu_start = {p.name: p.cpu_s() or 0.0 for p in procs}
            own_start = time.process_time()
            _supervise_run(cfg, obs, procs, sigs, t_started, scenario, say)
            t_done = time.monotonic()
            cpu_run = {p.name: (p.cpu_s() or 0.0) - cpu_start[p.name] for p in procs}
            cpu_run[names.NODE_ORCHESTRATOR] = time.process_time() - own_start
        finally:
            # The graph first, then the recorder, so the bag sees everything the graph sent.
            # (procs, not nodes: a respawned node replaced its predecessor in procs)
            stop_all([p for p in procs if p not in extra], grace_s=cfg.grace_s)
            stop_all(extra, grace_s=cfg.grace_s)
            if obs is not None:
                obs.close()
        for p in extra:
            if p.poll() not in (0, None):
                raise NodeFailure(p.name, p.poll() or 1, p.tail(), "while closing the bag")
        for p in procs:
            if p not in extra and p.poll() != 0:
                say(f"hrsg run: warning: {p.name} exited with status {p.poll()} at shutdown")
        trace = obs.builder.build()
        wall_s = float(obs.plant_status.get("loop_wall_s", t_done - t_started))
        from hrsg_core.metrics import compute_metrics
        metrics = compute_metrics(trace, scenario, wall_s)
        return GraphRunResult(scenario=scenario, trace=trace, metrics=metrics, wall_s=wall_s,
                              startup_s=t_started - t0, plant_stats=dict(obs.plant_status),
                              received=dict(obs.received), domain_id=lease.domain_id,
                              cpu_s=cpu_run, run_params=doc, params_files=files,
                              respawns=[dict(r) for r in obs.respawns])


def check_children(procs: Sequence[ManagedProcess], when: str) -> None:
    """Raise :class:`NodeFailure` (name, exit status, last log lines) for the first child that
    has exited; ``when`` says what the graph was doing (also used by hrsg_replay.replay)."""
    for p in procs:
        status = p.poll()
        if status is not None:
            raise NodeFailure(p.name, status, p.tail(), when)


def _check_signal(sigs: Signals) -> None:
    if sigs.received is not None:
        raise Interrupted(sigs.received)


#: Seconds after which an unanswered start request is sent again (the service is idempotent).
START_RETRY_S = 2.0


def _supervise_connect(cfg: GraphRunConfig, obs: _Observer, procs: Sequence[ManagedProcess],
                       sigs: Signals, say: Callable[[str], None]) -> None:
    """Wait for every expected endpoint, then call the plant's start service until accepted."""
    deadline = time.monotonic() + cfg.connect_timeout_s
    future = None
    asked = 0.0
    last_reply = ""
    while True:
        obs.spin_once(0.05)
        _check_signal(sigs)
        check_children(procs, "while the graph was connecting")
        if future is not None and not future.done() and time.monotonic() - asked > START_RETRY_S:
            # Fast DDS may drop a reply whose path was not matched yet: ask again (idempotent).
            future = None
        if future is None:
            if not obs.missing_endpoints():
                future = obs.call_start()
                asked = time.monotonic()
        elif future.done():
            reply = future.result()
            if reply.success:
                return
            if reply.message != last_reply:
                say(f"hrsg run: plant not ready yet ({reply.message})")
            last_reply = reply.message
            future = None
        if time.monotonic() > deadline:
            detail = "\n".join(f"  {m}" for m in (obs.missing_endpoints() or [f"plant: {last_reply}"]))
            raise ConnectTimeout(f"the graph did not connect within {cfg.connect_timeout_s:g} s:\n{detail}")


class _Respawner:
    """``--respawn``: restart a listed node whose process exited, up to ``max_respawns`` times.

    The new process replaces the old one in ``procs`` (so the shutdown stops it), gets
    ``HRSG_RESPAWN_COUNT=n`` and is started ``respawn_delay_s`` after the exit was seen (the
    supervision loop keeps spinning meanwhile). Every respawn is printed, published on
    /diagnostics (``hrsg_orchestrator: respawn``) and returned in ``GraphRunResult.respawns``
    with its recovery times.
    """

    def __init__(self, cfg: GraphRunConfig, obs: _Observer, procs: list[ManagedProcess],
                 say: Callable[[str], None]) -> None:
        self.cfg = cfg
        self.obs = obs
        self.procs = procs
        self.say = say
        self.counts = {name: 0 for name in cfg.respawn}
        self.pending: dict[str, tuple[float, int, dict[str, Any]]] = {}  # name -> (due, index, rec)

    def check(self, when: str) -> None:
        now = time.monotonic()
        for i, p in enumerate(self.procs):
            if p.name in self.pending:
                continue
            status = p.poll()
            if status is None:
                continue
            if p.name not in self.counts or self.counts[p.name] >= self.cfg.max_respawns:
                if p.name in self.counts:
                    when += f"; it had been respawned {self.counts[p.name]} times (--max-respawns)"
                raise NodeFailure(p.name, status, p.tail(), when)
            self.counts[p.name] += 1
            n = self.counts[p.name]
            for line in p.tail()[-5:]:
                self.say(f"hrsg run: [{p.name} last output] {line}")
            self.say(f"hrsg run: respawning {p.name} ({n}/{self.cfg.max_respawns}) after exit "
                     f"{status}" + (f" in {self.cfg.respawn_delay_s:g} s" if self.cfg.respawn_delay_s else ""))
            rec = {"node": p.name, "count": n, "exit_status": status, "old_pid": p.pid, "pid": None,
                   "t_exit": now, "t_started": math.inf,
                   "k_at_exit": self.obs.last_index[names.TOPIC_COMMAND],
                   "node_output_s": None, "command_s": None, "k_resumed": None}
            self.obs.respawns.append(rec)
            self.pending[p.name] = (now + self.cfg.respawn_delay_s, i, rec)
        for name, (due, i, rec) in list(self.pending.items()):
            if now < due:
                continue
            del self.pending[name]
            old = self.procs[i]
            env = dict(old.env)
            env[ENV_RESPAWN_COUNT] = str(rec["count"])
            new = ManagedProcess(old.name, old.argv, env, echo=old._echo, cwd=old.cwd)
            rec["t_started"] = time.monotonic()
            new.start()
            self.procs[i] = new
            rec["pid"] = new.pid
            self.say(f"hrsg run: respawned {name} (pid {new.pid}), "
                     f"{ENV_RESPAWN_COUNT}={rec['count']}")
            self.obs.publish_respawn(name, rec["count"], self.cfg.max_respawns,
                                     rec["exit_status"], new.pid)


def _supervise_run(cfg: GraphRunConfig, obs: _Observer, procs: list[ManagedProcess],
                   sigs: Signals, t_started: float, scenario: Scenario,
                   say: Callable[[str], None] | None = None) -> None:
    """Spin until the run is complete; watch children, signals, stall and total timeouts."""
    realtime = cfg.mode == names.REALTIME
    drain_s = max(2.0, 5.0 * scenario.dt_s / cfg.rate)
    finished_at: float | None = None
    respawner = (_Respawner(cfg, obs, procs, say or (lambda line: None))
                 if cfg.respawn and realtime else None)
    while True:
        obs.spin_once(0.05)
        _check_signal(sigs)
        now = time.monotonic()
        if obs.finished and finished_at is None:
            finished_at = now
        if obs.finished and (obs.complete() or (realtime and now - finished_at > drain_s)):
            return
        if respawner is not None:
            respawner.check(f"during the run ({obs.progress()})")
        else:
            check_children(procs, f"during the run ({obs.progress()})")
        if cfg.timeout_s is not None and now - t_started > cfg.timeout_s:
            raise RunTimeout(f"the run exceeded --timeout {cfg.timeout_s:g} s ({obs.progress()}; "
                             f"{obs.stalled_at()})")
        stall = cfg.stall_timeout_s if not realtime else max(cfg.stall_timeout_s,
                                                              10.0 * scenario.dt_s / cfg.rate)
        if now - obs.last_progress > stall:
            raise RunTimeout(f"the graph stalled for {stall:g} s ({obs.progress()}; {obs.stalled_at()})")
