"""What a replay runs and with what: the chosen nodes, the recorded feeds, the setpoint plan.

A node not in ``nodes`` is replaced by its recorded topic (:func:`plan_feeds` checks it is
there); the controller's setpoint is the recording's measured one (``setpoint_c`` of
PlantMeasurement, a historian setpoint column) where it has one, elsewhere ``--scenario``, else
the bag's scenario (``custom_data.hrsg_scenario``), else a constant (``--setpoint-c``, else
``setpoint_c`` of config/plant.yaml), sampled at the recording's ``dt_s``
(:func:`plan_setpoint`).
"""
from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_core.config import ConfigError, check_choice
from hrsg_core.names import (
    ESTIMATORS,
    FORMULATIONS,
    NODE_CONTROLLER,
    NODE_OBSERVER,
    NODE_PINN,
    REPLAY_CONTROLLERS,
    TOPIC_FAULT,
    TOPIC_STATE,
)
from hrsg_core.signals import setpoint_in_force
from hrsg_harness.run_inputs import load_node_params
from hrsg_plant_sim.model import ModelConfig
from hrsg_plant_sim.scenario import Scenario, load_scenario, resolve_scenario
from hrsg_replay.sources import RecordedSource, ReplaySample

OBSERVER = "observer"
PINN = "pinn"
CONTROLLER = "controller"
ALL_NODES: tuple[str, ...] = (OBSERVER, PINN, CONTROLLER)
#: ``--nodes`` name -> ROS node name (the section of config/nodes.yaml).
NODE_ROS_NAMES: dict[str, str] = {OBSERVER: NODE_OBSERVER, PINN: NODE_PINN,
                                  CONTROLLER: NODE_CONTROLLER}

#: The player's module (its node name: :data:`hrsg_core.names.NODE_PLAYER`).
PLAYER_MODULE = "hrsg_replay.player"


class ReplayError(RuntimeError):
    """A replay cannot run as asked (the message says why and what to change)."""


def parse_nodes(value: str | Sequence[str]) -> tuple[str, ...]:
    """``"observer,pinn"`` (or a list) -> the chosen nodes in canonical order."""
    items = value.split(",") if isinstance(value, str) else list(value)
    names = [s.strip() for s in items if s.strip()]
    unknown = [s for s in names if s not in ALL_NODES]
    if unknown or not names:
        raise ConfigError("--nodes", ",".join(names) or "(empty)",
                          f"choose one or more of {', '.join(ALL_NODES)} (comma separated)")
    return tuple(n for n in ALL_NODES if n in names)


# --------------------------------------------------------------------------------------------
# Configuration and plans
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayConfig:
    """What to replay with. ``scenario``/``setpoint_c``: the controller's setpoint schedule
    (module docstring); ``params_file``: node parameters (default config/nodes.yaml)."""

    nodes: tuple[str, ...] = ALL_NODES
    controller: str = "smc"
    formulation: str = "default"
    estimator: str = ESTIMATORS[0]
    scenario: str | None = None
    setpoint_c: float | None = None
    params_file: Path | None = None

    def __post_init__(self) -> None:
        parse_nodes(self.nodes)
        check_choice("--controller", self.controller, REPLAY_CONTROLLERS, " in a replay")
        check_choice("--formulation", self.formulation, FORMULATIONS)
        check_choice("--estimator", self.estimator, ESTIMATORS)
        if self.estimator != ESTIMATORS[0] and PINN not in self.nodes:
            raise ConfigError("--estimator", self.estimator,
                              "selects the fault estimator node: needs pinn in --nodes")
        if self.setpoint_c is not None and not (0.0 <= self.setpoint_c <= 700.0):
            raise ConfigError("--setpoint-c", str(self.setpoint_c), "must be in [0, 700] degC")


@dataclass(frozen=True)
class Feeds:
    """Which inputs come from the recording, and phi_hat_{-1} of the observer."""

    state_from_recording: bool
    fault_from_recording: bool
    initial_phi_hat: float | None      # None: the replayed PINN's initial estimate


def plan_feeds(source: RecordedSource, nodes: Sequence[str]) -> Feeds:
    """Check that every chosen node's inputs exist; raise :class:`ReplayError` if not."""
    chosen = set(nodes)
    need_state = OBSERVER not in chosen and bool(chosen & {PINN, CONTROLLER})
    need_fault = PINN not in chosen and bool(chosen & {OBSERVER, CONTROLLER})
    samples = source.all_samples()
    if not samples:
        raise ReplayError(f"{source.description}: no valid sample to replay "
                          f"({len(source.skipped)} skipped)")
    for what, need, attr, topic in (("observer", need_state, "state", TOPIC_STATE),
                                    ("pinn", need_fault, "fault", TOPIC_FAULT)):
        if not need:
            continue
        missing = [s.index for s in samples if getattr(s, attr) is None]
        if missing:
            raise ReplayError(
                f"{source.description}: the {what} is not among --nodes, so its recorded {topic} "
                f"is needed, but {len(missing)} of {len(samples)} samples lack it (first: replay "
                f"sample {missing[0]}); add {what} to --nodes")
    prior: float | None = None
    if OBSERVER in chosen and PINN not in chosen:
        first = samples[0].state
        if first is None:
            raise ReplayError(f"{source.description}: observer without pinn needs the recorded "
                              f"phi_hat_{{-1}} ({TOPIC_STATE} of sample 0); add pinn to --nodes")
        prior = float(first.phi_hat_used)
    return Feeds(state_from_recording=need_state, fault_from_recording=need_fault,
                 initial_phi_hat=prior)


@dataclass(frozen=True)
class SetpointPlan:
    """The controller's setpoint schedule: a scenario file (the node's ``scenario`` parameter),
    where the recording has no measured setpoint (``measured`` of its samples have one)."""

    scenario: Scenario
    yaml_text: str | None        # a generated constant-setpoint scenario (None: ``file``)
    file: Path | None
    origin: str
    measured: int = 0

    def materialize(self, directory: Path) -> Path:
        """The file the controller node reads (the generated one is written into ``directory``)."""
        if self.file is not None:
            return self.file
        path = Path(directory) / "replay_setpoint.yaml"
        path.write_text(self.yaml_text or "")
        return path

    def reference(self, n: int) -> list[float]:
        """x1_ref of replay samples 0..n-1, by the controller node's rule (the scenario's
        profile sampled at k dt_s of the scenario; the profile itself beyond its length)."""
        sc = self.scenario
        m = sc.n_samples
        sampled = sc.setpoint.sample(np.arange(m) * sc.dt_s).tolist()
        return [sampled[k] if k < m else sc.setpoint.at(k * sc.dt_s) for k in range(n)]

    def in_force(self, samples: Sequence[ReplaySample]) -> list[float]:
        """The setpoint the controller follows at each replay sample (degC): the measured one
        where finite, else :meth:`reference` (:func:`hrsg_core.signals.setpoint_in_force`)."""
        return [setpoint_in_force(s.meas, r)
                for s, r in zip(samples, self.reference(len(samples)), strict=True)]


def plan_setpoint(source: RecordedSource, cfg: ReplayConfig,
                  model_cfg: ModelConfig) -> SetpointPlan:
    """The measured setpoint where the recording has one, elsewhere ``--scenario``, else the
    bag's scenario, else a constant setpoint (module docstring); ``origin`` says which. Raises
    :class:`ReplayError` when the scenario's ``dt_s`` is not the recording's."""
    plan = _schedule_plan(source, cfg, model_cfg)
    samples = source.all_samples()
    measured = sum(math.isfinite(s.meas.setpoint_c) for s in samples)
    if measured == 0:
        return replace(plan, origin=f"{plan.origin} (the recording has no measured setpoint)")
    where = "every sample" if measured == len(samples) else (
        f"{measured} of {len(samples)} samples; elsewhere {plan.origin}")
    return replace(plan, origin=f"the recording's measured setpoint ({where})",
                   measured=measured)


def _schedule_plan(source: RecordedSource, cfg: ReplayConfig,
                   model_cfg: ModelConfig) -> SetpointPlan:
    if cfg.scenario is not None:
        file = resolve_scenario(cfg.scenario).resolve()
        return _scenario_plan(source, load_scenario(file), file, f"--scenario {cfg.scenario}")
    custom = getattr(source, "custom_data", {})
    name = custom.get("hrsg_scenario") if cfg.setpoint_c is None else None
    if name:
        try:
            file = resolve_scenario(name).resolve()
            named = load_scenario(file)
        except ConfigError:
            named = None
        if named is not None:
            return _scenario_plan(source, named, file,
                                  f"scenario {name} named by the bag's custom_data")
    value = cfg.setpoint_c if cfg.setpoint_c is not None else model_cfg.setpoint_c
    dt = source.dt_s
    n = max(2, source.n_samples + 1)
    doc = {"name": "replay_setpoint", "duration_s": float(n * dt), "dt_s": float(dt),
           "setpoint_c": float(value)}
    text = ("# Written by hrsg replay: the controller's constant setpoint (only the setpoint "
            "is read).\n" + yaml.safe_dump(doc, sort_keys=False))
    with tempfile.TemporaryDirectory(prefix="hrsg-setpoint-") as tmp:
        path = Path(tmp) / "replay_setpoint.yaml"
        path.write_text(text)
        scenario = load_scenario(path)
    origin = ("--setpoint-c" if cfg.setpoint_c is not None else
              f"setpoint_c of {model_cfg.source}") + f" = {value:g} degC (constant)"
    return SetpointPlan(scenario, text, None, origin)


def _scenario_plan(source: RecordedSource, scenario: Scenario, file: Path,
                   origin: str) -> SetpointPlan:
    if scenario.dt_s != source.dt_s:
        raise ReplayError(f"{origin}: dt_s is {scenario.dt_s:g} s, {source.description} is "
                          f"sampled every {source.dt_s:g} s: the controller would take the "
                          "setpoint of the wrong sample; give --setpoint-c or a scenario with "
                          f"dt_s {source.dt_s:g}")
    return SetpointPlan(scenario, None, file, origin)


def load_replay_params(cfg: ReplayConfig) -> dict[str, dict[str, Any]]:
    """The node parameters (observer, PINN, controller) of a replay."""

    return load_node_params(cfg.params_file)


