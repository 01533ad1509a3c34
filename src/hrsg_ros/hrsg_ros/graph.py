"""What the four nodes and the orchestrator share: names, QoS, shell parameters, buffers, main().

Topics (see docs/graph.md for the full table)::

    hrsg_plant_sim  --/hrsg/measurement-->    hrsg_observer, hrsg_pinn, hrsg_controller
    hrsg_observer   --/hrsg/state_estimate--> hrsg_pinn, hrsg_controller
    hrsg_pinn       --/hrsg/fault_estimate--> hrsg_controller, hrsg_observer (phi_hat_{k-1})
    hrsg_controller --/hrsg/valve_command-->  hrsg_plant_sim
    hrsg_plant_sim  --/hrsg/truth, /clock-->  evaluation (orchestrator, recorder; truth also
                                              to the smc-oracle controller)
    every node      --/diagnostics-->         run status (plant), link status (LinkReporter),
                                              safety health (diagnostics_ros.HealthReporter)

QoS, per role (one choice per mode, justified in docs/graph.md):

* every data publisher offers RELIABLE + TRANSIENT_LOCAL + KEEP_LAST(qos_depth): the strongest
  offer, so each subscriber picks what it needs (a best-effort or volatile reader matches it),
  and a reader whose match completes a few milliseconds after the first sample still gets it;
* lockstep inputs request the same (no sample may be lost: the plant waits for command k and
  each node waits for its inputs of sample k);
* realtime inputs of the control nodes request RELIABLE + TRANSIENT_LOCAL + KEEP_LAST(5): the
  sensor-data depth (only the newest few samples are queued; an overwritten sample is never
  retransmitted, so nothing stale piles up), but reliable and latched, because with the
  sensor-data profile (BEST_EFFORT, VOLATILE) a reader whose match completes just after the
  first sample loses it, and the loop then runs its first interval on a stale command (measured:
  docs/graph.md). On loopback the reliable protocol adds no measurable latency;
* the valve command is always RELIABLE (realtime: KEEP_LAST(1), only the newest command matters
  but it must arrive);
* evaluation readers (orchestrator, recorder) are RELIABLE with the full depth in both modes.
"""
from __future__ import annotations

import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Generic, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from hrsg_core.config import ConfigError
from hrsg_core.names import (
    DIAG_LINKS_SUFFIX,
    LOCKSTEP,
    NODE_CONTROLLER,
    NODE_OBSERVER,
    NODE_PINN,
    NODE_PLANT,
    TIMING_MODES,
    TOPIC_DIAGNOSTICS,
)
from hrsg_core.params import unflatten
from hrsg_core.schema import ParamSpec

# --- QoS -----------------------------------------------------------------------------------

#: Depth of the realtime inputs (that of rclpy.qos.qos_profile_sensor_data).
SENSOR_DEPTH = 5


def publisher_qos(depth: int) -> QoSProfile:
    """Data publishers, both modes: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(depth)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def input_qos(mode: str, depth: int) -> QoSProfile:
    """Inputs of the control nodes: lockstep as :func:`publisher_qos`; realtime the same with the
    sensor-data depth (module docstring)."""
    return publisher_qos(depth if mode == LOCKSTEP else SENSOR_DEPTH)


def command_input_qos(mode: str, depth: int) -> QoSProfile:
    """The plant's valve-command input: always RELIABLE; realtime keeps only the newest."""
    if mode == LOCKSTEP:
        return publisher_qos(depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def evaluation_qos(depth: int) -> QoSProfile:
    """Evaluation readers (orchestrator trace, recorder): every sample, both modes."""
    return publisher_qos(depth)


def clock_qos() -> QoSProfile:
    """/clock publisher: RELIABLE, VOLATILE, KEEP_LAST(1) (rclpy's TimeSource reads it best-effort)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """/diagnostics: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST(10) (the 'finished' status is latched)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


# --- shell parameters (config/graph.yaml) --------------------------------------------------

#: Parameters every node shell declares (the ``/**`` section of config/graph.yaml).
COMMON_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("timing_mode", "lockstep: wait for every input of sample k (deterministic); "
              "realtime: use the latest inputs, never wait", str, choices=TIMING_MODES),
    ParamSpec("qos_depth", "KEEP_LAST depth of the reliable data topics, samples", int, 1, 100000),
    ParamSpec("fail_at_sample", "TEST HOOK: raise an error when sample k is processed "
              "(-1: off); used by the tests of the orchestrator's failure reporting",
              int, -1, 10**9),
    ParamSpec("model_config", "plant model file with the nominal coefficients "
              "(empty: config/plant.yaml)", str),
    ParamSpec("diagnostics_period_s", "period of the node's safety-health status "
              "'<node>: health' on /diagnostics, s of the node clock (sim time for the nodes on "
              "use_sim_time, so in lockstep it follows /clock; the plant: its steady clock)",
              float, 0.05, 3600.0),
)

#: The plant shell's own parameters.
PLANT_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "scenario file path or name under config/scenarios/", str),
    ParamSpec("rate", "realtime pacing: simulated seconds per wall-clock second (1 = real time)",
              float, 0.01, 1000.0),
    ParamSpec("start_subscribers", "subscriber nodes that must be discovered on the plant's "
              "topics before it starts: '/topic=node,node;/topic2=node' (hrsg run fills it in; "
              "empty: only the generic matched-count check)", str),
    ParamSpec("autostart", "start without the start service once every publisher is matched "
              "and a valve-command publisher exists", bool),
)

#: TEST HOOKS of the plant shell (fault injection into its measurement publishing), all off in
#: config/graph.yaml. Used by tests/ros/test_fault_injection.py and ``python -m
#: hrsg_bringup.tools.fault_matrix``; never part of a normal run. They alter only the published
#: ``/hrsg/measurement`` (the simulated plant, /hrsg/truth and /clock are untouched). Realtime
#: mode: in lockstep a dropped measurement stalls the loop (the plant waits for its command).
PLANT_TEST_HOOK_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("test_hooks.drop_fraction", "TEST HOOK: fraction of measurement messages NOT "
              "published (seeded by test_hooks.seed; 0: off; realtime only)", float, 0.0, 1.0),
    ParamSpec("test_hooks.seed", "TEST HOOK: seed of the measurement-drop draw", int, 0, 2**31 - 1),
    ParamSpec("test_hooks.delay_s", "TEST HOOK: publish each measurement this many wall-clock "
              "seconds late (steady clock; 0: off)", float, 0.0, 60.0),
    ParamSpec("test_hooks.nan_x1_samples", "TEST HOOK: comma-separated sample indices whose "
              "measured x1 is replaced by NaN ('': off)", str),
    ParamSpec("test_hooks.spike_x1_samples", "TEST HOOK: comma-separated sample indices whose "
              "measured x1 gets + test_hooks.spike_x1_c ('': off)", str),
    ParamSpec("test_hooks.spike_x1_c", "TEST HOOK: size of the x1 spikes, degC", float, -1000.0, 1000.0),
    ParamSpec("test_hooks.freeze_x1_from", "TEST HOOK: from this sample on the measured x1 stays "
              "at its value of the previous sample (-1: off)", int, -1, 10**9),
)


def parse_sample_list(text: str, name: str = "test_hooks") -> frozenset[int]:
    """``"3, 10,11"`` -> {3, 10, 11} ("" = empty); ConfigError for anything else."""
    out = set()
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            k = int(item)
        except ValueError:
            raise ConfigError(name, item, "expected comma-separated sample indices") from None
        if k < 0:
            raise ConfigError(name, item, "sample indices must be >= 0")
        out.add(k)
    return frozenset(out)


#: The observer shell's own parameters.
OBSERVER_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("initial_phi_hat", "phi_hat_{-1} used at sample 0, before any fault estimate "
              "exists; -1: ask the PINN node for its prior (parameter phi_hat_prior of "
              "hrsg_pinn), as the in-process harness uses the estimator's initial phi_hat",
              float, -1.0, 1.0),
)

#: The controller shell's own parameters.
CONTROLLER_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "scenario file path or name: only its setpoint schedule x1_ref(t) is "
              "read (the operator's setpoint, which the DCS measurement does not carry)", str),
    ParamSpec("controller", "which controller runs: smc (default), pid, pi, smc-oracle "
              "(compensates with the TRUE phi from /hrsg/truth: evaluation only), smc-nofault "
              "(phi_hat = 0)", str, choices=("smc", "pid", "pi", "smc-oracle", "smc-nofault")),
    ParamSpec("formulation", "paper: eq. 7 as printed; default: our documented variant",
              str, choices=("paper", "default")),
    ParamSpec("shadow", "publish ValveCommand(shadow=true) on /hrsg/valve_recommendation "
              "instead of /hrsg/valve_command; nothing acts on it", bool),
)


#: The PINN shell has no parameters of its own (``formulation`` is the core's).
PINN_SHELL_SPECS: tuple[ParamSpec, ...] = ()

#: Every shell parameter of each node (config/graph.yaml + the run's parameters), for preflight.
#: String arrays (``scenario_overrides`` of plant and controller) are declared separately by
#: :func:`declare_scenario_overrides` (ParamSpec has no array kind).
SHELL_SPECS_BY_NODE: dict[str, tuple[ParamSpec, ...]] = {
    NODE_PLANT: COMMON_SHELL_SPECS + PLANT_SHELL_SPECS + PLANT_TEST_HOOK_SPECS,
    NODE_OBSERVER: COMMON_SHELL_SPECS + OBSERVER_SHELL_SPECS,
    NODE_PINN: COMMON_SHELL_SPECS + PINN_SHELL_SPECS,
    NODE_CONTROLLER: COMMON_SHELL_SPECS + CONTROLLER_SHELL_SPECS,
}


def descriptor_for(spec: ParamSpec, read_only: bool = True) -> ParameterDescriptor:
    """A ParameterDescriptor with the spec's description, type and range."""
    kinds = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
             bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING}
    desc = ParameterDescriptor(name=spec.name, type=kinds[spec.kind], read_only=read_only)
    text = spec.description
    if spec.choices is not None:
        text += f" (one of: {', '.join(spec.choices)})"
        desc.additional_constraints = f"one of {list(spec.choices)}"
    desc.description = text
    if spec.kind is float and spec.min is not None and spec.max is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min), to_value=float(spec.max), step=0.0)]
    elif spec.kind is int and spec.min is not None and spec.max is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=1)]
    return desc


_PARAM_TYPES = {float: Parameter.Type.DOUBLE, int: Parameter.Type.INTEGER,
                bool: Parameter.Type.BOOL, str: Parameter.Type.STRING}


def declare_specs(node: Node, specs: Iterable[ParamSpec], read_only: bool = True) -> dict[str, Any]:
    """Declare every spec on ``node`` (no default: the value must come from a params file).

    Returns ``{name: value}``. A name declared before (e.g. ``formulation``, in both the
    controller core's table and the shell's) is not declared again, only read. A float parameter written as an integer in the YAML (``k: 2``) is
    accepted and widened. Raises :class:`ConfigError` naming the node and parameter when a value
    is missing, of the wrong type or out of range.
    """
    values: dict[str, Any] = {}
    overrides = node._parameter_overrides  # rclpy keeps the --params-file values here
    where = f"node {node.get_name()}"
    for spec in specs:
        if node.has_parameter(spec.name):  # shared by a core table and a shell table
            values[spec.name] = spec.check(node.get_parameter(spec.name).value, where, spec.name)
            continue
        override = overrides.get(spec.name)
        if spec.kind is float and override is not None and override.type_ == Parameter.Type.INTEGER:
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(override.value))
        try:
            param = node.declare_parameter(spec.name, _PARAM_TYPES[spec.kind],
                                           descriptor_for(spec, read_only))
        except Exception as exc:  # rclpy raises several exception types for bad overrides
            raise ConfigError(where, spec.name, f"must be {spec.allowed()}: {exc}") from None
        if param.type_ == Parameter.Type.NOT_SET:
            raise ConfigError(where, spec.name,
                              f"not set (must be {spec.allowed()}; pass a --params-file)")
        values[spec.name] = spec.check(param.value, where, spec.name)
    return values


def declare_scenario_overrides(node: Node) -> list[str]:
    """Declare ``scenario_overrides`` (string array, read-only) and return its items.

    ``key=value`` strings (dotted keys, YAML values) applied on top of the scenario file, as
    ``hrsg --set``; an empty YAML list leaves the parameter unset, which means none.
    """
    desc = ParameterDescriptor(
        name="scenario_overrides", type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
        description="scenario overrides key=value (dotted keys, YAML values), as hrsg --set")
    param = node.declare_parameter("scenario_overrides", Parameter.Type.STRING_ARRAY, desc)
    return list(param.value) if param.type_ == Parameter.Type.STRING_ARRAY else []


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


def nested_parameters(values: dict[str, Any]) -> dict[str, Any]:
    """Dotted names -> the nested mapping the cores' config loaders take."""
    return unflatten(values)


# --- link status -----------------------------------------------------------------------------

class LinkReporter:
    """Publishes on /diagnostics how many subscriptions each of a node's publishers has matched.

    Status ``<node>: links``, one key/value per topic (value: the matched count), sent whenever a
    count changes (checked every 0.1 s on a steady timer). The orchestrator starts the plant only
    when every publisher of the graph reports at least its expected subscribers: a subscription
    that one participant (the orchestrator) has discovered may not be matched yet by another
    (the publisher), and a volatile reader such as the recorder would miss what is published
    before that match.
    """

    def __init__(self, node: Node, publishers: dict[str, Any], diagnostics: Any | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType

        self._node = node
        self._publishers = dict(publishers)
        self._array = DiagnosticArray
        self._diag = diagnostics if diagnostics is not None else node.create_publisher(
            DiagnosticArray, TOPIC_DIAGNOSTICS, diagnostics_qos())
        self._last: dict[str, int] | None = None
        self._timer = node.create_timer(0.1, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def counts(self) -> dict[str, int]:
        """Matched subscriptions per published topic, now."""
        return {topic: pub.get_subscription_count() for topic, pub in self._publishers.items()}

    def check(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        counts = self.counts()
        if counts == self._last:
            return
        self._last = counts
        status = DiagnosticStatus(level=DiagnosticStatus.OK,
                                  name=self._node.get_name() + DIAG_LINKS_SUFFIX,
                                  message="matched subscriptions per topic")
        status.values = [KeyValue(key=t, value=str(n)) for t, n in counts.items()]
        self._diag.publish(self._array(status=[status]))


def parse_links(status: Any) -> tuple[str, dict[str, int]] | None:
    """``(node, {topic: matched})`` of a link status, None for any other DiagnosticStatus."""
    if not status.name.endswith(DIAG_LINKS_SUFFIX):
        return None
    try:
        return status.name[:-len(DIAG_LINKS_SUFFIX)], {kv.key: int(kv.value) for kv in status.values}
    except ValueError:
        return None


# --- per-sample buffering ------------------------------------------------------------------

T = TypeVar("T")


class SampleBuffer(Generic[T]):
    """The messages of one input, keyed by ``sample_index`` (bounded: oldest dropped first).

    Lockstep nodes never depend on the DDS arrival order ACROSS topics: they put every message
    here and process sample k once all its inputs for k (or k-1) are present.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._items: dict[int, T] = {}
        self._latest: tuple[int, T] | None = None
        self.dropped = 0

    def put(self, k: int, item: T) -> None:
        """Store ``item`` for sample ``k`` (a repeated k overwrites)."""
        self._items[k] = item
        if self._latest is None or k >= self._latest[0]:
            self._latest = (k, item)
        while len(self._items) > self.capacity:
            del self._items[min(self._items)]
            self.dropped += 1

    def get(self, k: int) -> T | None:
        return self._items.get(k)

    def pop(self, k: int) -> T | None:
        return self._items.pop(k, None)

    def __contains__(self, k: object) -> bool:
        return k in self._items

    def __len__(self) -> int:
        return len(self._items)

    def latest(self) -> tuple[int, T] | None:
        """``(k, item)`` with the highest k ever put (kept even after it was popped)."""
        return self._latest

    def discard_below(self, k: int) -> None:
        """Forget every sample older than ``k``."""
        for old in [i for i in self._items if i < k]:
            del self._items[old]


class FailHook:
    """TEST HOOK (parameter ``fail_at_sample``): raise once sample k is reached.

    Lets the tests check that ``hrsg run`` names a failing node and shows its last log lines.
    Off (-1) in config/graph.yaml.
    """

    def __init__(self, node: Node, fail_at_sample: int) -> None:
        self._node = node
        self._at = fail_at_sample

    def check(self, k: int) -> None:
        if self._at >= 0 and k >= self._at:
            self._node.get_logger().error(f"test hook fail_at_sample={self._at}: failing at sample {k}")
            raise RuntimeError(f"{self._node.get_name()}: test hook fail_at_sample reached at sample {k}")


# --- process entry point -------------------------------------------------------------------

def make_executor(context: Context | None = None) -> Executor:
    """The executor of every graph process: rclpy's events executor (``rclpy.experimental``).

    It dispatches callbacks from C++ without rebuilding a wait set per message; in the lockstep
    graph it cut the CPU per sample of the node shells by about 3x and the wall time by 4x
    against the SingleThreadedExecutor (docs/benchmarks.md), with identical numbers.
    Callbacks run one at a time, in arrival order per entity, like the single-threaded one.
    """
    return EventsExecutor(context=context)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main()`` of every node: init, spin until SIGINT/SIGTERM, clean shutdown.

    SIGINT and SIGTERM only set a flag (rclpy's own handlers are not installed), so the node is
    always destroyed and the context shut down in order, whichever signal arrives when. The
    executor wakes at least every 0.1 s to look at the flag. Returns the process exit status:
    0 after SIGINT/SIGTERM, 2 for a configuration error, 1 if the node raised (the traceback
    goes to stderr, which the orchestrator shows).
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    executor = make_executor()
    status = 0
    try:
        node = factory()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        status = 0
    except ConfigError as exc:
        print(f"configuration error: {exc}", file=sys.stderr, flush=True)
        status = 2
    except Exception:  # a core or the node failed: report and exit non-zero
        traceback.print_exc()
        sys.stderr.flush()
        status = 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status
