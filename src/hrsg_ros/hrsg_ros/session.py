"""ONE graph session: start the processes, bring them up, connect, supervise, respawn, stop.

Used by ``hrsg run`` (:func:`hrsg_bringup.orchestrator.run_graph`) and ``hrsg replay``
(:func:`hrsg_replay.graph_replay.run_replay_graph`); their trace collector and evaluator are
clients that subscribe on :attr:`GraphSession.node`. In order:

1. :meth:`GraphSession.launch`: every process (``python -m <package>.<module>``) in its own
   process group, output prefixed ``[node]``;
2. :meth:`GraphSession.bring_up`: the lifecycle manager configures every managed node, then
   activates every one, in the order they were added (data-flow order), over
   lifecycle_msgs ChangeState/GetState (:mod:`hrsg_ros.manager`);
3. :meth:`GraphSession.start_flow`: waits until the caller's ``missing()`` check (discovery
   plus link reports, no sleeps) is empty, then calls the data source's start service,
   again after :data:`START_RETRY_S` without an answer (it is idempotent);
4. :meth:`GraphSession.check` from the caller's loop: signals, exited children, respawns;
5. :meth:`GraphSession.close`: SIGINT to every node that is up (SIGTERM to one still
   starting, which then ends silently), SIGTERM after ``grace_s``, SIGKILL; the graph first,
   then the processes added with ``last=True`` (the recorder).

Failures raise :class:`GraphError` subclasses naming the node, with its last log lines.
A session with a :class:`~hrsg_ros.isolation.RunNamespace` runs every process (and its own
node) in that namespace: the data of a run never reaches another run on the same domain.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from hrsg_core import names
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_ros.diagnostics import RESPAWN_ENV
from hrsg_ros.isolation import RunNamespace
from hrsg_ros.manager import Bringup, LifecycleClient, TransitionFailure
from hrsg_ros.procs import ManagedProcess, stop_all

#: Node name -> python module of its process.
NODE_MODULES: dict[str, str] = {
    names.NODE_PLANT: "hrsg_plant_sim.node",
    names.NODE_OBSERVER: "hrsg_observer.node",
    names.NODE_PINN: "hrsg_pinn.node",
    names.NODE_CONTROLLER: "hrsg_controller.node",
}
#: The node a graph starts on request (``--diagnosis``) and its module.
DIAGNOSIS_NODE: tuple[str, str] = (names.NODE_DIAGNOSIS, "hrsg_diagnosis.node")


def add_diagnosis(doc: dict[str, dict[str, Any]], section: Mapping[str, Any]) -> None:
    """Add the diagnosis node's ``section`` to a run's {node: parameters} document and couple
    the other nodes to it: ValveHealth every sample (the observer waits for health_{k-1} in
    lockstep, as the harness feeds it), the observer takes its leak, the controller its
    heating-authority status and the safe action on a diagnosed x1 transmitter fault."""
    doc[names.NODE_DIAGNOSIS] = dict(section, publish_every_sample=True)
    doc[names.NODE_OBSERVER]["diagnosis_leak"] = True
    doc[names.NODE_CONTROLLER].update(valve_health_input=True, sensor_fault_action=True)


#: Per node that resumes its state after a respawn: its checkpoint parameter and file name.
CHECKPOINTS: dict[str, tuple[str, str]] = {
    names.NODE_PINN: ("safety.checkpoint_path", "pinn_checkpoint.pt"),
    names.NODE_DIAGNOSIS: ("checkpoint_path", "diagnosis_checkpoint.pkl"),
}


def add_checkpoints(doc: dict[str, dict[str, Any]], respawned: Sequence[str],
                    directory: str | Path) -> None:
    """Give each node of ``respawned`` that resumes from a checkpoint (:data:`CHECKPOINTS`) and
    has a section in the run's ``{node: {"ros__parameters": ...}}`` document a checkpoint
    file in ``directory``, unless its parameters name one: a respawned process then resumes
    its predecessor's state."""
    for node in respawned:
        if node in CHECKPOINTS and node in doc:
            key, file = CHECKPOINTS[node]
            values = doc[node].setdefault("ros__parameters", {})
            if not values.get(key):
                values[key] = str(Path(directory) / file)


#: Seconds after which an unanswered start request is sent again (the service is idempotent).
START_RETRY_S = 2.0


class GraphError(RuntimeError):
    """A graph run failed; the message says which node and shows its last log lines."""


def _quote(node: str, tail: Sequence[str]) -> str:
    return "\n".join(f"  [{node}] {line}" for line in list(tail)[-15:]) or "  (no output)"


class NodeFailure(GraphError):
    """A node process exited before the run finished."""

    def __init__(self, node: str, status: int, tail: Sequence[str], when: str) -> None:
        self.node = node
        self.status = status
        self.tail = list(tail)
        how = (f"was killed by signal {signal.Signals(-status).name}" if status < 0
               else f"exited with status {status}")
        super().__init__(f"node {node} {how} {when}; its last log lines:\n{_quote(node, tail)}")


class TransitionError(GraphError):
    """A node failed a lifecycle transition (a configuration error fails ``configure``)."""

    def __init__(self, failure: TransitionFailure, tail: Sequence[str]) -> None:
        self.node = failure.node
        self.transition = failure.transition
        cause = next((line for line in reversed(list(tail)) if "error" in line.lower()), "")
        super().__init__(f"{failure}" + (f": {cause.strip()}" if cause else "")
                         + f"; its last log lines:\n{_quote(failure.node, tail)}")


class ConnectTimeout(GraphError):
    """The graph did not come up or connect within the connect timeout."""


class RunTimeout(GraphError):
    """The run stalled or exceeded its time limit."""


class Interrupted(GraphError):
    """SIGINT or SIGTERM arrived; the children were stopped."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}; all nodes stopped")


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


def child_environment(domain_id: int, *, respawn: bool = False) -> dict[str, str]:
    """The children's environment: ours + domain, loopback discovery, unbuffered output.

    ``respawn`` (a graph whose nodes may be killed and restarted): the UDP loopback transport
    only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` unless the user set it), so a SIGKILLed child
    leaves no shared-memory segment behind that a restarted one or a later graph could trip
    over (docs/reliability.md)."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
    if respawn:
        env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    return env


def requested_domain(domain_id: int | None) -> int | None:
    """``domain_id``, else ``$ROS_DOMAIN_ID``, else None (a free one is leased); also keeps
    discovery on loopback unless the user set ``ROS_AUTOMATIC_DISCOVERY_RANGE``."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env_domain = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return domain_id if domain_id is not None else (int(env_domain) if env_domain else None)


def params_files(run_params_file: Path) -> list[Path]:
    """The parameter files every node gets, in order: config/graph.yaml (the only ``/**``
    section, so it must come first), nodes.yaml, safety.yaml, diagnosis.yaml (the diagnosis
    node's section), then the run's file."""
    files = [config_path("graph.yaml"), config_path("nodes.yaml")]
    for name in ("safety.yaml", "diagnosis.yaml"):
        optional = config_path(name)
        if optional.is_file():
            files.append(optional)
    return files + [run_params_file]


def node_argv(module: str, params_files: Sequence[Path]) -> list[str]:
    """``python -m MODULE --ros-args --params-file F ...``."""
    argv = [sys.executable, "-m", module, "--ros-args"]
    for f in params_files:
        argv += ["--params-file", str(f)]
    return argv


class _NoAliasDumper(yaml.SafeDumper):
    """YAML without anchors/aliases (rcl's parameter-file parser rejects aliased sequences)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_parameters(doc: Mapping[str, Any]) -> str:
    """A ros__parameters document as YAML rcl can read."""
    return yaml.dump(dict(doc), Dumper=_NoAliasDumper, sort_keys=False)


def shell_depth() -> int:
    """qos_depth of config/graph.yaml (the session's readers use the nodes' depth)."""
    return int(load_ros_parameters("/**", config_path("graph.yaml"))["qos_depth"])


def _error_tail(proc: ManagedProcess, wait_s: float = 2.0) -> list[str]:
    """``proc``'s last lines once one says "error" (the node logs it before it answers the
    transition, the reader thread may not have read it yet), or after ``wait_s``."""
    deadline = time.monotonic() + wait_s
    while True:
        tail = proc.tail(wait_s=0.5)
        if any("error" in line.lower() for line in tail) or time.monotonic() > deadline:
            return tail
        time.sleep(0.02)


def check_children(procs: Sequence[ManagedProcess], when: str) -> None:
    """Raise :class:`NodeFailure` (name, exit status, last log lines) for the first child that
    has exited; ``when`` says what the graph was doing."""
    for p in procs:
        status = p.poll()
        if status is not None:
            raise NodeFailure(p.name, status, p.tail(), when)


class GraphSession:
    """One graph of node processes and the session's own rclpy node (module docstring).

    ``namespace``: the run's namespace, applied to the session's node and to every process
    added (the plain names by default).
    """

    def __init__(self, label: str, node_name: str, domain_id: int, sigs: Signals,
                 say: Callable[[str], None], connect_timeout_s: float = 60.0,
                 grace_s: float = 8.0, namespace: RunNamespace | None = None) -> None:
        import rclpy  # lazy: rclpy
        from rclpy.context import Context  # lazy: rclpy
        from rclpy.signals import SignalHandlerOptions  # lazy: rclpy

        from hrsg_ros.entry import make_executor  # lazy: rclpy

        self.label = label
        self.say = say
        self.sigs = sigs
        self.connect_timeout_s = connect_timeout_s
        self.grace_s = grace_s
        self._rclpy = rclpy
        self.namespace = namespace if namespace is not None else RunNamespace()
        self.context = Context()
        ros_args = self.namespace.ros_args()
        rclpy.init(context=self.context, domain_id=domain_id,
                   args=[label, *ros_args] if ros_args else None,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        #: the graph's processes (stopped first) and those stopped after them
        self.procs: list[ManagedProcess] = []
        self.last: list[ManagedProcess] = []
        #: processes whose exit does not fail the session (the live view): reported, then
        #: dropped from the session
        self.optional: set[str] = set()
        self._clients: dict[str, LifecycleClient] = {}
        self._pending: list[Bringup] = []
        self.respawner: Respawner | None = None
        #: True once the data source accepted the start (:meth:`start_flow`)
        self.flowing = False
        self.t0 = time.monotonic()
        self._params_dir: tempfile.TemporaryDirectory[str] | None = None
        self._params_copies: dict[Path, Path] = {}

    # --- processes ------------------------------------------------------------------------
    def add(self, proc: ManagedProcess, *, last: bool = False,
            optional: bool = False) -> ManagedProcess:
        """Add a managed node process (lifecycle order = order of adding). In a namespace, its
        ``--params-file`` files are replaced by namespaced copies and it gets the namespace
        arguments. ``optional``: once the data flows, its exit is reported and the graph goes on
        without it (:meth:`check`)."""
        if self.namespace.namespace:
            argv = list(proc.argv)
            for i, arg in enumerate(argv[:-1]):
                if arg == "--params-file":
                    argv[i + 1] = str(self._namespaced_params(Path(argv[i + 1])))
            proc.argv = argv + self.namespace.ros_args()
        (self.last if last else self.procs).append(proc)
        self._clients[proc.name] = LifecycleClient(self.node, proc.name)
        if optional:
            self.optional.add(proc.name)
        return proc

    def _namespaced_params(self, path: Path) -> Path:
        """A copy of the parameter file ``path`` with its node keys in the run's namespace."""
        if self._params_dir is None:
            self._params_dir = tempfile.TemporaryDirectory(prefix="hrsg-ns-params-")
        out = Path(self._params_dir.name) / f"{len(self._params_copies)}-{path.name}"
        if path not in self._params_copies:
            doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
            out.write_text(dump_parameters({self.namespace.params_key(str(k)): v
                                            for k, v in doc.items()}), encoding="utf-8")
            self._params_copies[path] = out
        return self._params_copies[path]

    def all_procs(self) -> list[ManagedProcess]:
        return self.procs + self.last

    def launch(self) -> None:
        """Start every process."""
        self.t0 = time.monotonic()
        for p in self.all_procs():
            p.start()
            self.say(f"{self.label}: started {p.name} (pid {p.pid})")

    def spin_once(self, timeout_s: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        for p in self.all_procs():
            if not p.up and self._clients[p.name].ready():
                p.up = True

    def check(self, when: str) -> None:
        """Raise :class:`Interrupted` after a signal, :class:`NodeFailure` for an exited child
        (unless the respawner restarts it), :class:`TransitionError` for a failed bring-up."""
        if self.sigs.received is not None:
            raise Interrupted(self.sigs.received)
        if self.flowing:
            self._drop_exited_optional(when)
        if self.respawner is not None:
            self.respawner.check(when)
        else:
            check_children(self.all_procs(), when)
        for bringup in list(self._pending):
            if self._step(bringup):
                self._pending.remove(bringup)

    def _drop_exited_optional(self, when: str) -> None:
        for group in (self.procs, self.last):
            for p in [p for p in group if p.name in self.optional and p.poll() is not None]:
                for line in p.tail()[-5:]:
                    self.say(f"{self.label}: [{p.name} last output] {line}")
                self.say(f"{self.label}: warning: {p.name} exited with status {p.poll()} "
                         f"{when}; the graph goes on without it")
                group.remove(p)

    def _step(self, bringup: Bringup) -> bool:
        try:
            return bringup.step()
        except TransitionFailure as exc:
            proc = next(p for p in self.all_procs() if p.name == exc.node)
            raise TransitionError(exc, _error_tail(proc)) from None

    def deadline(self) -> float:
        """When the connect timeout ends (counted from :meth:`launch`)."""
        return self.t0 + self.connect_timeout_s

    def _timeout(self, what: Sequence[str], noun: str = "graph") -> ConnectTimeout:
        detail = "\n".join(f"  {m}" for m in what)
        return ConnectTimeout(f"the {noun} did not connect within {self.connect_timeout_s:g} s:"
                              f"\n{detail}")

    # --- lifecycle ------------------------------------------------------------------------
    def bring_up(self, noun: str = "graph") -> None:
        """Configure every node, then activate every node, in order (blocking, spinning)."""
        for transition in ("configure", "activate"):
            for p in self.all_procs():
                bringup = Bringup(self._clients[p.name], [transition])
                while not self._step(bringup):
                    self.spin_once()
                    self.check(f"while the {noun} was starting ({transition} {p.name})")
                    if time.monotonic() > self.deadline():
                        raise self._timeout([bringup.waiting_for()], noun)

    def bring_up_later(self, name: str) -> None:
        """Configure and activate ``name`` (a respawned process) from :meth:`check`."""
        self._pending.append(Bringup(self._clients[name], ["configure", "activate"]))

    # --- data flow ------------------------------------------------------------------------
    def start_flow(self, missing: Callable[[], list[str]], service: str,
                   guard: Callable[[], None] | None = None, noun: str = "graph") -> None:
        """Wait until ``missing()`` is empty, then call the std_srvs/Trigger ``service`` (its
        plain name, resolved in the run's namespace) until it accepts. ``guard()`` may raise to
        abort (called every loop)."""
        from std_srvs.srv import Trigger  # lazy: rclpy

        client = self.node.create_client(Trigger, self.namespace.resolve(service))
        future: Any = None
        asked = 0.0
        last_reply = ""
        while True:
            self.spin_once()
            self.check(f"while the {noun} was connecting")
            if guard is not None:
                guard()
            late = time.monotonic() - asked > START_RETRY_S
            if future is not None and not future.done() and late:
                future = None  # Fast DDS may drop a reply whose path was not matched yet
            if future is None:
                if not missing() and client.service_is_ready():
                    future, asked = client.call_async(Trigger.Request()), time.monotonic()
            elif future.done():
                reply = future.result()
                if reply.success:
                    self.node.destroy_client(client)
                    self.flowing = True
                    return
                if reply.message != last_reply:
                    self.say(f"{self.label}: {service} not ready yet ({reply.message})")
                last_reply = reply.message
                future = None
            if time.monotonic() > self.deadline():
                why = missing() or ([f"{service}: service not available"]
                                    if not client.service_is_ready() else [last_reply])
                raise self._timeout(why, noun)

    # --- stop -----------------------------------------------------------------------------
    def close_processes(self) -> None:
        """Stop the graph, then the ``last`` processes (every child reaped)."""
        try:
            stop_all(self.procs, grace_s=self.grace_s)
        finally:
            stop_all(self.last, grace_s=self.grace_s)

    def close(self) -> None:
        """:meth:`close_processes`, then destroy the session node."""
        try:
            self.close_processes()
        finally:
            try:
                self.executor.shutdown(timeout_sec=1.0)
                self.node.destroy_node()
            finally:
                self._rclpy.try_shutdown(context=self.context)
                if self._params_dir is not None:
                    self._params_dir.cleanup()

    def __enter__(self) -> GraphSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Respawner:
    """Restarts a listed node whose process exited, up to ``max_respawns`` times each.

    The new process replaces the old one in the session, gets ``HRSG_RESPAWN_COUNT=n``, is
    started ``delay_s`` after the exit was seen and is configured and activated by the session.
    ``on_exit(proc, status, count)`` returns the respawn record (a dict, kept in
    :attr:`records`); ``on_started(record, proc)`` is called once the new process runs.
    """

    def __init__(self, session: GraphSession, nodes: Sequence[str], delay_s: float,
                 max_respawns: int, on_exit: Callable[[ManagedProcess, int, int], dict[str, Any]],
                 on_started: Callable[[dict[str, Any], ManagedProcess], None]) -> None:
        self.session = session
        self.delay_s = delay_s
        self.max_respawns = max_respawns
        self.on_exit = on_exit
        self.on_started = on_started
        self.counts = {name: 0 for name in nodes}
        self.records: list[dict[str, Any]] = []
        self._due: dict[str, tuple[float, dict[str, Any]]] = {}

    def check(self, when: str) -> None:
        """Raise :class:`NodeFailure` for an exited child that may not be respawned; schedule
        and start the respawns."""
        s = self.session
        now = time.monotonic()
        for p in s.all_procs():
            status = p.poll()
            if p.name in self._due or status is None:
                continue
            if p.name not in self.counts or self.counts[p.name] >= self.max_respawns:
                if p.name in self.counts:
                    when += f"; it had been respawned {self.counts[p.name]} times (--max-respawns)"
                raise NodeFailure(p.name, status, p.tail(), when)
            self.counts[p.name] += 1
            n = self.counts[p.name]
            for line in p.tail()[-5:]:
                s.say(f"{s.label}: [{p.name} last output] {line}")
            s.say(f"{s.label}: respawning {p.name} ({n}/{self.max_respawns}) after exit {status}"
                  + (f" in {self.delay_s:g} s" if self.delay_s else ""))
            rec = self.on_exit(p, status, n)
            rec.setdefault("t_started", math.inf)
            self.records.append(rec)
            self._due[p.name] = (now + self.delay_s, rec)
        for name, (due, rec) in list(self._due.items()):
            if now < due:
                continue
            del self._due[name]
            group = s.procs if any(p.name == name for p in s.procs) else s.last
            i = next(j for j, p in enumerate(group) if p.name == name)
            old = group[i]
            env = dict(old.env)
            env[RESPAWN_ENV] = str(self.counts[name])
            new = ManagedProcess(old.name, old.argv, env, echo=old.echo, cwd=old.cwd)
            rec["t_started"] = time.monotonic()
            new.start()
            group[i] = new
            s.bring_up_later(name)
            s.say(f"{s.label}: respawned {name} (pid {new.pid}), "
                  f"{RESPAWN_ENV}={self.counts[name]}")
            self.on_started(rec, new)
