"""``hrsg run``: the four nodes as separate processes in ONE graph session, plus a trace collector.

:func:`run_graph` loads the scenario (with ``--set`` overrides), claims a ROS domain
(:func:`hrsg_ros.isolation.claim_domain`; DDS on loopback), writes ``run_params.yaml``, starts
the plant, SMO, PINN and controller (and the recorder with ``--record``) as ``python -m
<pkg>.node`` in a :class:`~hrsg_ros.session.GraphSession`, brings them up, starts the plant,
collects every message into a :class:`~hrsg_core.trace.TraceBuilder`, stops the children, and
returns the trace, the metrics (:func:`hrsg_core.metrics.compute_metrics`) and the plant's run
statistics.

Failures raise :class:`~hrsg_ros.session.GraphError` subclasses naming the node and showing
its last log lines (all in :mod:`hrsg_ros.session`): a child that exits (``NodeFailure``), a
lifecycle transition that fails (``TransitionError``), a graph that does not connect
(``ConnectTimeout``), a run that stalls or exceeds ``timeout_s`` (``RunTimeout``); a domain in
use :class:`~hrsg_ros.isolation.DomainInUse`. SIGINT/SIGTERM raise ``Interrupted`` after the
children are stopped. No child process outlives :func:`run_graph`.

The steps in full: docs/method-notes.md, "Command line and tools", ``hrsg_bringup/orchestrator.py``.
"""
from __future__ import annotations

import importlib.util
import math
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hrsg_bags.provenance import simulator_custom_data
from hrsg_core import names
from hrsg_core.config import ConfigError, check_choice
from hrsg_core.health import Level
from hrsg_core.metrics import compute_metrics
from hrsg_core.params import split_set_items
from hrsg_core.signals import ValveHealth
from hrsg_core.trace import Trace, TraceBuilder
from hrsg_live.address import LiveAddress
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import Scenario, load_scenario, resolve_scenario
from hrsg_ros import qos as qos_mod
from hrsg_ros.gate import (
    format_required_subscribers,
    missing_endpoints,
    reader_unmatched,
    take_links,
)
from hrsg_ros.isolation import claim_domain
from hrsg_ros.procs import ManagedProcess
from hrsg_ros.session import (
    DIAGNOSIS_NODE,
    NODE_MODULES,
    GraphError,
    GraphSession,
    NodeFailure,
    Respawner,
    RunTimeout,
    Signals,
    add_checkpoints,
    add_diagnosis,
    child_environment,
    dump_parameters,
    node_argv,
    params_files,
    requested_domain,
    shell_depth,
)

CONTROLLERS: tuple[str, ...] = names.CONTROLLERS
FORMULATIONS: tuple[str, ...] = ("paper", "default")

#: Module of the recorder process (node name :data:`hrsg_core.names.NODE_RECORDER`).
RECORDER_MODULE = "hrsg_recorder.recorder"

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
    names.NODE_DIAGNOSIS: names.TOPIC_VALVE_HEALTH,
}
#: DiagnosticStatus.name of the orchestrator's respawn records on /diagnostics.
DIAG_RESPAWN = f"{names.NODE_ORCHESTRATOR}: respawn"
#: Environment variable giving a child its respawn count (0 = first start).
ENV_RESPAWN_COUNT = "HRSG_RESPAWN_COUNT"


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
    estimator: str = names.ESTIMATORS[0]
    mode: str = names.LOCKSTEP
    rate: float = 1.0
    overrides: tuple[str, ...] = ()
    record_dir: Path | None = None
    timeout_s: float | None = None
    connect_timeout_s: float = 60.0
    stall_timeout_s: float = 60.0
    domain_id: int | None = None
    #: run beside other graphs on the domain, in a namespace of its own (docs/graph.md)
    share_domain: bool = False
    grace_s: float = 8.0
    node_parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: realtime only: nodes restarted when their process exits (docs/reliability.md)
    respawn: tuple[str, ...] = ()
    respawn_delay_s: float = 1.0
    max_respawns: int = 3
    #: also run the valve diagnosis node; the observer takes its leak estimate (docs/graph.md)
    diagnosis: bool = False
    #: ``--live``: serve every topic over the Foxglove WebSocket here (docs/live.md)
    live: LiveAddress | None = None

    def __post_init__(self) -> None:
        check_choice("--controller", self.controller, CONTROLLERS)
        check_choice("--formulation", self.formulation, FORMULATIONS)
        check_choice("--estimator", self.estimator, names.ESTIMATORS)
        check_choice("--mode", self.mode, names.TIMING_MODES)
        if not (0.01 <= self.rate <= 1000.0):
            raise ConfigError("--rate", str(self.rate), "must be in [0.01, 1000]")
        from hrsg_harness.preflight import check_respawn  # lazy: startup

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
    valve_health: dict[str, Any] | None = None   # --diagnosis: the last ValveHealth, key fields


def split_overrides(items: Sequence[str]) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """``--set`` items -> (scenario overrides, {node: {param: value}})."""
    return split_set_items(items, (*NODE_MODULES, DIAGNOSIS_NODE[0]))


#: The topics the plant publishes (its start check covers their subscribers).
PLANT_TOPICS: tuple[str, ...] = (names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH, names.TOPIC_CLOCK)


def recorded_topics(diagnosis: bool) -> tuple[str, ...]:
    """The topics the recorder records: everything the graph carries."""
    return RECORDED_TOPICS + ((names.TOPIC_VALVE_HEALTH,) if diagnosis else ())


def expected_endpoints(oracle: bool, recorder: bool, diagnosis: bool = False,
                       live: bool = False) -> dict[str, tuple[set[str], set[str]]]:
    """topic -> (publisher nodes, subscriber nodes) of a connected graph (``live``: the live
    view subscribes to every topic)."""
    control = {names.NODE_OBSERVER, names.NODE_PINN, names.NODE_CONTROLLER}
    if diagnosis:
        control.add(names.NODE_DIAGNOSIS)
    me = {names.NODE_ORCHESTRATOR}
    table = {
        names.TOPIC_MEASUREMENT: ({names.NODE_PLANT}, control | me),
        names.TOPIC_TRUTH: ({names.NODE_PLANT},
                            me | ({names.NODE_CONTROLLER} if oracle else set())),
        names.TOPIC_STATE: ({names.NODE_OBSERVER}, {names.NODE_PINN, names.NODE_CONTROLLER} | me),
        names.TOPIC_FAULT: ({names.NODE_PINN}, {names.NODE_OBSERVER, names.NODE_CONTROLLER} | me),
        names.TOPIC_COMMAND: ({names.NODE_CONTROLLER}, {names.NODE_PLANT} | me),
        # every node on sim time has a /clock subscription (rclpy's TimeSource)
        names.TOPIC_CLOCK: ({names.NODE_PLANT}, set(control)),
        # run status and every node's link status (LinkReporter)
        names.TOPIC_DIAGNOSTICS: ({names.NODE_PLANT} | control, set(me)),
    }
    if diagnosis:
        table[names.TOPIC_VALVE_HEALTH] = ({names.NODE_DIAGNOSIS},
                                           {names.NODE_OBSERVER, names.NODE_CONTROLLER} | me)
    if recorder:
        for topic in recorded_topics(diagnosis):
            table[topic][1].add(names.NODE_RECORDER)
    if live:
        for _, subs in table.values():
            subs.add(names.NODE_LIVE)
    return table


def run_parameters(cfg: GraphRunConfig, scenario_file: Path, scenario_overrides: Sequence[str],
                   node_params: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The run's ros__parameters file (node-specific sections: they win over graph.yaml's)."""
    common = {"timing_mode": cfg.mode, "scenario": str(scenario_file),
              "scenario_overrides": list(scenario_overrides)}
    endpoints = expected_endpoints(cfg.controller == names.CONTROLLER_ORACLE,
                                   cfg.record_dir is not None, cfg.diagnosis,
                                   cfg.live is not None)
    doc: dict[str, Any] = {
        names.NODE_PLANT: dict(common, rate=float(cfg.rate),
                               start_subscribers=format_required_subscribers(
                                   {t: subs for t, (_, subs) in endpoints.items()
                                    if t in PLANT_TOPICS})),
        names.NODE_OBSERVER: {"timing_mode": cfg.mode},
        names.NODE_PINN: {"timing_mode": cfg.mode, "formulation": cfg.formulation,
                          "estimator": cfg.estimator},
        names.NODE_CONTROLLER: dict(common, controller=cfg.controller, formulation=cfg.formulation),
    }
    if cfg.diagnosis:
        add_diagnosis(doc, common)
    for node, params in list(cfg.node_parameters.items()) + list(node_params.items()):
        doc.setdefault(node, {}).update(params)
    out = {}
    for node, params in doc.items():
        # An empty list is "unset" for rclpy's parameter parser; drop it.
        out[node] = {"ros__parameters": {k: v for k, v in params.items() if v != []}}
    return out


class _TraceCollector:
    """The run's trace client of the session: data subscriptions, link reports, respawn records.

    Subscribes on the session's node to every data topic (evaluation QoS) and /diagnostics.
    """

    def __init__(self, node: Any, scenario: Scenario, depth: int, oracle: bool,
                 recorder: bool, say: Callable[[str], None], diagnosis: bool = False,
                 live: bool = False) -> None:
        from hrsg_msgs.msg import (  # lazy: rclpy
            FaultEstimate,
            PlantMeasurement,
            PlantTruth,
            StateEstimate,
            ValveCommand,
        )
        from hrsg_ros import convert as convert  # lazy: rclpy

        self.node = node
        n = scenario.n_samples
        self.n = n
        self.builder = TraceBuilder(n)
        # with the diagnosis, its ValveHealth of every sample too (no node waits for the
        # last one, so it can come after the last command)
        self.seen = {topic: [False] * (n + 1 if topic == names.TOPIC_TRUTH else n)
                     for topic in (names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH, names.TOPIC_STATE,
                                   names.TOPIC_FAULT, names.TOPIC_COMMAND,
                                   *((names.TOPIC_VALVE_HEALTH,) if diagnosis else ()))}
        self.received = {topic: 0 for topic in self.seen}
        self.last_progress = time.monotonic()
        self.plant_status: dict[str, str] = {}
        self.links: dict[str, dict[str, int]] = {}
        self.finished = False
        qos = qos_mod.evaluation_qos(depth)

        def on(topic: str, to_signal: Callable[[Any], Any],
               record: Callable[[Any], None]) -> Callable[[Any], None]:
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
        data: list[tuple[Any, str, Callable[..., Any], Callable[[Any], None]]] = [
                (PlantMeasurement, names.TOPIC_MEASUREMENT, convert.measurement_from_msg,
                 b.record_measurement),
                (PlantTruth, names.TOPIC_TRUTH, convert.truth_from_msg, b.record_truth),
                (StateEstimate, names.TOPIC_STATE, convert.state_from_msg, b.record_state),
                (FaultEstimate, names.TOPIC_FAULT, convert.fault_from_msg, b.record_fault),
                (ValveCommand, names.TOPIC_COMMAND, convert.command_from_msg,
                 self._record_command)]
        if diagnosis:
            from hrsg_msgs.msg import ValveHealth as ValveHealthMsg  # lazy: rclpy

            data.append((ValveHealthMsg, names.TOPIC_VALVE_HEALTH, convert.valve_health_from_msg,
                         self._record_valve_health))
        #: the newest valve diagnosis (``--diagnosis``) and how many ValveHealth arrived
        self.valve_health: ValveHealth | None = None
        self.valve_health_count = 0
        self._subs = [self.node.create_subscription(typ, topic, on(topic, conv, record), qos)
                      for typ, topic, conv, record in data]
        self._subs.append(self.node.create_subscription(
            DiagnosticArray, names.TOPIC_DIAGNOSTICS, self._on_diagnostics,
            qos_mod.diagnostics_qos()))
        self.expected = expected_endpoints(oracle, recorder, diagnosis, live)
        self._diag_types = (DiagnosticArray,)
        self._pub_diag = self.node.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                                    qos_mod.diagnostics_qos())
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
        """DiagnosticStatus ``hrsg_orchestrator: respawn`` on /diagnostics (recorded)."""
        st = DiagnosticStatus(level=DiagnosticStatus.WARN, name=DIAG_RESPAWN,
                              message=f"respawned {node} ({count}/{max_count}) after exit {status}",
                              hardware_id=node)
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("node", node), ("respawn_count", count), ("max_respawns", max_count),
            ("exit_status", status), ("pid", pid), ("last_command_index",
                                                    self.last_index[names.TOPIC_COMMAND]))]
        self._pub_diag.publish(self._diag_types[0](status=[st]))

    def _record_valve_health(self, h: ValveHealth) -> None:
        self.valve_health_count += 1
        if self.valve_health is None or h.sample_index >= self.valve_health.sample_index:
            self.valve_health = h

    def _record_command(self, cmd: Any) -> None:
        self.builder.record_command(cmd)
        done = self.received[names.TOPIC_COMMAND]
        if done % self._progress_every == 0:
            self._say(f"hrsg run: {done}/{self.n} samples")

    def _on_diagnostics(self, msg: Any) -> None:
        for status in take_links(msg, self.links):
            if status.name == names.DIAG_PLANT_RUN:
                self.plant_status = {kv.key: kv.value for kv in status.values}
                if status.message == "finished":
                    self.finished = True
                self.last_progress = time.monotonic()

    def missing_endpoints(self) -> list[str]:
        """What the graph still lacks (empty when every expected endpoint is visible)."""
        out = missing_endpoints(self.node, self.expected, self.links)
        out += reader_unmatched(self.expected, self.links, names.NODE_RECORDER)
        out += reader_unmatched(self.expected, self.links, names.NODE_LIVE)
        for sub in self._subs:
            if sub.get_publisher_count() < 1:
                out.append(f"{sub.topic_name}: orchestrator subscription not matched")
        return out

    def complete(self) -> bool:
        """Every sample of every topic received (closing truth included)."""
        return all(self.received[t] == len(flags) for t, flags in self.seen.items())

    def progress(self) -> str:
        return ", ".join(f"{t.rsplit('/', 1)[-1]} {self.received[t]}/{len(self.seen[t])}"
                         for t in self.seen)

    def stalled_at(self) -> str:
        """Which node's output is missing for the first incomplete sample."""
        producers = [(names.TOPIC_MEASUREMENT, names.NODE_PLANT),
                     (names.TOPIC_STATE, names.NODE_OBSERVER),
                     (names.TOPIC_FAULT, names.NODE_PINN),
                     (names.TOPIC_COMMAND, names.NODE_CONTROLLER),
                     (names.TOPIC_VALVE_HEALTH, names.NODE_DIAGNOSIS)]
        for k in range(self.n):
            for topic, node in producers:
                if topic in self.seen and not self.seen[topic][k]:
                    return f"sample {k}: no {topic} from {node}"
        return "all samples received"


def run_preflight(scenario_file: Path, scenario_overrides: Sequence[str],
                  run_params: Mapping[str, Any]) -> list[str]:
    """hrsg_harness.preflight over every file the nodes will read.

    Raises ConfigError for the first problem; returns the warnings.
    """
    from hrsg_harness.preflight import preflight  # lazy: startup

    return list(preflight(scenario_file, scenario_overrides, run_params=run_params).warnings)


def recorder_available() -> bool:
    return importlib.util.find_spec(RECORDER_MODULE) is not None


def run_graph(cfg: GraphRunConfig, echo: Callable[[str], None] | None = None) -> GraphRunResult:
    """Run the node graph once (module docstring). Raises :class:`GraphError` subclasses."""
    say = echo if echo is not None else (lambda line: print(line, file=sys.stderr, flush=True))
    scen_over, node_over = split_overrides(cfg.overrides)
    scenario_file = resolve_scenario(cfg.scenario).resolve()
    scenario = load_scenario(scenario_file, scen_over)
    if cfg.record_dir is not None and not recorder_available():
        raise GraphError(f"--record needs {RECORDER_MODULE}, which is not installed in this tree")
    requested = requested_domain(cfg.domain_id)
    depth = shell_depth()
    oracle = cfg.controller == "smc-oracle"
    doc = run_parameters(cfg, scenario_file, scen_over, node_over)
    for warning in run_preflight(scenario_file, scen_over, doc):
        say(f"hrsg run: warning: {warning}")
    with claim_domain(requested, cfg.share_domain) as claim, Signals() as sigs, \
            tempfile.TemporaryDirectory(prefix="hrsg-run-") as tmp:
        # a respawned PINN or diagnosis resumes from its predecessor's checkpoint
        add_checkpoints(doc, cfg.respawn, tmp)
        params_file = Path(tmp) / "run_params.yaml"
        params_file.write_text(
            "# Written by hrsg run: the run's node parameters (win over config/graph.yaml).\n"
            + dump_parameters(doc))
        files = params_files(params_file)
        env = child_environment(claim.domain_id, respawn=bool(cfg.respawn))
        env[ENV_RESPAWN_COUNT] = "0"
        say(f"hrsg run: scenario {scenario.name} ({scenario.n_samples} samples of "
            f"{scenario.dt_s} s), "
            f"controller {cfg.controller}, formulation {cfg.formulation}, {cfg.mode} mode"
            + (f" at rate {cfg.rate}" if cfg.mode == names.REALTIME else "")
            + f", {claim.describe()}")
        with GraphSession("hrsg run", names.NODE_ORCHESTRATOR, claim.domain_id, sigs, say,
                          cfg.connect_timeout_s, cfg.grace_s,
                          namespace=claim.namespace) as session:
            modules = list(NODE_MODULES.items())
            if cfg.diagnosis:
                modules.append(DIAGNOSIS_NODE)
            for name, module in modules:
                session.add(ManagedProcess(name, node_argv(module, files), env, echo=say))
            if cfg.record_dir is not None:
                from hrsg_recorder import recorder as bag_recorder  # lazy: startup

                session.add(ManagedProcess(names.NODE_RECORDER, bag_recorder.command(
                    cfg.record_dir, recorded_topics(cfg.diagnosis),
                    custom_data=simulator_custom_data(), expected_samples=scenario.n_samples),
                    env, echo=say), last=True)
            if cfg.live is not None:
                from hrsg_live import node as live_node  # lazy: startup

                session.add(ManagedProcess(names.NODE_LIVE, live_node.command(
                    cfg.live, str(scenario_file), scen_over, depth=depth), env, echo=say),
                    last=True, optional=True)
            trace = _TraceCollector(session.node, scenario, depth, oracle,
                                    cfg.record_dir is not None, say, cfg.diagnosis,
                                    cfg.live is not None)
            session.launch()
            session.bring_up()
            session.start_flow(trace.missing_endpoints, names.SERVICE_PLANT_START)
            t_started = time.monotonic()
            t0 = session.t0
            say(f"hrsg run: graph connected, plant started after {t_started - t0:.1f} s")
            procs = session.all_procs()
            cpu_start = {p.name: p.cpu_s() or 0.0 for p in procs}
            own_start = time.process_time()
            if cfg.respawn and cfg.mode == names.REALTIME:
                session.respawner = _respawner(cfg, session, trace)
            _supervise_run(cfg, session, trace, t_started, scenario)
            t_done = time.monotonic()
            cpu_run = {p.name: (p.cpu_s() or 0.0) - cpu_start.get(p.name, 0.0)
                       for p in session.all_procs()}
            cpu_run[names.NODE_ORCHESTRATOR] = time.process_time() - own_start
            session.close_processes()
            for p in session.last:
                if p.poll() not in (0, None):
                    raise NodeFailure(p.name, p.poll() or 1, p.tail(), "while closing the bag")
            for p in session.procs:
                if p.poll() != 0:
                    say(f"hrsg run: warning: {p.name} exited with status {p.poll()} at shutdown")
        built = trace.builder.build()
        wall_s = float(trace.plant_status.get("loop_wall_s", t_done - t_started))
        metrics = compute_metrics(built, scenario, wall_s, valve=load_model_config().valve)
        return GraphRunResult(scenario=scenario, trace=built, metrics=metrics, wall_s=wall_s,
                              startup_s=t_started - t0, plant_stats=dict(trace.plant_status),
                              received=dict(trace.received), domain_id=claim.domain_id,
                              cpu_s=cpu_run, run_params=doc, params_files=files,
                              respawns=[dict(r) for r in trace.respawns],
                              valve_health=valve_health_summary(trace.valve_health,
                                                                trace.valve_health_count))


def valve_health_summary(h: ValveHealth | None, count: int) -> dict[str, Any] | None:
    """The key fields of one sample's valve diagnosis (JSON-ready: non-finite numbers as None)
    and how many ValveHealth messages arrived."""
    if h is None:
        return None

    def num(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    return {"sample_index": h.sample_index, "fault_class": h.fault_class,
            "class_confidence": h.class_confidence, "level": h.level,
            "level_name": Level(h.level).name, "judged": h.judged,
            "phi_hat": num(h.phi_hat), "leak_hat_kg_s": num(h.leak_hat_kg_s),
            "time_to_threshold_h": num(h.time_to_threshold_h), "message": h.message,
            "messages_received": int(count)}


def _respawner(cfg: GraphRunConfig, session: GraphSession, trace: _TraceCollector) -> Respawner:
    """``--respawn``: the session's respawner with the run's records (docs/reliability.md)."""

    def on_exit(proc: ManagedProcess, status: int, count: int) -> dict[str, Any]:
        rec = {"node": proc.name, "count": count, "exit_status": status, "old_pid": proc.pid,
               "pid": None, "t_exit": time.monotonic(),
               "k_at_exit": trace.last_index[names.TOPIC_COMMAND],
               "node_output_s": None, "command_s": None, "k_resumed": None}
        trace.respawns.append(rec)
        return rec

    def on_started(rec: dict[str, Any], proc: ManagedProcess) -> None:
        rec["pid"] = proc.pid
        trace.publish_respawn(proc.name, rec["count"], cfg.max_respawns, rec["exit_status"],
                              proc.pid)

    return Respawner(session, cfg.respawn, cfg.respawn_delay_s, cfg.max_respawns, on_exit,
                     on_started)


def _supervise_run(cfg: GraphRunConfig, session: GraphSession, trace: _TraceCollector,
                   t_started: float, scenario: Scenario) -> None:
    """Spin until the run is complete; the session watches signals, children and respawns;
    here: the stall and total timeouts."""
    realtime = cfg.mode == names.REALTIME
    drain_s = max(2.0, 5.0 * scenario.dt_s / cfg.rate)
    finished_at: float | None = None
    stall = (cfg.stall_timeout_s if not realtime
             else max(cfg.stall_timeout_s, 10.0 * scenario.dt_s / cfg.rate))
    while True:
        session.spin_once()
        now = time.monotonic()
        if trace.finished and finished_at is None:
            finished_at = now
        drained = realtime and finished_at is not None and now - finished_at > drain_s
        if finished_at is not None and (trace.complete() or drained):
            return
        session.check(f"during the run ({trace.progress()})")
        if cfg.timeout_s is not None and now - t_started > cfg.timeout_s:
            raise RunTimeout(f"the run exceeded --timeout {cfg.timeout_s:g} s ({trace.progress()}; "
                             f"{trace.stalled_at()})")
        if now - trace.last_progress > stall:
            raise RunTimeout(f"the graph stalled for {stall:g} s ({trace.progress()}; "
                             f"{trace.stalled_at()})")
