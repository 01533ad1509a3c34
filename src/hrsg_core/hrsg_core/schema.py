"""Typed, range-checked parameter tables, declared once on the config dataclasses.

A config dataclass declares each parameter as a field made by :func:`param` (meaning with unit,
range or choices; the type is the field's annotation: ``float``, ``int``, ``bool`` or ``str``).
A field whose type is another such dataclass is a nested section (``paper: PaperParams`` ->
``paper.lr``); a field made without :func:`param` is not a parameter and is passed to
:func:`from_params` as a keyword. From that one declaration:

* :func:`specs` gives the :class:`ParamSpec` table (dotted ROS names) the ROS shells declare,
  hrsg_harness.preflight checks, and :func:`validate` applies;
* :func:`from_params` validates a ``ros__parameters`` mapping (nested or flat: :func:`flatten`)
  and builds the dataclass, the one check of a mapping; :func:`build` builds it from values
  already checked against the same table (a ROS node's declared parameters);
  :func:`check_fields` re-checks an instance (for ``__post_init__``).

There are no default numbers here or in the cores: the YAML files under config/ hold them.
Errors are :class:`hrsg_core.config.ConfigError` naming the file, the full key
(``<node>.<dotted.name>``) and the allowed range / choices.
"""
from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self, TypeVar

from hrsg_core.config import ConfigError, check_number, range_text

T = TypeVar("T")
_META = "hrsg_param"
_KINDS: dict[Any, type] = {float: float, int: int, bool: bool, str: str}


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    name: dotted ROS parameter name (``smc.default.k_kg_s``). description: meaning and unit.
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
        """What is allowed, as the error messages say it (``a float in [0.0, 1.0]``)."""
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        article = "an" if self.kind is int else "a"
        return f"{article} {self.kind.__name__} in {range_text(self.min, self.max)}"

    def check(self, value: Any, file: str | Path, key: str) -> Any:
        """The validated value (ints widened to float for float params) or ConfigError."""
        if self.kind is bool or self.kind is str:
            ok = isinstance(value, self.kind) and (self.choices is None or value in self.choices)
            if not ok:
                raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
            return value
        if self.kind is int and (isinstance(value, bool) or not isinstance(value, (int, float))
                                 or (isinstance(value, float) and not value.is_integer())):
            raise ConfigError(file, key, f"must be {self.allowed()}, got {value!r}")
        x = check_number(value, file, key, self.min, self.max, kind=self.kind.__name__)
        return int(value) if self.kind is int else x


@dataclass(frozen=True)
class _Doc:
    description: str
    min: float | None
    max: float | None
    choices: tuple[str, ...] | None


def param(description: str, min: float | None = None, max: float | None = None,
          choices: Sequence[str] | None = None) -> Any:
    """A dataclass field declaring a parameter: meaning with unit, inclusive range or choices."""
    doc = _Doc(description, min, max, tuple(choices) if choices is not None else None)
    return dataclasses.field(metadata={_META: doc})


def _members(cls: type) -> list[tuple[str, Any, _Doc | None]]:
    """(field name, resolved type, parameter doc or None) of a dataclass, in field order."""
    hints = typing.get_type_hints(cls)
    return [(f.name, hints[f.name], f.metadata.get(_META)) for f in dataclasses.fields(cls)]


def specs(cls: type, prefix: str = "") -> tuple[ParamSpec, ...]:
    """The parameter table of dataclass ``cls``, names prefixed with ``prefix`` (``"safety."``)."""
    return _specs(cls, prefix)


def section() -> Any:
    """A dataclass field holding a nested parameter section (its type: another table)."""
    return dataclasses.field(metadata={})


@functools.cache
def _specs(cls: Any, prefix: str) -> tuple[ParamSpec, ...]:
    out: list[ParamSpec] = []
    for name, tp, doc in _members(cls):
        if doc is not None:
            kind = _KINDS.get(tp)
            if kind is None:
                raise TypeError(f"{cls.__name__}.{name}: a parameter must be float, int, bool "
                                f"or str, not {tp!r}")
            out.append(ParamSpec(prefix + name, doc.description, kind, doc.min, doc.max,
                                 doc.choices))
        elif dataclasses.is_dataclass(tp):
            out.extend(specs(tp, f"{prefix}{name}."))  # type: ignore[arg-type]
    return tuple(out)


def _full_key(node: str, name: str) -> str:
    return f"{node}.{name}" if node else name


def validate(table: Iterable[ParamSpec], params: Mapping[str, Any], file: str | Path,
             node: str, prefix: str = "", overrides: Mapping[str, Any] | None = None,
             overrides_file: str | Path = "") -> dict[str, Any]:
    """Check ``params`` against ``table``; return ``{spec.name: value}`` for every spec.

    ``params`` may be nested (as in the YAML) or flat with dotted names. Only names starting with
    ``prefix`` are considered part of this table (pass ``prefix`` when several tables share one
    node section); an unknown name under the prefix, a missing one, a section given as a plain
    value, or a bad value raises :class:`ConfigError` whose key is ``<node>.<name>``.
    ``overrides`` (flat names, e.g. ``--set`` items) replace values of ``params``; their errors
    name ``overrides_file`` instead of ``file``.
    """
    by_name = {s.name: s for s in table}
    if not isinstance(params, Mapping):
        raise ConfigError(file, node or prefix.rstrip(".") or "(file)", "must be a mapping")
    given = {k: v for k, v in (overrides or {}).items() if k.startswith(prefix)}
    mine = {k: v for k, v in flatten(params).items() if k.startswith(prefix)} | given

    def source(name: str) -> str | Path:
        return overrides_file if name in given else file

    unknown = sorted(set(mine) - set(by_name))
    if unknown:
        name = unknown[0]
        if any(s.startswith(name + ".") for s in by_name):
            raise ConfigError(source(name), _full_key(node, name), "must be a mapping")
        raise ConfigError(source(name), _full_key(node, name),
                          f"unknown key (allowed: {sorted(by_name)})")
    out: dict[str, Any] = {}
    for name, spec in by_name.items():
        if name not in mine:
            raise ConfigError(file, _full_key(node, name), f"missing (must be {spec.allowed()})")
        out[name] = spec.check(mine[name], source(name), _full_key(node, name))
    return out


def build(cls: type[T], values: Mapping[str, Any], prefix: str = "", **extra: Any) -> T:
    """Dataclass ``cls`` from validated flat ``values`` (:func:`validate`); ``extra``: the fields
    that are not parameters."""
    kwargs: dict[str, Any] = {}
    for name, tp, doc in _members(cls):
        if name in extra:
            kwargs[name] = extra[name]
        elif doc is not None:
            kwargs[name] = values[prefix + name]
        elif dataclasses.is_dataclass(tp):
            kwargs[name] = build(tp, values, f"{prefix}{name}.")  # type: ignore[arg-type]
    return cls(**kwargs)


def from_params(cls: type[T], params: Mapping[str, Any], file: str | Path, node: str = "",
                prefix: str = "", overrides: Mapping[str, Any] | None = None,
                overrides_file: str | Path = "", **extra: Any) -> T:
    """Validate ``params`` (a node's ros__parameters, nested or flat; ``overrides`` on top, as
    for :func:`validate`) against ``specs(cls, prefix)`` and build ``cls``, the one check of a
    mapping; only names under ``prefix`` are read. Raises ConfigError."""
    values = validate(specs(cls, prefix), params, file, node, prefix, overrides, overrides_file)
    return build(cls, values, prefix, **extra)


class ParamTable:
    """Base of a parameter dataclass read from one node's sub-mapping.

    Class keywords (``class C(ParamTable, node=..., prefix="safety.", checked=True)``):
    ``node`` (default node name in error keys), ``prefix`` (of the parameter names),
    ``checked`` (re-check every field on construction, so a directly built instance is valid
    too). Gives :meth:`from_params` and :meth:`specs`.
    """

    node: ClassVar[str] = ""
    prefix: ClassVar[str] = ""
    checked: ClassVar[bool] = False

    def __init_subclass__(cls, node: str = "", prefix: str = "", checked: bool = False,
                          **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.node, cls.prefix, cls.checked = node, prefix, checked

    def __post_init__(self) -> None:
        if self.checked:
            check_fields(self, type(self).__name__, self.prefix)

    @classmethod
    def from_params(cls, params: Mapping[str, Any], file: str | Path = "(parameters)",
                    node: str | None = None) -> Self:
        """From the node's ros__parameters (nested or flat); reads names under ``prefix`` only."""
        return from_params(cls, params, file, cls.node if node is None else node, cls.prefix)

    @classmethod
    def specs(cls) -> tuple[ParamSpec, ...]:
        """The table's declared parameters (names with ``prefix``)."""
        return specs(cls, cls.prefix)


def check_fields(obj: Any, file: str, prefix: str = "") -> None:
    """Re-check every parameter field of dataclass instance ``obj`` (ConfigError if bad)."""
    for spec in specs(type(obj), prefix):
        value: Any = obj
        for part in spec.name[len(prefix):].split("."):
            value = getattr(value, part)
        spec.check(value, file, spec.name)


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


def strip(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``{"pi.kc": 1}`` with prefix ``"pi."`` -> ``{"kc": 1}`` (keys of one sub-table)."""
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}
