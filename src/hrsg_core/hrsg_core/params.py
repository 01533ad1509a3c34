"""Read configuration: YAML files (:func:`read_yaml_file`), a node's ``ros__parameters``
(config/nodes.yaml, config/graph.yaml: :func:`load_ros_parameters`), ``--set key=value`` items
(:func:`split_set_items`).

The same files are handed to the ROS nodes with ``--ros-args --params-file``, so the harness and
the graph take their defaults from one place. Layout::

    hrsg_observer:
      ros__parameters:
        lam1: 0.5

Reading only: values are checked against their declaration in :mod:`hrsg_core.schema`.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key: str, line: int) -> None:
        super().__init__(key)
        self.key = key
        self.line = line


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:       # unhashable key: construct_mapping reports it
                break
            if duplicate:
                raise _DuplicateKey(str(key), key_node.start_mark.line + 1)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def read_yaml_file(file: Path) -> Any:
    """Parse a YAML file; every way it can fail (missing, a directory, unreadable, not UTF-8, bad
    YAML, a key given twice in one mapping) is a ConfigError naming the file (and key, line)."""
    if file.is_dir():
        raise ConfigError(file, "(file)", "is a directory, expected a YAML file")
    try:
        return yaml.load(file.read_text(encoding="utf-8"), Loader=_StrictLoader)  # noqa: S506
    except FileNotFoundError:
        raise ConfigError(file, "(file)", "not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(file, "(file)", f"cannot be read as UTF-8 text: {exc}") from None
    except _DuplicateKey as exc:
        raise ConfigError(file, exc.key, f"given twice (second time on line {exc.line}); "
                          "each key may appear once per mapping") from None
    except yaml.YAMLError as exc:
        raise ConfigError(file, "(file)", f"invalid YAML: {exc}") from None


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


#: The "file" a ``--set`` item's errors name.
SET_FILE = "--set"


def split_set_items(items: Sequence[str], node_names: Sequence[str]
                    ) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """``--set key=value`` items -> (scenario items, ``{node: {flat parameter name: value}}``).

    A key whose first part is one of ``node_names`` sets that node's ROS parameter
    (``hrsg_controller.smc.default.k_kg_s=2``); every other item is a scenario override
    (``plant_mismatch.K1=1.02``, kept as text for :func:`hrsg_plant_sim.scenario.load_scenario`).
    Node values are parsed as YAML, not checked; ConfigError (file ``--set``) for a value that
    is not YAML.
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
