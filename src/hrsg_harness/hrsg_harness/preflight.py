"""Check everything a run needs BEFORE any process starts.

:func:`preflight` reads and validates, in this order, and raises the first problem as a
:class:`hrsg_plant_sim.model.ConfigError` naming the file, the key and the allowed range:

1. config/plant.yaml (:func:`hrsg_plant_sim.model.load_model_config`);
2. the scenario, with its overrides (:func:`hrsg_plant_sim.scenario.load_scenario`), and its
   combined disturbance signals against the plant's nominal values (``check_against``);
3. the ROS parameter files in the order the nodes get them (config/graph.yaml, config/nodes.yaml,
   config/safety.yaml, the run's own ``run_params``): structure, every key declared for that
   node and file, type and range, every declared parameter set after the ROS merge, and the
   cores' own loaders accept the merged values;
4. cross-checks between files (safe valve openings, the scenario's ``dt_s`` and setpoint within
   the nodes' validation ranges).

Before a graph run also :func:`check_graph_options` (``ROS_DOMAIN_ID`` / ``--domain-id`` in
0..232, timeouts > 0 s) and :func:`load_validity_limits`. Non-fatal findings are returned as
warnings. Each check in full: docs/method-notes.md, "Closed-loop harness and preflight",
``hrsg_harness/preflight.py``.
"""
from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from hrsg_controller.factory import PARAMETER_SPECS as CONTROLLER_SPECS
from hrsg_controller.factory import controller_config
from hrsg_controller.safety import PARAMETER_SPECS as CONTROLLER_SAFETY_SPECS
from hrsg_controller.safety import SafetyConfig
from hrsg_core.config import ConfigError
from hrsg_core.names import (
    NODE_CONTROLLER,
    NODE_DIAGNOSIS,
    NODE_OBSERVER,
    NODE_ORCHESTRATOR,
    NODE_PINN,
    NODE_PLANT,
)
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, flatten, unflatten
from hrsg_core.validation import (
    OBSERVER_SAFETY_SPECS,
    VALVE_SAFETY_SPECS,
    ObserverSafetyConfig,
    ValidationConfig,
    ValveSafetyConfig,
)
from hrsg_core.validation import PARAMETER_SPECS as VALIDATION_SPECS
from hrsg_diagnosis.config import PARAMETER_SPECS as DIAGNOSIS_SPECS
from hrsg_diagnosis.config import DiagnosisConfig
from hrsg_observer.smo import PARAMETER_SPECS as OBSERVER_SPECS
from hrsg_observer.smo import SmoConfig
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.scenario import Scenario, load_scenario

#: The nodes of every run.
NODES: tuple[str, ...] = (NODE_PLANT, NODE_OBSERVER, NODE_PINN, NODE_CONTROLLER)
#: Nodes a run starts on request (``hrsg run --diagnosis``); their algorithm parameters live
#: in their own file (config/diagnosis.yaml), checked when the run's parameters name the node.
OPTIONAL_NODES: tuple[str, ...] = (NODE_DIAGNOSIS,)
WILDCARD = "/**"

#: Parameters rclpy itself declares on every node.
ROS_BUILTIN_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("use_sim_time", "take time from /clock", bool),
)

#: String-array parameters (config_schema.ParamSpec has no array kind): node -> names.
STRING_ARRAY_PARAMS: dict[str, tuple[str, ...]] = {
    NODE_PLANT: ("scenario_overrides",),
    NODE_CONTROLLER: ("scenario_overrides",),
    NODE_DIAGNOSIS: ("scenario_overrides",),
}

FILE_NODES = "nodes"
FILE_GRAPH = "graph"
FILE_SAFETY = "safety"
FILE_RUN = "run"


@dataclass(frozen=True)
class PreflightFiles:
    """The files a run reads (defaults: config/plant.yaml, nodes.yaml, graph.yaml, safety.yaml)."""

    plant: Path = field(default_factory=lambda: config_path("plant.yaml"))
    nodes: Path = field(default_factory=lambda: config_path("nodes.yaml"))
    graph: Path = field(default_factory=lambda: config_path("graph.yaml"))
    safety: Path = field(default_factory=lambda: config_path("safety.yaml"))
    diagnosis: Path = field(default_factory=lambda: config_path("diagnosis.yaml"))


@dataclass
class PreflightResult:
    """What preflight read: the model, the scenario, each node's merged (flat) parameters."""

    model_cfg: ModelConfig
    scenario: Scenario
    node_params: dict[str, dict[str, Any]]
    warnings: list[str]


# ----------------------------------------------------------------------------------------------
# Which parameters each node declares, per file
# ----------------------------------------------------------------------------------------------

def core_specs(node: str) -> tuple[ParamSpec, ...]:
    """Algorithm parameters of ``node`` (config/nodes.yaml), from the cores' PARAMETER_SPECS."""
    if node == NODE_OBSERVER:
        return tuple(OBSERVER_SPECS)
    if node == NODE_PINN:
        from hrsg_pinn.estimator import PARAMETER_SPECS  # lazy: torch
        return tuple(PARAMETER_SPECS)
    if node == NODE_CONTROLLER:
        return tuple(CONTROLLER_SPECS)
    if node == NODE_DIAGNOSIS:    # config/diagnosis.yaml; the run's file may override them
        return tuple(DIAGNOSIS_SPECS)
    return ()                     # the plant's numbers live in plant.yaml and the scenario


def shell_specs(node: str) -> tuple[ParamSpec, ...]:
    """Node-shell parameters of ``node`` (config/graph.yaml and the run's parameters)."""
    from hrsg_ros.parameters import SHELL_SPECS_BY_NODE  # lazy: rclpy

    return tuple(SHELL_SPECS_BY_NODE[node])


def safety_specs(node: str) -> tuple[ParamSpec, ...]:
    """Validation and safety parameters of ``node`` (config/safety.yaml)."""
    if node == NODE_OBSERVER:
        return tuple(VALIDATION_SPECS) + tuple(OBSERVER_SAFETY_SPECS)
    if node == NODE_PINN:
        from hrsg_pinn.guard import PARAMETER_SPECS  # lazy: torch
        return tuple(VALIDATION_SPECS) + tuple(PARAMETER_SPECS)
    if node == NODE_CONTROLLER:
        return tuple(VALIDATION_SPECS) + tuple(CONTROLLER_SAFETY_SPECS)
    if node == NODE_DIAGNOSIS:
        return ()                 # judges every sample itself (hrsg_diagnosis.residual)
    return tuple(VALIDATION_SPECS) + tuple(VALVE_SAFETY_SPECS)


@functools.cache
def _table(kind: str, node: str) -> dict[str, ParamSpec]:
    """Allowed parameters of ``node`` in a file of ``kind`` (``/**``: any node's). The tables
    are module constants of the cores, so the result is cached (do not mutate it)."""
    nodes = NODES if node == WILDCARD else (node,)
    out: dict[str, ParamSpec] = {s.name: s for s in ROS_BUILTIN_SPECS}
    for n in nodes:
        if kind in (FILE_NODES, FILE_RUN):
            out.update({s.name: s for s in core_specs(n)})
        if kind in (FILE_GRAPH, FILE_RUN):
            out.update({s.name: s for s in shell_specs(n)})
        if kind in (FILE_SAFETY, FILE_RUN):
            out.update({s.name: s for s in safety_specs(n)})
    return out


def _arrays(node: str) -> tuple[str, ...]:
    if node == WILDCARD:
        return tuple(sorted({a for names in STRING_ARRAY_PARAMS.values() for a in names}))
    return STRING_ARRAY_PARAMS.get(node, ())


# ----------------------------------------------------------------------------------------------
# Reading and checking parameter files
# ----------------------------------------------------------------------------------------------

def read_params_document(file: str | Path) -> dict[str, Any]:
    """A ros__parameters YAML file as a mapping (ConfigError if missing, invalid, not a mapping)."""
    path = Path(file)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "(file)", "not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "(file)", f"unreadable: {exc}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(path, "(file)", f"invalid YAML: {exc}") from None
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "(file)", "top level must be a mapping of node sections")
    return dict(raw)


def check_params_document(doc: Mapping[str, Any], kind: str,
                          file: str | Path) -> dict[str, dict[str, Any]]:
    """Validate one parameter document of ``kind`` (nodes/graph/safety/run).

    Returns ``{section: {flat name: checked value}}``. Raises ConfigError for an unknown section,
    a section without a ros__parameters mapping, an unknown key, a bad type or range.
    """
    out: dict[str, dict[str, Any]] = {}
    for section, body in doc.items():
        if section == NODE_ORCHESTRATOR and kind == FILE_GRAPH:
            continue                 # run validity limits: load_validity_limits
        if section not in NODES + OPTIONAL_NODES and section != WILDCARD:
            raise ConfigError(file, str(section), "unknown node section (allowed: "
                              f"{[WILDCARD, *NODES, *OPTIONAL_NODES]})")
        if section == WILDCARD and kind != FILE_GRAPH:
            raise ConfigError(file, WILDCARD, "a /** section belongs in config/graph.yaml only "
                              "(rcl ranks sections by first appearance: a later /** would "
                              "override the nodes' own values)")
        if not isinstance(body, Mapping) or not isinstance(body.get("ros__parameters"), Mapping):
            raise ConfigError(file, f"{section}.ros__parameters", "missing or not a mapping")
        extra = sorted(set(body) - {"ros__parameters"})
        if extra:
            raise ConfigError(file, f"{section}.{extra[0]}", "unknown key (only ros__parameters)")
        table = _table(kind, section)
        arrays = _arrays(section) if kind in (FILE_GRAPH, FILE_RUN) else ()
        flat = flatten(body["ros__parameters"])
        checked: dict[str, Any] = {}
        for name, value in flat.items():
            key = f"{section}.{name}"
            if name in arrays:
                if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                    raise ConfigError(file, key, f"must be a list of strings, got {value!r}")
                checked[name] = list(value)
                continue
            spec = table.get(name)
            if spec is None:
                raise ConfigError(file, key, f"unknown key (allowed: {sorted([*table, *arrays])})")
            try:
                checked[name] = spec.check(value, file, key)
            except OverflowError:       # an integer beyond float range (YAML has no limit)
                raise ConfigError(file, key, f"{value} is outside the allowed range "
                                  f"[{spec.min}, {spec.max}]") from None
        out[str(section)] = checked
    return out


def _merge(documents: Sequence[Mapping[str, Mapping[str, Any]]], node: str) -> dict[str, Any]:
    merged: dict[str, Any] = {}
    for doc in documents:
        merged.update(doc.get(WILDCARD, {}))
        merged.update(doc.get(node, {}))
    return merged


# ----------------------------------------------------------------------------------------------
# The preflight
# ----------------------------------------------------------------------------------------------

def _core_loaders() -> dict[str, Callable[[Mapping[str, Any], Path], Any]]:
    """The cores' own config builders (they add cross-field checks to the spec tables)."""
    from hrsg_pinn.estimator import PinnConfig  # lazy: torch

    return {NODE_OBSERVER: lambda p, f: SmoConfig.from_params(p, f),
            NODE_PINN: lambda p, f: PinnConfig.from_params(p, f),
            NODE_CONTROLLER: controller_config}


def preflight(scenario: str | Path, scenario_overrides: Sequence[str] = (),
              run_params: Mapping[str, Any] | None = None,
              files: PreflightFiles | None = None) -> PreflightResult:
    """Validate a run's inputs (module docstring); raises ConfigError on the first problem.

    ``scenario``: file path or shipped name. ``scenario_overrides``: ``key=value`` items as for
    ``hrsg run --set``. ``run_params``: the run's ros__parameters document (``{node:
    {"ros__parameters": {...}}}``, as :func:`hrsg_bringup.orchestrator.run_parameters` builds
    it), applied last. ``files``: where plant/nodes/graph/safety live (default config/).
    """
    files = files if files is not None else PreflightFiles()
    warnings: list[str] = []

    docs: list[dict[str, dict[str, Any]]] = []
    homes: dict[str, Path | str] = {}
    # The order the nodes get them (hrsg_bringup.orchestrator): graph.yaml first, because it
    # holds the only ``/**`` section and rcl ranks sections by their first appearance.
    for kind, path in ((FILE_GRAPH, files.graph), (FILE_NODES, files.nodes),
                       (FILE_SAFETY, files.safety)):
        docs.append(check_params_document(read_params_document(path), kind, path))
        homes[kind] = path
    run_file = "(run parameters)"
    if run_params is not None:
        if not isinstance(run_params, Mapping):
            raise ConfigError(run_file, "(top)", "must be a mapping of node sections")
        docs.append(check_params_document(run_params, FILE_RUN, run_file))

    merged = {node: _merge(docs, node) for node in NODES}
    for node in NODES:
        for kind, specs in ((FILE_NODES, core_specs(node)), (FILE_GRAPH, shell_specs(node)),
                            (FILE_SAFETY, safety_specs(node))):
            for spec in specs:
                if spec.name not in merged[node]:
                    raise ConfigError(homes[kind], f"{node}.{spec.name}",
                                      f"missing (must be {spec.allowed()}: {spec.description})")

    for node, loader in _core_loaders().items():
        names = {s.name for s in core_specs(node)}
        loader(unflatten({k: v for k, v in merged[node].items() if k in names}),
               Path(homes[FILE_NODES]))

    plant_file = merged[NODE_PLANT].get("model_config") or files.plant
    model_cfg = _as_config_error(lambda: load_model_config(plant_file), plant_file)
    u_max = model_cfg.valve.u_max_kg_s

    validations: dict[str, ValidationConfig] = {}
    for node in NODES:
        sub = unflatten({k: v for k, v in merged[node].items() if k.startswith("validation.")})
        validations[node] = ValidationConfig.from_params(sub, u_max, homes[FILE_SAFETY], node)
    safety = files.safety
    ObserverSafetyConfig.from_params(_sub(merged[NODE_OBSERVER], "safety."), safety, NODE_OBSERVER)
    from hrsg_pinn.guard import GuardConfig  # lazy: torch
    GuardConfig.from_params(_sub(merged[NODE_PINN], "safety."), safety, NODE_PINN)
    ctrl = SafetyConfig.from_params(_sub(merged[NODE_CONTROLLER], "safety."), safety,
                                    NODE_CONTROLLER)
    valve = ValveSafetyConfig.from_params(_sub(merged[NODE_PLANT], "safety."), safety, NODE_PLANT)
    if ctrl.fixed_opening_kg_s > u_max:
        raise ConfigError(safety, f"{NODE_CONTROLLER}.safety.fixed_opening_kg_s",
                          f"{ctrl.fixed_opening_kg_s} is outside the valve range [0, {u_max}] "
                          f"of {model_cfg.source}")
    if valve.command_fixed_kg_s > u_max:
        raise ConfigError(safety, f"{NODE_PLANT}.safety.command_fixed_kg_s",
                          f"{valve.command_fixed_kg_s} is outside the valve range [0, {u_max}] "
                          f"of {model_cfg.source}")

    if run_params is not None and NODE_DIAGNOSIS in run_params:
        merged[NODE_DIAGNOSIS] = _check_diagnosis(docs, files.diagnosis, homes[FILE_GRAPH])
    scen = _as_config_error(lambda: load_scenario(scenario, list(scenario_overrides)), scenario)
    _as_config_error(lambda: scen.check_against(model_cfg), scen.source)
    sp_lo, sp_hi = scen.setpoint.min(), scen.setpoint.max()
    for node, v in validations.items():
        if not (v.dt_min_s <= scen.dt_s <= v.dt_max_s):
            raise ConfigError(safety, f"{node}.validation.dt_min_s",
                              f"scenario {scen.name} has dt_s = {scen.dt_s}, outside the accepted "
                              f"[{v.dt_min_s}, {v.dt_max_s}]: every sample would be rejected")
        if not (v.x1_min_c <= sp_lo and sp_hi <= v.x1_max_c):
            raise ConfigError(safety, f"{node}.validation.x1_min_c",
                              f"scenario {scen.name} setpoint range [{sp_lo}, {sp_hi}] degC is "
                              f"outside the accepted x1 range [{v.x1_min_c}, {v.x1_max_c}]")
        if v.enabled and v.frozen_samples > 0 and scen.noise_x1_c == 0.0:
            warnings.append(f"{node}: scenario {scen.name} has noise.x1_c = 0 and "
                            f"validation.frozen_samples = {v.frozen_samples}: a steady noise-free "
                            f"x1 will be rejected as frozen (set validation.frozen_samples: 0)")
    return PreflightResult(model_cfg=model_cfg, scenario=scen, node_params=merged,
                           warnings=warnings)


def _check_diagnosis(docs: Sequence[Mapping[str, Mapping[str, Any]]], file: Path,
                     graph_file: Path | str) -> dict[str, Any]:
    """The diagnosis node's merged parameters: its shell parameters (graph.yaml + the run's) and
    config/diagnosis.yaml under the run's ``--set hrsg_diagnosis.*`` items; ConfigError."""
    doc = check_params_document(read_params_document(file), FILE_NODES, file)
    if NODE_DIAGNOSIS not in doc:
        raise ConfigError(file, NODE_DIAGNOSIS, "missing section (the diagnosis parameters)")
    merged = _merge([*docs[:1], doc, *docs[1:]], NODE_DIAGNOSIS)
    for spec in shell_specs(NODE_DIAGNOSIS):
        if spec.name not in merged:
            raise ConfigError(graph_file, f"{NODE_DIAGNOSIS}.{spec.name}",
                              f"missing (must be {spec.allowed()}: {spec.description})")
    algo = {s.name for s in core_specs(NODE_DIAGNOSIS)}
    DiagnosisConfig.from_params(unflatten({k: v for k, v in merged.items() if k in algo}), file)
    return merged


#: Nodes ``hrsg run --respawn`` may restart: the plant is the simulated process and the clock
#: (its state cannot be rebuilt), the recorder holds the open bag. The diagnosis (``--diagnosis``
#: only) resumes from its checkpoint (``hrsg_ros.session.add_checkpoints``).
RESPAWNABLE: tuple[str, ...] = (NODE_OBSERVER, NODE_PINN, NODE_CONTROLLER, NODE_DIAGNOSIS)


def check_respawn(mode: str, nodes: Sequence[str], delay_s: float, max_respawns: int) -> None:
    """Validate the orchestrator's respawn options (``hrsg run --respawn NODE,...
    --respawn-delay S --max-respawns N``); ConfigError naming the option."""
    unknown = sorted(set(nodes) - set(RESPAWNABLE))
    if unknown:
        raise ConfigError("--respawn", ",".join(unknown),
                          f"only {list(RESPAWNABLE)} can be respawned (the plant is the clock and "
                          f"the simulated state, the recorder holds the bag)")
    if nodes and mode != "realtime":
        raise ConfigError("--respawn", ",".join(nodes),
                          "respawn needs --mode realtime: in lockstep the plant waits for the "
                          "command of sample k, which a restarted node cannot produce without "
                          "the samples it missed (a dying node fails a lockstep run)")
    if not (0.0 <= delay_s <= 60.0):
        raise ConfigError("--respawn-delay", str(delay_s), "must be in [0, 60] s")
    if not (1 <= max_respawns <= 100):
        raise ConfigError("--max-respawns", str(max_respawns), "must be in [1, 100]")


#: Largest ROS_DOMAIN_ID the default (Fast DDS / RTPS) discovery ports allow on Linux: the
#: port of domain 233 would exceed 65535 (ROS 2 docs, "The ROS_DOMAIN_ID").
ROS_DOMAIN_ID_MAX = 232


def check_domain_id(option: int | None, environ: Mapping[str, str] | None = None) -> int | None:
    """The requested ROS domain: ``--domain-id``, else ``$ROS_DOMAIN_ID``, else None (pick one).

    Raises ConfigError naming the option or the variable unless it is an integer in
    0..:data:`ROS_DOMAIN_ID_MAX`. An empty or unset variable means "not set".
    """
    allowed = f"must be an integer in 0..{ROS_DOMAIN_ID_MAX} (the default DDS discovery ports)"
    if option is not None:
        if not 0 <= option <= ROS_DOMAIN_ID_MAX:
            raise ConfigError("--domain-id", str(option), allowed)
        return option
    env = os.environ if environ is None else environ
    text = env.get("ROS_DOMAIN_ID", "")
    if not text.strip():
        return None
    if not text.strip().isdigit() or not 0 <= int(text) <= ROS_DOMAIN_ID_MAX:
        raise ConfigError("$ROS_DOMAIN_ID", repr(text), allowed)
    return int(text)


def check_timeout(option: str, value: float | None, *, optional: bool = True) -> float | None:
    """``value`` if it is a finite number of seconds > 0 (or None when ``optional``), else
    ConfigError naming ``option``."""
    if value is None and optional:
        return None
    if value is None or not math.isfinite(value) or value <= 0:
        raise ConfigError(option, str(value), "must be a number of seconds > 0")
    return float(value)


def check_graph_options(domain_id: int | None, timeout_s: float | None,
                        connect_timeout_s: float) -> int | None:
    """The checks of a graph run's environment and timeouts before any process starts
    (:func:`check_domain_id`, :func:`check_timeout`); returns the requested domain."""
    check_timeout("--timeout", timeout_s)
    check_timeout("--connect-timeout", connect_timeout_s, optional=False)
    return check_domain_id(domain_id)


@dataclass(frozen=True)
class ValidityLimits:
    """When a graph run counts as valid (``hrsg_orchestrator`` section of config/graph.yaml).

    max_late_tick_share: realtime ticks that applied a stale command, share of the samples.
    max_missed_command_share: samples whose command never reached the plant, share.
    """

    max_late_tick_share: float
    max_missed_command_share: float


#: Parameters of the ``hrsg_orchestrator`` section of config/graph.yaml.
VALIDITY_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("validity.max_late_tick_share", "largest share of late ticks of a valid run",
              float, 0.0, 1.0),
    ParamSpec("validity.max_missed_command_share", "largest share of samples without a command "
              "at the plant of a valid run", float, 0.0, 1.0),
)


def load_validity_limits(path: str | Path | None = None) -> ValidityLimits:
    """The :class:`ValidityLimits` of config/graph.yaml (or ``path``); ConfigError if invalid."""
    file = Path(path) if path is not None else config_path("graph.yaml")
    doc = read_params_document(file)
    body = doc.get(NODE_ORCHESTRATOR)
    if not isinstance(body, Mapping) or not isinstance(body.get("ros__parameters"), Mapping):
        raise ConfigError(file, f"{NODE_ORCHESTRATOR}.ros__parameters", "missing or not a mapping")
    flat = flatten(body["ros__parameters"])
    table = {s.name: s for s in VALIDITY_SPECS}
    for name in flat:
        if name not in table:
            raise ConfigError(file, f"{NODE_ORCHESTRATOR}.{name}",
                              f"unknown key (allowed: {sorted(table)})")
    values = {}
    for spec in VALIDITY_SPECS:
        key = f"{NODE_ORCHESTRATOR}.{spec.name}"
        if spec.name not in flat:
            raise ConfigError(file, key, f"missing (must be {spec.allowed()}: {spec.description})")
        values[spec.name.split(".", 1)[1]] = spec.check(flat[spec.name], file, key)
    return ValidityLimits(**values)


T = TypeVar("T")


def _as_config_error(call: Callable[[], T], file: str | Path) -> T:
    """Run a loader; anything but a ConfigError that bad *content* can provoke (a YAML integer
    beyond float range, bytes that are not UTF-8, an unreadable path) becomes a ConfigError on
    ``file``, so preflight's only failure mode is ConfigError."""
    try:
        return call()
    except ConfigError:
        raise
    except (OverflowError, UnicodeError, OSError, TypeError, ValueError) as exc:
        raise ConfigError(file, "(file)", f"unreadable or invalid content: "
                          f"{type(exc).__name__}: {exc}") from None


def _sub(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    return unflatten({k: v for k, v in params.items() if k.startswith(prefix)})


__all__ = ["preflight", "PreflightFiles", "PreflightResult", "check_params_document",
           "read_params_document", "core_specs", "shell_specs", "safety_specs", "NODES",
           "check_respawn", "RESPAWNABLE", "check_domain_id", "check_timeout",
           "check_graph_options", "ValidityLimits", "load_validity_limits"]


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m hrsg_harness.preflight SCENARIO [key=value ...]``: 0 if ok, 2 on ConfigError."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m hrsg_harness.preflight SCENARIO [key=value ...]", file=sys.stderr)
        return 2
    try:
        result = preflight(args[0], args[1:])
    except ConfigError as exc:
        print(f"preflight: configuration error: {exc}", file=sys.stderr)
        return 2
    for w in result.warnings:
        print(f"preflight: warning: {w}", file=sys.stderr)
    print(f"preflight: ok ({result.scenario.name}, {result.scenario.n_samples} samples)")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
