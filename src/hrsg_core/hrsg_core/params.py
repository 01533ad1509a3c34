"""Read ``ros__parameters`` YAML files (config/nodes.yaml, config/graph.yaml) for the cores.

The same files are handed to the ROS nodes with ``--ros-args --params-file``, so the harness and
the graph take their defaults from one place. Layout::

    hrsg_observer:
      ros__parameters:
        lam1: 0.5
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError, read_yaml_file
from hrsg_core.paths import config_path


def load_ros_parameters(node_name: str, path: str | Path | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` mapping of ``node_name`` in ``path`` (default config/nodes.yaml)."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    raw = read_yaml_file(file)
    if not isinstance(raw, Mapping) or node_name not in raw:
        raise ConfigError(file, node_name, "node section missing")
    section = raw[node_name]
    if not isinstance(section, Mapping) or not isinstance(section.get("ros__parameters"), Mapping):
        raise ConfigError(file, f"{node_name}.ros__parameters", "missing or not a mapping")
    return dict(section["ros__parameters"])


def flatten(params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> ROS dotted parameter names (``smc: {k: 1}`` -> ``{"smc.k": 1}``)."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def unflatten(params: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten`."""
    out: dict[str, Any] = {}
    for name, value in params.items():
        node = out
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out
