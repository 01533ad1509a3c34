"""What a bag stores about a topic: message definitions, type hashes, offered QoS profiles.

Definitions and hashes come from the installed interface packages (``share/<pkg>/msg``), built
as rosbag2's ``LocalMessageDefinitionSource`` builds them; QoS profiles are written in
rosbag2's metadata-version-9 vocabulary. Every function raises :class:`BagError` on bad input.
"""
from __future__ import annotations

import importlib
import json
import os
import re
import struct
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hrsg_bags.errors import BagError
from hrsg_core import names

SCHEMA_ENCODING = "ros2msg"
INFINITE_DURATION_NS = 0x7FFFFFFFFFFFFFFF   # RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns}
_DEFINITION_SEPARATOR = "=" * 80 + "\n"
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})
# rosbag2's regex for field types in .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar").
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

#: The hrsg graph's topics (docs/CONTRACTS.md) and their message types.
HRSG_TOPIC_TYPES: dict[str, str] = {
    names.TOPIC_MEASUREMENT: "hrsg_msgs/msg/PlantMeasurement",
    names.TOPIC_TRUTH: "hrsg_msgs/msg/PlantTruth",
    names.TOPIC_STATE: "hrsg_msgs/msg/StateEstimate",
    names.TOPIC_FAULT: "hrsg_msgs/msg/FaultEstimate",
    names.TOPIC_COMMAND: "hrsg_msgs/msg/ValveCommand",
    names.TOPIC_RECOMMENDATION: "hrsg_msgs/msg/ValveCommand",
    names.TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    names.TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    names.TOPIC_VALVE_HEALTH: "hrsg_msgs/msg/ValveHealth",
}


#: Schema versions of the hrsg messages whose fields changed: per type, the fields each version
#: added (version 1 = the first). A bag stores the definition it was written with, so an older
#: bag decodes without the newer fields; hrsg_ros.convert reads those as their stated default.
SCHEMA_VERSIONS: dict[str, tuple[tuple[str, ...], ...]] = {
    # 2: setpoint_c, the outlet setpoint in force (degC; NaN when the source has none)
    # 3: x2_c, the measured attemperator-outlet temperature (degC; NaN without a transmitter)
    "hrsg_msgs/msg/PlantMeasurement": ((), ("setpoint_c",), ("x2_c",)),
    # 2: the stiction estimate (S, its std, J, confidence; NaN / 0 when none was found)
    "hrsg_msgs/msg/ValveHealth": ((), ("stiction_s_pct", "stiction_s_std_pct", "stiction_j_pct",
                                       "stiction_confidence")),
}


def schema_version(type_name: str, definition: str) -> int:
    """The schema version (:data:`SCHEMA_VERSIONS`) of a stored ``ros2msg`` definition of
    ``type_name``: the newest version whose added fields the definition's top-level message
    declares; 1 for a type without versions."""
    versions = SCHEMA_VERSIONS.get(normalize_type_name(type_name), ((),))
    top = definition.split(_DEFINITION_SEPARATOR, 1)[0]
    declared = {parts[1] for line in top.splitlines()
                if len(parts := line.split("#", 1)[0].split()) >= 2}
    version = 1
    for i, added in enumerate(versions[1:], start=2):
        if all(f in declared for f in added):
            version = i
    return version


def check_topic_type(where: str | Path, topic: str, type_name: str,
                     expected: Mapping[str, str] = HRSG_TOPIC_TYPES) -> None:
    """Raise :class:`BagError` if ``topic`` is an hrsg topic recorded with another type."""
    want = expected.get(topic)
    try:
        got = normalize_type_name(type_name)
    except BagError:
        got = type_name
    if want is not None and got != want:
        raise BagError(f"{where}: topic {topic} is recorded as {type_name}, but {topic} carries "
                       f"{want}; this is not a bag of the hrsg graph's {topic}")


_V8_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_V8_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                   4: "best_available"}
_V8_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
                  4: "best_available"}
_V8_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
                  5: "best_available"}


def _ns_to_sec_nsec(ns: int) -> dict[str, int]:
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


@dataclass(frozen=True)
class OfferedQos:
    """One publisher's offered QoS profile, in rosbag2's version-9 vocabulary.

    The defaults are what Fast DDS reports for a default rclpy publisher (``depth=10``,
    reliable, volatile): history is not carried by DDS discovery, so it reads back as
    ``unknown`` with depth 0, and unset durations are infinite.
    """

    history: str = "unknown"
    depth: int = 0
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def to_yaml_dict(self) -> dict[str, Any]:
        """The mapping rosbag2 (metadata version 9) writes for this profile."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _ns_to_sec_nsec(self.deadline_ns),
            "lifespan": _ns_to_sec_nsec(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _ns_to_sec_nsec(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_yaml_dict(cls, d: Mapping[str, Any]) -> OfferedQos:
        """Parse a profile written by rosbag2 (string policies, v9; or integers, v<=8)."""
        def policy(key: str, table: Mapping[int, str]) -> str:
            value = d[key]
            if isinstance(value, bool):
                raise BagError(f"offered_qos_profiles: {key} must be a name or integer")
            if isinstance(value, int):
                return table.get(value, "unknown")
            return str(value).lower()

        def duration(key: str) -> int:
            t = d[key]
            return int(t["sec"]) * 1_000_000_000 + int(t["nsec"])

        return cls(
            history=policy("history", _V8_HISTORY),
            depth=int(d["depth"]),
            reliability=policy("reliability", _V8_RELIABILITY),
            durability=policy("durability", _V8_DURABILITY),
            deadline_ns=duration("deadline"),
            lifespan_ns=duration("lifespan"),
            liveliness=policy("liveliness", _V8_LIVELINESS),
            liveliness_lease_duration_ns=duration("liveliness_lease_duration"),
            avoid_ros_namespace_conventions=bool(d["avoid_ros_namespace_conventions"]),
        )

    @classmethod
    def from_rclpy(cls, qos: Any) -> OfferedQos:
        """From an ``rclpy.qos.QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``)."""
        return cls(
            history=qos.history.short_key,
            depth=int(qos.depth),
            reliability=qos.reliability.short_key,
            durability=qos.durability.short_key,
            deadline_ns=int(qos.deadline.nanoseconds),
            lifespan_ns=int(qos.lifespan.nanoseconds),
            liveliness=qos.liveliness.short_key,
            liveliness_lease_duration_ns=int(qos.liveliness_lease_duration.nanoseconds),
            avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
        )


def qos_profiles_to_yaml(profiles: Sequence[OfferedQos]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (a YAML sequence, as rosbag2)."""
    if not profiles:
        return "[]"
    return yaml.safe_dump([p.to_yaml_dict() for p in profiles], sort_keys=False,
                          default_flow_style=False).strip()


def qos_profiles_from_yaml(
        text: str | Sequence[Mapping[str, Any]] | None) -> tuple[OfferedQos, ...]:
    """Parse ``offered_qos_profiles`` from a channel (string) or metadata.yaml (list or string)."""
    if text is None or text == "":
        return ()
    items = yaml.safe_load(text) if isinstance(text, str) else text
    if not items:
        return ()
    if not isinstance(items, list):
        raise BagError(f"offered_qos_profiles is not a list: {items!r}")
    return tuple(OfferedQos.from_yaml_dict(item) for item in items)


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return type_name.strip()
    raise BagError(f"not a message type name: {type_name!r} (expected pkg/msg/Type)")


def _share_dirs() -> list[Path]:
    """Where interface packages' share/ directories are: AMENT_PREFIX_PATH, then sys.prefix."""
    dirs: list[Path] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    return dirs


def interface_file(type_name: str, extension: str) -> Path:
    """Path of ``share/<pkg>/<ns>/<Type><extension>`` of an installed interface package."""
    pkg, ns, name = normalize_type_name(type_name).split("/")
    for share in _share_dirs():
        candidate = share / pkg / ns / f"{name}{extension}"
        if candidate.is_file():
            return candidate
    raise BagError(f"no {extension} file for {type_name} under {[str(d) for d in _share_dirs()]} "
                   "(is the interface package installed and AMENT_PREFIX_PATH set? source env.sh)")


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        typ = match.group(1)
        if typ in _PRIMITIVE_TYPES:
            continue
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)          # rosbag2 iterates a std::set: lexicographic order


def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` schema text of a type, as rosbag2's LocalMessageDefinitionSource builds it.

    The root's ``.msg`` text verbatim, then depth-first each not-yet-seen dependency as
    ``"\\n" + 80*"=" + "\\nMSG: pkg/Type\\n" + text``.
    """
    seen: set[str] = set()

    def text_of(name: str) -> str:
        return interface_file(name, ".msg").read_text(encoding="utf-8")

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"recursion too deep resolving the definition of {type_name}")
        package = normalize_type_name(name).split("/")[0]
        text = text_of(name)
        result = text
        for dep in _msg_dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + _DEFINITION_SEPARATOR + f"MSG: {dep}\n" + append(dep, depth - 1)
        return result

    return append(normalize_type_name(type_name), 50)


def type_description_hash(type_name: str) -> str:
    """The type's ``RIHS01_...`` hash from the ``.json`` type description rosidl installed."""
    full = normalize_type_name(type_name)
    path = interface_file(full, ".json")
    data = json.loads(path.read_text(encoding="utf-8"))
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry["hash_string"])
    raise BagError(f"{path}: no type hash for {full}")


def stamp_field(definition: str) -> str | None:
    """Which leading field of a type carries its stamp: ``"header"``, ``"time"`` or None.

    Only the first field counts: then the stamp's ``sec``/``nanosec`` are the first 8 bytes of
    the CDR payload, which :func:`cdr_stamp_ns` reads without decoding the message.
    """
    root = definition.split("\n" + _DEFINITION_SEPARATOR, 1)[0]
    for raw_line in root.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in line:
            continue                       # constant (or not a field line)
        typ = parts[0]
        if typ in ("std_msgs/Header", "Header", "std_msgs/msg/Header"):
            return "header"
        if typ in ("builtin_interfaces/Time", "builtin_interfaces/msg/Time"):
            return "time"
        return None
    return None


def cdr_stamp_ns(data: bytes | memoryview) -> int | None:
    """``sec * 1e9 + nanosec`` of a ``builtin_interfaces/Time`` at the start of a CDR payload."""
    if len(data) < 12:
        return None
    little = bool(data[1] & 0x01)
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    ns = sec * 1_000_000_000 + nanosec
    return ns if ns >= 0 else None


def message_type_name(msg: Any) -> str:
    """``pkg/msg/Type`` of an rclpy message instance or class."""
    cls = msg if isinstance(msg, type) else type(msg)
    module = cls.__module__.split(".")
    if len(module) < 2:
        raise BagError(f"{cls!r} is not a generated ROS message class")
    return f"{module[0]}/{module[1]}/{cls.__name__}"


@dataclass(frozen=True)
class TopicSpec:
    """What a bag stores about one topic."""

    name: str
    type_name: str                    # pkg/msg/Type
    definition: str                   # ros2msg schema text with dependencies
    type_hash: str                    # RIHS01_...
    offered_qos: tuple[OfferedQos, ...] = (OfferedQos(),)

    @classmethod
    def local(cls, name: str, type_name: str,
              offered_qos: Sequence[OfferedQos] | None = None,
              type_hash: str | None = None) -> TopicSpec:
        """A spec whose schema and hash come from the installed interface files."""
        full = normalize_type_name(type_name)
        return cls(name=name, type_name=full, definition=message_definition(full),
                   type_hash=type_hash or type_description_hash(full),
                   offered_qos=tuple(offered_qos) if offered_qos is not None else (OfferedQos(),))


def import_message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type`` (needed by rclpy even for raw subscriptions)."""
    pkg, ns, name = normalize_type_name(type_name).split("/")
    module = importlib.import_module(f"{pkg}.{ns}")
    cls: type = getattr(module, name)
    return cls
