"""Typed, range-checked parameter tables for the algorithm cores (config/nodes.yaml).

Each core (observer, PINN, controller) declares its parameters once as a tuple of
:class:`ParamSpec` (dotted ROS name, description with unit, type, allowed range or choices).
:func:`validate` checks a ``ros__parameters`` mapping (nested or already flattened) against such a
table and returns the flat ``name -> value`` dict the config dataclasses are built from. The same
tables let the ROS nodes declare their parameters with descriptions and ranges. There are no
default numbers here or in the cores: config/nodes.yaml is the single source of defaults.

Errors are :class:`hrsg_plant_sim.model.ConfigError` naming the file, the full key
(``<node>.<dotted.name>``) and the allowed range / choices.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError, finite_float
from hrsg_core.params import flatten


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    name: dotted ROS parameter name (``smc_default.k_kg_s``). description: meaning and unit.
    kind: ``float``, ``int``, ``bool`` or ``str``. min/max: inclusive numeric range (numbers only).
    choices: allowed values (strings only).
    """

    name: str
    description: str
    kind: type
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None

    def allowed(self) -> str:
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        if self.kind is bool:
            return "true or false"
        return f"a {self.kind.__name__} in [{self.min}, {self.max}]"

    def check(self, value: Any, file: str | Path, key: str) -> Any:
        """The validated value (ints widened to float for float params) or ConfigError."""
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
            return value
        if self.kind is str:
            if not isinstance(value, str) or (self.choices is not None and value not in self.choices):
                raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
        if self.kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
            value = int(value)
        else:
            value = finite_float(value, file, key, self.allowed())
        if not math.isfinite(value) or (self.min is not None and value < self.min) or (
                self.max is not None and value > self.max):
            raise ConfigError(file, key, f"{value} is outside the allowed range [{self.min}, {self.max}]")
        return value


def validate(specs: Iterable[ParamSpec], params: Mapping[str, Any], file: str | Path,
             node: str, prefix: str = "") -> dict[str, Any]:
    """Check ``params`` against ``specs``; return ``{spec.name: value}`` for every spec.

    ``params`` may be nested (as in the YAML) or flat with dotted names. Only names starting with
    ``prefix`` are considered part of this table (pass ``prefix`` when several tables share one
    node section); an unknown name under the prefix, a missing one, or a bad value raises
    :class:`ConfigError` whose key is ``<node>.<name>``.
    """
    table = {s.name: s for s in specs}
    flat = flatten(params)
    mine = {k: v for k, v in flat.items() if k.startswith(prefix)}
    unknown = sorted(set(mine) - set(table))
    if unknown:
        raise ConfigError(file, f"{node}.{unknown[0]}", f"unknown key (allowed: {sorted(table)})")
    out: dict[str, Any] = {}
    for name, spec in table.items():
        if name not in mine:
            raise ConfigError(file, f"{node}.{name}", f"missing (must be {spec.allowed()})")
        out[name] = spec.check(mine[name], file, f"{node}.{name}")
    return out


def strip(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``{"pi.kc": 1}`` with prefix ``"pi."`` -> ``{"kc": 1}`` (keys of one sub-table)."""
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}
