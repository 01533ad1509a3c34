"""The inputs of one in-process run: the scenario and the node configs with ``--set`` applied.

``--set`` items are split by :func:`hrsg_core.params.split_set_items`: a key whose first part is a
node section of the harness (``hrsg_observer``, ``hrsg_pinn``, ``hrsg_controller``) sets that
node's parameter (``hrsg_controller.smc.default.k_kg_s=2``, the same path ``hrsg run --set``
takes); every other key overrides the scenario (``plant_mismatch.K1=1.02``). The merged node
parameters are checked once, when :func:`hrsg_harness.closed_loop.node_configs` builds the cores'
configs; scenario keys by :func:`hrsg_plant_sim.scenario.load_scenario`. Both raise
:class:`ConfigError` naming the key (file ``--set`` for a key the items gave).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hrsg_core.params import split_set_items
from hrsg_core.paths import config_path
from hrsg_core.schema import flatten
from hrsg_harness.closed_loop import NODE_SECTIONS, NodeConfigs, load_node_params, node_configs
from hrsg_plant_sim.scenario import Scenario, load_scenario


def apply_node_overrides(base: Mapping[str, Mapping[str, Any]],
                         node_items: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``base`` (``{node: ros__parameters}``) with ``node_items`` (flat names) merged in, as flat
    dotted names per node. Not checked: :func:`hrsg_harness.closed_loop.node_configs` does."""
    out: dict[str, dict[str, Any]] = {}
    for node, params in base.items():
        flat = flatten(params)
        flat.update(node_items.get(node, {}))
        out[node] = flat
    return out


def resolve_run_inputs(scenario: str | Path, items: Sequence[str],
                       params_file: str | Path | None = None) -> tuple[Scenario, NodeConfigs]:
    """The scenario and the checked node configs of one in-process run with ``--set`` ``items``.

    ``params_file``: the ros__parameters file (default config/nodes.yaml). Raises ConfigError.
    """
    scen_items, node_items = split_set_items(items, NODE_SECTIONS)
    sc = load_scenario(scenario, scen_items)
    file = Path(params_file) if params_file is not None else config_path("nodes.yaml")
    merged = apply_node_overrides(load_node_params(file), node_items)
    return sc, node_configs(merged, file, node_items)
