"""``--set key=value`` items of an in-process run: scenario keys and node parameters.

A key whose first part is a node section of the harness (``hrsg_observer``, ``hrsg_pinn``,
``hrsg_controller``) sets that node's ROS parameter (``hrsg_controller.smc_default.k_kg_s=2``,
the same path ``hrsg run --set`` takes); every other key overrides the scenario
(``plant_mismatch.K1=1.02``). Node values are checked against the node's parameter table
(:func:`hrsg_harness.preflight.check_params_document`), scenario keys by
:func:`hrsg_plant_sim.scenario.load_scenario`; both raise :class:`ConfigError` naming the key.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from hrsg_core.config import ConfigError
from hrsg_core.schema import flatten, unflatten
from hrsg_harness.closed_loop import NODE_SECTIONS, load_node_params
from hrsg_plant_sim.scenario import Scenario, load_scenario

SET_FILE = "--set"


def split_set_items(items: Sequence[str], node_names: Sequence[str] = NODE_SECTIONS
                    ) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """``key=value`` items -> (scenario overrides, ``{node: {flat parameter name: value}}``).

    A key counts as a node parameter when its first part is in ``node_names`` (default the
    harness's three nodes; ``hrsg run`` passes every node of the graph). ConfigError for a node
    value that is not YAML.
    """
    scenario: list[str] = []
    nodes: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        head, dot, rest = key.strip().partition(".")
        if sep and dot and head in node_names:
            try:
                nodes.setdefault(head, {})[rest] = yaml.safe_load(text)
            except yaml.YAMLError as exc:
                raise ConfigError(SET_FILE, key, f"value {text!r} is not valid YAML: "
                                  f"{str(exc).splitlines()[0]}") from None
        else:
            scenario.append(item)
    return scenario, nodes


def apply_node_overrides(base: Mapping[str, Mapping[str, Any]],
                         node_items: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``base`` (``{node: ros__parameters}``) with ``node_items`` merged in, each value checked.

    Raises ConfigError (file ``--set``, key ``node.param``) for an unknown parameter or a value
    of the wrong type or range.
    """
    from hrsg_harness.preflight import FILE_NODES, check_params_document

    if node_items:
        doc = {node: {"ros__parameters": unflatten(dict(p))} for node, p in node_items.items()}
        check_params_document(doc, FILE_NODES, SET_FILE)
    out: dict[str, dict[str, Any]] = {}
    for node, params in base.items():
        flat = flatten(params)
        flat.update(node_items.get(node, {}))
        out[node] = unflatten(flat)
    return out


def resolve_run_inputs(scenario: str | Path, items: Sequence[str],
                       params_file: str | Path | None = None
                       ) -> tuple[Scenario, dict[str, dict[str, Any]]]:
    """The scenario and node parameters of one in-process run with ``--set`` ``items`` applied.

    ``params_file``: the ros__parameters file (default config/nodes.yaml). Raises ConfigError.
    """
    scen_items, node_items = split_set_items(items)
    sc = load_scenario(scenario, scen_items)
    return sc, apply_node_overrides(load_node_params(params_file), node_items)
