"""Node-shell parameters: the ParamSpec tables of config/graph.yaml and their declaration.

:func:`declare_specs` turns each :class:`~hrsg_core.schema.ParamSpec` into a read-only
``ParameterDescriptor`` with its description, type and range, declares it without a default
(the value comes from a ``--params-file``) and checks the value; :class:`ConfigError` names
the node and parameter otherwise. :data:`SHELL_SPECS_BY_NODE` is what preflight checks.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from hrsg_core.config import ConfigError
from hrsg_core.names import (
    CONTROLLERS,
    ESTIMATORS,
    FORMULATIONS,
    NODE_CONTROLLER,
    NODE_DIAGNOSIS,
    NODE_OBSERVER,
    NODE_PINN,
    NODE_PLANT,
    TIMING_MODES,
)
from hrsg_core.schema import ParamSpec, unflatten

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
#: hrsg_dev.fault_matrix``; never part of a normal run. They alter only the published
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
    ParamSpec("test_hooks.spike_x1_c", "TEST HOOK: size of the x1 spikes, degC", float,
              -1000.0, 1000.0),
    ParamSpec("test_hooks.freeze_x1_from", "TEST HOOK: from this sample on the measured x1 stays "
              "at its value of the previous sample (-1: off)", int, -1, 10**9),
)


#: The observer shell's own parameters.
OBSERVER_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("initial_phi_hat", "phi_hat_{-1} used at sample 0, before any fault estimate "
              "exists; -1: ask the PINN node for its prior (parameter phi_hat_prior of "
              "hrsg_pinn), as the in-process harness uses the estimator's initial phi_hat",
              float, -1.0, 1.0),
    ParamSpec("diagnosis_leak", "take the valve diagnosis's leak estimate (observer_leak_kg_s of "
              "/hrsg/valve_health, sample k-1) into the effective spray (1 - phi_hat) u + leak; "
              "false: the paper's observer (leak 0)", bool),
)

#: The controller shell's own parameters.
CONTROLLER_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "scenario file path or name: only its setpoint schedule x1_ref(t) is "
              "read (the operator's setpoint, which the DCS measurement does not carry)", str),
    ParamSpec("controller", "which controller runs: smc (default), pid, pi, smc-oracle "
              "(compensates with the TRUE phi from /hrsg/truth: evaluation only), smc-nofault "
              "(phi_hat = 0)", str, choices=CONTROLLERS),
    ParamSpec("formulation", "paper: eq. 7 as printed; default: our documented variant",
              str, choices=FORMULATIONS),
    ParamSpec("shadow", "publish ValveCommand(shadow=true) on /hrsg/valve_recommendation "
              "instead of /hrsg/valve_command; nothing acts on it", bool),
    ParamSpec("valve_health_input", "subscribe /hrsg/valve_health (the diagnosis) and publish "
              "'hrsg_controller: heating authority' on /diagnostics: WARN when a passing valve "
              "keeps the outlet cold with the spray closed (advice only: the command is "
              "unchanged)", bool),
    ParamSpec("heating_authority_margin_c", "outlet this far below the setpoint, with a "
              "passing valve diagnosed and the spray closed, counts as lost heating authority, "
              "degC (used with valve_health_input)", float, 0.0, 100.0),
    ParamSpec("sensor_fault_action", "with valve_health_input: a judged sensor_fault_x1 ERROR "
              "of health_{k-1} makes the measurement of sample k unusable (the safety layer's "
              "safe action, as for a sample the validator rejects); lockstep waits for "
              "health_{k-1}", bool),
)


#: The fault-estimator shell's own parameter: which estimator core runs (``formulation`` is the
#: core's).
PINN_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("estimator", "fault estimator: pinn (the paper's online PINN), rls, ekf "
              "(hrsg_pinn.estimators)", str, choices=ESTIMATORS),
)

#: The diagnosis shell's own parameters.
DIAGNOSIS_SHELL_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "scenario file path or name whose setpoint schedule x1_ref(t) the "
              "diagnosis judges against; \"\": the setpoint_c of config/diagnosis.yaml", str),
    ParamSpec("publish_every_sample", "publish ValveHealth for every sample (the observer "
              "takes its leak from it); false: every publish_period_s and on every change", bool),
    ParamSpec("checkpoint_path", "file the diagnosis state is saved to (every "
              "checkpoint_interval_samples and at cleanup) and resumed from at configure "
              "(hrsg_diagnosis.checkpoint); \"\": none", str),
    ParamSpec("checkpoint_interval_samples", "samples between two checkpoints", int, 1,
              1_000_000),
)

#: Every shell parameter of each node (config/graph.yaml + the run's parameters), for preflight.
#: String arrays (``scenario_overrides`` of plant and controller) are declared separately by
#: :func:`declare_scenario_overrides` (ParamSpec has no array kind).
SHELL_SPECS_BY_NODE: dict[str, tuple[ParamSpec, ...]] = {
    NODE_PLANT: COMMON_SHELL_SPECS + PLANT_SHELL_SPECS + PLANT_TEST_HOOK_SPECS,
    NODE_OBSERVER: COMMON_SHELL_SPECS + OBSERVER_SHELL_SPECS,
    NODE_PINN: COMMON_SHELL_SPECS + PINN_SHELL_SPECS,
    NODE_CONTROLLER: COMMON_SHELL_SPECS + CONTROLLER_SHELL_SPECS,
    NODE_DIAGNOSIS: COMMON_SHELL_SPECS + DIAGNOSIS_SHELL_SPECS,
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
        desc.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max),
                                           step=1)]
    return desc


def declare_specs(node: Node, specs: Iterable[ParamSpec], read_only: bool = True) -> dict[str, Any]:
    """Declare every spec on ``node`` (no default: the value must come from a params file).

    Returns ``{name: value}``. A name declared before (``formulation``, in both the controller
    core's table and the shell's; every name on a second configure) is only read. A float
    parameter written as an integer in the YAML (``k: 2``) is accepted and widened. Raises
    :class:`ConfigError` naming the node and parameter when a value is missing, of the wrong
    type or out of range.
    """
    table = tuple(specs)
    where = f"node {node.get_name()}"
    raw = _declare(node, table, read_only)
    return {spec.name: spec.check(raw[spec.name], where, spec.name) for spec in table}


T = TypeVar("T")


def declare_config(node: Node, specs: Iterable[ParamSpec],
                   build: Callable[[Mapping[str, Any], str], T], read_only: bool = True) -> T:
    """Declare every spec on ``node`` as :func:`declare_specs` does and return the core's config
    ``build(values, where)`` makes of the declared values (``where``: ``node <name>``), e.g.
    ``lambda v, w: hrsg_core.schema.from_params(SmoConfig, v, w)``: the values are checked once,
    by that build. Raises ConfigError naming the node and parameter."""
    return build(_declare(node, tuple(specs), read_only), f"node {node.get_name()}")


def _declare(node: Node, specs: Iterable[ParamSpec], read_only: bool) -> dict[str, Any]:
    """``{name: value}`` of every spec, declared (or read, if declared before); not checked
    beyond rclpy's type and range (ConfigError if rclpy refuses it or it is not set)."""
    values: dict[str, Any] = {}
    where = f"node {node.get_name()}"
    for spec in specs:
        if node.has_parameter(spec.name):  # shared by a core table and a shell table
            values[spec.name] = node.get_parameter(spec.name).value
            continue
        given = _given_value(node, spec.name)
        if given is None:
            raise ConfigError(where, spec.name,
                              f"not set (must be {spec.allowed()}; pass a --params-file)")
        if spec.kind is float and isinstance(given, int) and not isinstance(given, bool):
            given = float(given)
        try:
            param = node.declare_parameter(spec.name, given, descriptor_for(spec, read_only),
                                           ignore_override=True)
        except Exception as exc:  # rclpy raises several exception types for bad values
            raise ConfigError(where, spec.name, f"must be {spec.allowed()}: {exc}") from None
        values[spec.name] = param.value
    return values


def _given_value(node: Node, name: str) -> Any:
    """The value the params file / command line gives ``name`` (None: none), read through a
    dynamically typed declaration that is withdrawn at once (public rclpy API only)."""
    probe = node.declare_parameter(name, None, ParameterDescriptor(name=name, dynamic_typing=True))
    value = probe.value
    node.undeclare_parameter(name)
    return value


def declare_scenario_overrides(node: Node) -> list[str]:
    """Declare ``scenario_overrides`` (string array, read-only) and return its items.

    ``key=value`` strings (dotted keys, YAML values) applied on top of the scenario file, as
    ``hrsg --set``; an empty YAML list leaves the parameter unset, which means none.
    """
    if node.has_parameter("scenario_overrides"):
        param = node.get_parameter("scenario_overrides")
        return list(param.value) if param.type_ == Parameter.Type.STRING_ARRAY else []
    desc = ParameterDescriptor(
        name="scenario_overrides", type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
        description="scenario overrides key=value (dotted keys, YAML values), as hrsg --set")
    param = node.declare_parameter("scenario_overrides", Parameter.Type.STRING_ARRAY, desc)
    return list(param.value) if param.type_ == Parameter.Type.STRING_ARRAY else []


def nested_parameters(values: dict[str, Any]) -> dict[str, Any]:
    """Dotted names -> the nested mapping the cores' config loaders take."""
    return unflatten(values)
