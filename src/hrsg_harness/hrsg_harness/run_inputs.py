"""The inputs of one in-process run: the scenario and the checked node configs, ``--set`` applied.

``--set`` items are split by :func:`hrsg_core.params.split_set_items`: a key whose first part is a
node section of the harness (:data:`NODE_SECTIONS`) sets that node's parameter
(``hrsg_controller.smc.default.k_kg_s=2``, the same path ``hrsg run --set`` takes); every other
key overrides the scenario (``plant_mismatch.K1=1.02``, checked by
:func:`hrsg_plant_sim.scenario.load_scenario`). The node parameters, file and items merged, are
checked once against each node's declaration and built (:func:`node_configs`); a bad value raises
:class:`ConfigError` naming the file and ``<node>.<key>`` (file ``--set`` for a key an item gave).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_controller.factory import ControllerConfig
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.params import SET_FILE, load_ros_parameters, split_set_items
from hrsg_core.paths import config_path
from hrsg_core.schema import from_params
from hrsg_observer.smo import SmoConfig
from hrsg_pinn.config import PinnConfig
from hrsg_plant_sim.scenario import Scenario, load_scenario

#: Node sections of config/nodes.yaml the harness reads.
NODE_SECTIONS: tuple[str, ...] = (names.NODE_OBSERVER, names.NODE_PINN, names.NODE_CONTROLLER)


@dataclass(frozen=True)
class NodeConfigs:
    """The checked algorithm configs of the harness's three nodes (:func:`node_configs`)."""

    observer: SmoConfig
    pinn: PinnConfig
    controller: ControllerConfig


def load_node_params(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """``{node: ros__parameters}`` for the observer, PINN and controller (config/nodes.yaml)."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    return {node: load_ros_parameters(node, file) for node in NODE_SECTIONS}


def node_configs(params: Mapping[str, Mapping[str, Any]] | None, file: str | Path,
                 set_items: Mapping[str, Mapping[str, Any]] | None = None) -> NodeConfigs:
    """``{node: ros__parameters}`` of :data:`NODE_SECTIONS` (None: read them from ``file``) with
    ``set_items`` (``{node: {flat name: value}}``, the ``--set`` items) on top, each node
    checked once against its declaration and built. ConfigError names ``file`` (``--set`` for
    an item's key) and ``<node>.<key>``."""
    if params is None:
        params = load_node_params(file)
    for node in NODE_SECTIONS:
        if node not in params:
            raise ConfigError(file, node, "node section missing")
    items = set_items or {}
    obs, pinn, ctrl = names.NODE_OBSERVER, names.NODE_PINN, names.NODE_CONTROLLER
    return NodeConfigs(
        observer=from_params(SmoConfig, params[obs], file, obs, "", items.get(obs), SET_FILE),
        pinn=PinnConfig.from_params(params[pinn], file, items.get(pinn), SET_FILE),
        controller=from_params(ControllerConfig, params[ctrl], file, ctrl, "", items.get(ctrl),
                               SET_FILE))


def resolve_run_inputs(scenario: str | Path, items: Sequence[str],
                       params_file: str | Path | None = None) -> tuple[Scenario, NodeConfigs]:
    """The scenario and the checked node configs of one in-process run with ``--set`` ``items``.

    ``params_file``: the ros__parameters file (default config/nodes.yaml). Raises ConfigError.
    """
    scen_items, node_items = split_set_items(items, NODE_SECTIONS)
    sc = load_scenario(scenario, scen_items)
    file = Path(params_file) if params_file is not None else config_path("nodes.yaml")
    return sc, node_configs(None, file, node_items)
