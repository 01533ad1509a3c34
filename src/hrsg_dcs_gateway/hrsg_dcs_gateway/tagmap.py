"""The OPC UA tag map (config/dcs_opcua.yaml): the DCS variable, signal and unit of each tag.

:func:`load_opcua_tag_map` validates the file and raises :class:`ConfigError` naming the file, the
key and what is allowed. Units: the one table :mod:`hrsg_core.units` (shared with the historian
tag map). Conversions: :meth:`TagSpec.to_ours` (server unit -> our unit, "%" of a flow -> kg/s
through ``u_max_kg_s``) and :meth:`TagSpec.from_ours` (its inverse, for writes and
for the virtual DCS, which publishes in the tag units).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrsg_core import units
from hrsg_core.config import ConfigError, finite_float
from hrsg_core.names import SIGNAL_X2
from hrsg_core.params import read_yaml_file
from hrsg_core.paths import config_path
from hrsg_plant_sim.model import load_model_config

#: Signals of a PlantMeasurement the ``measurements`` section must map, each exactly once.
MEASURED_SIGNALS: tuple[str, ...] = ("x1_c", "d1", "d2", "d3", "d4", "d5", "d6", "d7",
                                     "u_cmd_kg_s", "valve_pos_kg_s")
#: Signals the ``measurements`` section MAY map (at most once each): the attemperator-outlet
#: temperature of a plant with that transmitter (TT-502; without it PlantMeasurement.x2_c is
#: NaN). An invalid value gives NaN for that sample and never blocks the handover.
OPTIONAL_SIGNALS: tuple[str, ...] = (SIGNAL_X2,)
#: Keys of the ``block`` section (the valve block's handover tags).
BLOCK_KEYS: tuple[str, ...] = ("pid_output", "mode", "permissive", "setpoint", "remote_out",
                               "heartbeat")
#: Keys of the ``advisory`` section.
ADVISORY_KEYS: tuple[str, ...] = ("valve_recommendation", "phi_hat", "x2_hat", "health")
#: Keys the ``advisory`` section may add (written with ``hrsg gateway --diagnosis``): the valve
#: diagnosis's class (Int32 code, :data:`hrsg_dcs_gateway.advisory.VALVE_CLASS_CODES`), its
#: estimated leak (passing valve flow) and its estimated stiction S (deadband + stickband, a
#: stretch of the valve range: written as a flow, so "%" reads as % of range).
OPTIONAL_ADVISORY_KEYS: tuple[str, ...] = ("valve_class", "valve_leak", "valve_stiction")
#: Block tags the gateway may write in active mode (never in shadow mode).
ACTIVE_WRITE_KEYS: tuple[str, ...] = ("remote_out", "heartbeat")

#: OPC UA built-in DataTypes a tag map may name in ``type`` (ns=0 names, as the server reports).
INT_TYPES: tuple[str, ...] = ("SByte", "Byte", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                              "UInt64")
FLOAT_TYPES: tuple[str, ...] = ("Float", "Double")
DATA_TYPES: tuple[str, ...] = ("Boolean", *INT_TYPES, *FLOAT_TYPES, "String")
#: (lo, hi) of each integer DataType (a write outside is refused by the gateway, not sent).
INT_LIMITS: dict[str, tuple[int, int]] = {
    "SByte": (-2**7, 2**7 - 1), "Byte": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
    "UInt16": (0, 2**16 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
#: DataTypes allowed when a tag has no ``type`` key (the first is what the virtual DCS serves);
#: the keys not listed are analog (:data:`FLOAT_TYPES`, served as ``Double``).
DEFAULT_TYPES: dict[str, tuple[str, ...]] = {
    "mode": ("String",), "permissive": ("Boolean",),
    "heartbeat": ("UInt32", "UInt16", "Int32", "Int16"),
    "health": ("Int32", "Int16", "UInt16", "UInt32"), "valve_class": ("Int32", "Int16"),
}
#: Keys whose DataType may be integer only (written as integer codes or counters).
INTEGER_KEYS: tuple[str, ...] = ("heartbeat", "health", "valve_class")
#: Integer keys that need a signed DataType (valve_class: -1 = no verdict).
SIGNED_KEYS: tuple[str, ...] = ("valve_class",)
#: The DataType the virtual DCS serves an analog signal or key in by default.
ANALOG_SERVED_TYPE = "Double"


def allowed_types(key: str) -> tuple[str, ...]:
    """DataTypes a tag map's ``type`` may name for a signal or block/advisory ``key``."""
    if key in INTEGER_KEYS:
        return tuple(n for n in INT_TYPES if key not in SIGNED_KEYS or INT_LIMITS[n][0] < 0)
    return DEFAULT_TYPES.get(key, INT_TYPES + FLOAT_TYPES)


def served_type(key: str) -> str:
    """The DataType the virtual DCS serves ``key`` in unless told otherwise."""
    return DEFAULT_TYPES[key][0] if key in DEFAULT_TYPES else ANALOG_SERVED_TYPE
#: ``eu_range`` policy values: ``required`` (a tag with a ``range`` or ``eu_range`` must have
#: the EURange property on the server) or ``optional`` (a server without it is accepted).
EU_RANGE_POLICIES: tuple[str, ...] = ("required", "optional")

# signal/key -> the quantity its unit must measure (hrsg_core.units; "%" fits a mass flow)
_SIGNAL_QUANTITY: dict[str, str] = {
    "x1_c": "temperature", SIGNAL_X2: "temperature", "d4": "temperature",
    "d5": "temperature", "d1": "mass_flow",
    "d2": "mass_flow", "d7": "mass_flow", "u_cmd_kg_s": "mass_flow", "valve_pos_kg_s": "mass_flow",
    "d3": "heat_storage", "d6": "temperature_rate",
    "pid_output": "mass_flow", "remote_out": "mass_flow", "valve_recommendation": "mass_flow",
    "setpoint": "temperature", "x2_hat": "temperature",
    "mode": "dimensionless", "permissive": "dimensionless", "heartbeat": "dimensionless",
    "phi_hat": "dimensionless", "health": "dimensionless",
    "valve_class": "dimensionless", "valve_leak": "mass_flow", "valve_stiction": "mass_flow",
}


@dataclass(frozen=True)
class TagSpec:
    """One server variable: its tag name, NodeId string identifier, signal and unit."""

    tag: str
    node: str
    signal: str
    unit: str = ""
    range: tuple[float, float] | None = None   # valid range in OUR unit of the signal
    u_max_kg_s: float = 8.0
    types: tuple[str, ...] = FLOAT_TYPES        # OPC UA DataTypes the server may have
    eu_range: tuple[float, float] | None = None  # the server's EURange, in ``unit``
    remote_value: str = "REMOTE"                # mode only: the value that means REMOTE
    #: an optional signal's tag that the server may lack (``if_present: true``): a server
    #: without the node is a plant without the transmitter (signal NaN), not a map error
    if_present: bool = False

    def _linear(self) -> tuple[float, float]:
        return units.unit_conversion(self.unit, self.signal, _SIGNAL_QUANTITY.get(self.signal),
                                     self.u_max_kg_s)

    def to_ours(self, raw: float) -> float:
        """Server value (in ``unit``) -> our unit (degC, kg/s, ...)."""
        factor, offset = self._linear()
        return float(raw) * factor + offset

    def from_ours(self, value: float) -> float:
        """Our unit -> the server's ``unit`` (inverse of :meth:`to_ours`)."""
        factor, offset = self._linear()
        return (float(value) - offset) / factor

    def range_in_unit(self) -> tuple[float, float] | None:
        """``range`` converted to the server's ``unit`` (low, high), or None."""
        if self.range is None:
            return None
        a, b = self.from_ours(self.range[0]), self.from_ours(self.range[1])
        return (min(a, b), max(a, b))

    def in_range(self, value: float) -> bool:
        """Finite and inside ``range`` (no range: finite)."""
        if not math.isfinite(value):
            return False
        return self.range is None or self.range[0] <= value <= self.range[1]


@dataclass(frozen=True)
class OpcUaTagMap:
    """config/dcs_opcua.yaml, validated: measurement, block and advisory tags by signal/key."""

    namespace_uri: str
    staleness_s: float
    measurements: dict[str, TagSpec]      # signal -> spec
    block: dict[str, TagSpec]             # BLOCK_KEYS -> spec
    advisory: dict[str, TagSpec]          # ADVISORY_KEYS (+ OPTIONAL_ADVISORY_KEYS) -> spec
    source: str = "<in code>"
    eu_range_policy: str = "required"     # EU_RANGE_POLICIES
    #: OPTIONAL_SIGNALS the map has a tag for: signal -> spec
    optional: dict[str, TagSpec] = field(default_factory=dict)

    def all_tags(self) -> list[TagSpec]:
        """Every variable the map names (measurements, optional ones, block, advisory)."""
        return [*self.measurements.values(), *self.optional.values(), *self.block.values(),
                *self.advisory.values()]

    def read_tags(self) -> list[TagSpec]:
        """What the gateway subscribes to: the measurements (optional ones too) and the block's
        read-back tags."""
        return [*self.measurements.values(), *self.optional.values(),
                *(s for k, s in self.block.items() if k not in ACTIVE_WRITE_KEYS)]


def _spec(tag: str, raw: Any, signal: str, file: str, key: str, u_max: float) -> TagSpec:
    if not isinstance(raw, Mapping):
        raise ConfigError(file, key, f"must be a mapping with 'node' (and 'unit'), got {raw!r}")
    allowed_keys = {"node", "signal", "unit", "description", "range", "type", "eu_range"}
    if signal == "mode":
        allowed_keys.add("remote_value")
    if signal in OPTIONAL_SIGNALS:
        allowed_keys.add("if_present")
    unknown = set(raw) - allowed_keys
    if unknown:
        raise ConfigError(file, key, f"unknown keys {sorted(unknown)} (allowed: "
                                     f"{', '.join(sorted(allowed_keys))})")
    node = raw.get("node")
    if not isinstance(node, str) or not node.strip():
        raise ConfigError(file, f"{key}.node", "must be the non-empty string identifier of the "
                                              f"server variable, got {node!r}")
    unit = raw.get("unit", "")
    if not isinstance(unit, str):
        raise ConfigError(file, f"{key}.unit", f"unknown unit {unit!r} (known: "
                                              f"{units.known_units()})")
    try:
        units.unit_conversion(unit, signal, _SIGNAL_QUANTITY[signal], u_max)
    except ValueError as exc:
        raise ConfigError(file, f"{key}.unit", str(exc)) from None
    rng = raw.get("range")
    if rng is not None:
        if not (isinstance(rng, list) and len(rng) == 2):
            raise ConfigError(file, f"{key}.range", f"must be [lo, hi], got {rng!r}")
        lo = finite_float(rng[0], file, f"{key}.range", "a finite number")
        hi = finite_float(rng[1], file, f"{key}.range", "a finite number")
        if not lo < hi:
            raise ConfigError(file, f"{key}.range", f"needs lo < hi, got {rng!r}")
        rng = (lo, hi)
    types = _types(raw.get("type"), signal, file, f"{key}.type")
    eu = raw.get("eu_range")
    if eu is not None:
        if not (isinstance(eu, list) and len(eu) == 2):
            raise ConfigError(file, f"{key}.eu_range", f"must be [low, high] in the tag's unit, "
                                                       f"got {eu!r}")
        lo = finite_float(eu[0], file, f"{key}.eu_range", "a finite number")
        hi = finite_float(eu[1], file, f"{key}.eu_range", "a finite number")
        if not lo < hi:
            raise ConfigError(file, f"{key}.eu_range", f"needs low < high, got {eu!r}")
        eu = (lo, hi)
    remote = raw.get("remote_value", "REMOTE")
    if not isinstance(remote, str) or not remote:
        raise ConfigError(file, f"{key}.remote_value", "must be the non-empty String the DCS "
                                                       f"reports in REMOTE, got {remote!r}")
    if_present = raw.get("if_present", False)
    if not isinstance(if_present, bool):
        raise ConfigError(file, f"{key}.if_present", "must be true (the server may lack the "
                                                     "node: no transmitter) or false, got "
                                                     f"{if_present!r}")
    return TagSpec(tag, node.strip(), signal, unit, rng, u_max, types, eu, remote, if_present)


def _types(raw: Any, signal: str, file: str, key: str) -> tuple[str, ...]:
    """The ``type`` key: one DataType name or a list of them; default :data:`DEFAULT_TYPES`."""
    if raw is None:
        return DEFAULT_TYPES.get(signal, FLOAT_TYPES)
    names_ = [raw] if isinstance(raw, str) else raw
    if (not isinstance(names_, list) or not names_
            or any(n not in DATA_TYPES for n in names_)):
        raise ConfigError(file, key, f"must be one of {list(DATA_TYPES)} or a list of them, "
                                     f"got {raw!r}")
    allowed = allowed_types(signal)
    wrong = [n for n in names_ if n not in allowed]
    if signal in SIGNED_KEYS and any(INT_LIMITS.get(n, (-1, 0))[0] == 0 for n in wrong):
        raise ConfigError(file, key, f"{signal} needs a signed type (-1 = no verdict)")
    if wrong:
        raise ConfigError(file, key, f"{wrong} cannot carry {signal} (allowed: {list(allowed)})")
    return tuple(dict.fromkeys(names_))

def _section(doc: Mapping[str, Any], name: str, file: str) -> Mapping[str, Any]:
    sec = doc.get(name)
    if not isinstance(sec, Mapping):
        raise ConfigError(file, name, "missing (a mapping is required)")
    return sec


def parse_opcua_tag_map(doc: Any, file: str, u_max_kg_s: float) -> OpcUaTagMap:
    """Validate a parsed tag-map document (see :func:`load_opcua_tag_map`)."""
    if not isinstance(doc, Mapping):
        raise ConfigError(file, "(file)", "must be a YAML mapping")
    unknown = set(doc) - {"namespace_uri", "staleness_s", "measurements", "block", "advisory",
                          "eu_range"}
    if unknown:
        raise ConfigError(file, "(top level)", f"unknown keys {sorted(unknown)}")
    ns = doc.get("namespace_uri")
    if not isinstance(ns, str) or not ns:
        raise ConfigError(file, "namespace_uri", f"must be a non-empty string, got {ns!r}")
    stale = finite_float(doc.get("staleness_s"), file, "staleness_s", "a number of seconds > 0")
    if not 0.0 < stale <= 3600.0:
        raise ConfigError(file, "staleness_s", f"must be in (0, 3600] s, got {stale}")
    policy = doc.get("eu_range", "required")
    if policy not in EU_RANGE_POLICIES:
        raise ConfigError(file, "eu_range", f"must be one of {list(EU_RANGE_POLICIES)} (a server "
                                            f"without the EURange property), got {policy!r}")
    meas: dict[str, TagSpec] = {}
    opt_meas: dict[str, TagSpec] = {}
    for tag, raw in _section(doc, "measurements", file).items():
        key = f"measurements.{tag}"
        signal = raw.get("signal") if isinstance(raw, Mapping) else None
        if signal not in MEASURED_SIGNALS and signal not in OPTIONAL_SIGNALS:
            raise ConfigError(file, f"{key}.signal", f"must be one of {list(MEASURED_SIGNALS)} "
                                                    f"(optional: {list(OPTIONAL_SIGNALS)}), "
                                                    f"got {signal!r}")
        into = opt_meas if signal in OPTIONAL_SIGNALS else meas
        if signal in into:
            raise ConfigError(file, f"{key}.signal", f"{signal} is already mapped by tag "
                                                    f"{into[signal].tag}")
        into[str(signal)] = _spec(str(tag), raw, str(signal), file, key, u_max_kg_s)
    missing = [s for s in MEASURED_SIGNALS if s not in meas]
    if missing:
        raise ConfigError(file, "measurements", f"no tag for signal(s) {missing}")
    groups: list[dict[str, TagSpec]] = []
    for name, keys, optional in (("block", BLOCK_KEYS, ()),
                                 ("advisory", ADVISORY_KEYS, OPTIONAL_ADVISORY_KEYS)):
        sec = _section(doc, name, file)
        bad = ([k for k in sec if k not in keys and k not in optional]
               + [k for k in keys if k not in sec])
        if bad:
            allowed = f" (and optionally {list(optional)})" if optional else ""
            raise ConfigError(file, name, f"needs exactly the keys {list(keys)}{allowed} (wrong "
                                          f"or missing: {bad})")
        groups.append({k: _spec(str(sec[k].get("node", k)) if isinstance(sec[k], Mapping) else k,
                                sec[k], k, file, f"{name}.{k}", u_max_kg_s)
                       for k in (*keys, *optional) if k in sec})
    nodes = [s.node for g in (meas, opt_meas, *groups) for s in g.values()]
    dup = sorted({n for n in nodes if nodes.count(n) > 1})
    if dup:
        raise ConfigError(file, "node", f"node ids used twice: {dup}")
    return OpcUaTagMap(ns, stale, meas, groups[0], groups[1], file, str(policy),
                       optional=opt_meas)


def load_opcua_tag_map(path: str | Path | None = None,
                       u_max_kg_s: float | None = None) -> OpcUaTagMap:
    """Read and validate config/dcs_opcua.yaml (or ``path``).

    ``u_max_kg_s`` (for "%" tags) defaults to ``valve.u_max_kg_s`` of config/plant.yaml.
    Raises :class:`ConfigError` (file, key, what is allowed).
    """
    file = Path(path) if path is not None else config_path("dcs_opcua.yaml")
    if u_max_kg_s is None:
        u_max_kg_s = load_model_config().valve.u_max_kg_s
    return parse_opcua_tag_map(read_yaml_file(file), str(file), float(u_max_kg_s))
