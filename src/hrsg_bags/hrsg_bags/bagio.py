"""rosbag2 bags of the hrsg graph: one writer, two independent readers, crash recovery.

Format written (the one ROS 2 Jazzy's ``ros2 bag record -s mcap`` writes)
------------------------------------------------------------------------
A bag is a directory ``DIR/`` holding ``metadata.yaml`` and one MCAP file ``DIR/<name>_0.mcap``.

* ``metadata.yaml``: ``rosbag2_bagfile_information`` with ``version: 9``,
  ``storage_identifier: mcap``, ``ros_distro: jazzy``, per topic ``topic_metadata`` {``name``,
  ``type``, ``serialization_format: cdr``, ``offered_qos_profiles`` (version 9: a YAML *list*
  of profiles with policy names as strings, durations as ``{sec, nsec}``),
  ``type_description_hash`` (``RIHS01_...``)} and ``message_count``; ``files``,
  ``relative_file_paths``, ``starting_time``, ``duration``, ``custom_data``.
* MCAP: profile ``ros2``; one Schema per type, encoding ``ros2msg``, data = the ``.msg`` text
  of the type followed by every dependency (``std_msgs/Header``, ``builtin_interfaces/Time``,
  ``diagnostic_msgs/KeyValue``...), each after an 80 ``=`` line and ``MSG: pkg/Type``, built
  exactly as rosbag2's ``LocalMessageDefinitionSource`` does (verbatim ``.msg`` files from the
  installed interface packages). One Channel per topic, ``message_encoding: cdr``, metadata
  ``offered_qos_profiles`` (the same profiles as a YAML string) and ``topic_type_hash``.
  A ``rosbag2`` Metadata record holds ``serialized_metadata`` (the metadata.yaml content), as
  Jazzy's MCAP plugin writes on close.

Which time is which
-------------------
* MCAP ``log_time`` (the one time ``rosbags`` and rosbag2 readers order by, and what
  ``metadata.yaml`` start/duration are computed from) = **receive time**: the DDS reception
  timestamp of the recorder (system clock, ns since the Unix epoch), or for :func:`write_bag`
  the time the caller gives (by default the message's stamp).
* MCAP ``publish_time`` = **the message's own stamp**: ``header.stamp`` for types whose first
  field is a ``std_msgs/Header`` (all hrsg_msgs, DiagnosticArray), ``clock`` for
  ``rosgraph_msgs/Clock``; for other types the receive time. (Jazzy's recorder stores the DDS
  source timestamp there; we store the stamp, which under ``use_sim_time`` is sample time.)
* MCAP ``sequence`` = the publisher's DDS sequence number (low 32 bits), 0 if unknown.

Chunking and recovery
---------------------
Messages go into CRC-checked MCAP chunks of at most ``chunk_size_bytes``; the recorder also
closes a chunk every ``chunk_period_s``. Every closed chunk (with its message index) is
handed to the OS at once, so a SIGKILLed recorder leaves a file whose complete chunks are all
readable. :func:`recover` (``python -m hrsg_bags.bagio recover DIR``) scans such a file,
keeps every record up to the last complete, CRC-valid chunk, rewrites the MCAP with a summary
and writes ``metadata.yaml``; the truncated original is kept as ``<name>.mcap.truncated``.

Readers
-------
:func:`read_bag_rosbags` uses ``rosbags`` with a typestore built from the bag's own schemas;
:func:`read_bag_mcap` uses ``mcap`` with ``mcap_ros2``'s decoder. Both return, per topic, a
list of :class:`BagMessage` (log time, publish time where the reader exposes it, fields as
plain Python dicts/lists/scalars) so that tests can compare them with each other and with
what was published (:func:`ros_message_to_dict`).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import struct
import sys
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import version as _pkg_version
from pathlib import Path
from typing import Any

import yaml
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter

BAG_VERSION = 9                    # rosbag2 metadata version written by Jazzy
ROS_DISTRO = "jazzy"
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
SCHEMA_ENCODING = "ros2msg"
METADATA_FILE = "metadata.yaml"
TRUNCATED_SUFFIX = ".truncated"
DEFAULT_CHUNK_SIZE_BYTES = 32 * 1024
INFINITE_DURATION_NS = 0x7FFFFFFFFFFFFFFF   # RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns}
_DEFINITION_SEPARATOR = "=" * 80 + "\n"
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})
# rosbag2's regex for field types in .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar").
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

# The graph's topics (docs/CONTRACTS.md) and their types.
HRSG_TOPIC_TYPES: dict[str, str] = {
    "/hrsg/measurement": "hrsg_msgs/msg/PlantMeasurement",
    "/hrsg/truth": "hrsg_msgs/msg/PlantTruth",
    "/hrsg/state_estimate": "hrsg_msgs/msg/StateEstimate",
    "/hrsg/fault_estimate": "hrsg_msgs/msg/FaultEstimate",
    "/hrsg/valve_command": "hrsg_msgs/msg/ValveCommand",
    "/hrsg/valve_recommendation": "hrsg_msgs/msg/ValveCommand",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


class BagError(RuntimeError):
    """A bag cannot be written, read or recovered; the message says which file and why."""


# --------------------------------------------------------------------------------------------
# QoS profiles as rosbag2 stores them
# --------------------------------------------------------------------------------------------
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


def qos_profiles_from_yaml(text: str | Sequence[Mapping[str, Any]] | None) -> tuple[OfferedQos, ...]:
    """Parse ``offered_qos_profiles`` from a channel (string) or metadata.yaml (list or string)."""
    if text is None or text == "":
        return ()
    items = yaml.safe_load(text) if isinstance(text, str) else text
    if not items:
        return ()
    if not isinstance(items, list):
        raise BagError(f"offered_qos_profiles is not a list: {items!r}")
    return tuple(OfferedQos.from_yaml_dict(item) for item in items)


# --------------------------------------------------------------------------------------------
# Interface definitions and hashes from the installed interface packages
# --------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------
@dataclass
class _TopicState:
    spec: TopicSpec
    channel_id: int
    stamp: str | None
    count: int = 0


@dataclass(frozen=True)
class BagSummary:
    """What a closed bag holds."""

    bag_dir: Path
    mcap_path: Path
    message_count: int
    topic_counts: dict[str, int]
    starting_time_ns: int
    duration_ns: int


def _metadata_dict(mcap_name: str, topics: Iterable[tuple[TopicSpec, int]], message_count: int,
                   start_ns: int, duration_ns: int,
                   custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9, as Jazzy writes it)."""
    return {
        "version": BAG_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": int(message_count),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": spec.name,
                    "type": spec.type_name,
                    "serialization_format": SERIALIZATION_FORMAT,
                    "offered_qos_profiles": [q.to_yaml_dict() for q in spec.offered_qos],
                    "type_description_hash": spec.type_hash,
                },
                "message_count": int(count),
            }
            for spec, count in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [mcap_name],
        "files": [{
            "path": mcap_name,
            "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
            "duration": {"nanoseconds": int(duration_ns)},
            "message_count": int(message_count),
        }],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


class BagWriter:
    """Writes a rosbag2 directory (metadata v9 + MCAP). The one code path for every bag we write.

    Thread-safe. Use as a context manager or call :meth:`close`. ``compression`` is ``"none"``
    or ``"lz4"`` (per chunk; both readers support it).
    """

    def __init__(self, bag_dir: str | Path, *, chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 compression: str = "none", custom_data: Mapping[str, str] | None = None,
                 mcap_name: str | None = None, _allow_existing_dir: bool = False) -> None:
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and not _allow_existing_dir:
            raise BagError(f"{self.bag_dir} exists already; a bag is never overwritten")
        if chunk_size_bytes < 256:
            raise BagError(f"chunk_size_bytes={chunk_size_bytes} is below 256 bytes")
        comp = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4}.get(compression)
        if comp is None:
            raise BagError(f"compression {compression!r} not supported (none, lz4)")
        self.bag_dir.mkdir(parents=True, exist_ok=_allow_existing_dir)
        self.mcap_path = self.bag_dir / (mcap_name or f"{self.bag_dir.name}_0.mcap")
        self._file = open(self.mcap_path, "xb")
        self._writer = _McapWriter(self._file, chunk_size=chunk_size_bytes, compression=comp,
                                   enable_crcs=True)
        self._writer.start(profile="ros2", library=f"hrsg_bags.bagio (mcap {_pkg_version('mcap')})")
        self._file.flush()
        self._lock = threading.Lock()
        self._topics: dict[str, _TopicState] = {}
        self._schema_ids: dict[str, int] = {}
        self._custom_data = dict(custom_data or {})
        self._start_ns: int | None = None
        self._end_ns = 0
        self._count = 0
        self._closed = False

    # -- topics -----------------------------------------------------------------------------
    def has_topic(self, name: str) -> bool:
        with self._lock:
            return name in self._topics

    def add_topic(self, spec: TopicSpec) -> None:
        """Register a topic (schema once per type, one channel per topic). Idempotent per name."""
        with self._lock:
            self._check_open()
            if spec.name in self._topics:
                if self._topics[spec.name].spec.type_name != spec.type_name:
                    raise BagError(f"topic {spec.name} already recorded as "
                                   f"{self._topics[spec.name].spec.type_name}, not {spec.type_name}")
                return
            schema_id = self._schema_ids.get(spec.type_name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=spec.type_name, encoding=SCHEMA_ENCODING,
                    data=spec.definition.encode("utf-8"))
                self._schema_ids[spec.type_name] = schema_id
            channel_id = self._writer.register_channel(
                topic=spec.name, message_encoding=SERIALIZATION_FORMAT, schema_id=schema_id,
                metadata={"offered_qos_profiles": qos_profiles_to_yaml(spec.offered_qos),
                          "topic_type_hash": spec.type_hash})
            self._topics[spec.name] = _TopicState(spec, channel_id, stamp_field(spec.definition))

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of metadata.yaml (strings only, as rosbag2)."""
        with self._lock:
            self._custom_data[str(key)] = str(value)

    # -- messages ---------------------------------------------------------------------------
    def write(self, topic: str, data: bytes | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one CDR-serialized message.

        ``publish_time_ns=None``: the message's stamp (header.stamp or Clock.clock) if the type
        has one, else ``log_time_ns``.
        """
        with self._lock:
            self._check_open()
            state = self._topics.get(topic)
            if state is None:
                raise BagError(f"topic {topic} was not added to {self.bag_dir}")
            log_time_ns = int(log_time_ns)
            if log_time_ns < 0:
                raise BagError(f"{topic}: negative log time {log_time_ns}")
            if publish_time_ns is None:
                publish_time_ns = cdr_stamp_ns(data) if state.stamp else None
                if publish_time_ns is None:
                    publish_time_ns = log_time_ns
            self._writer.add_message(channel_id=state.channel_id, log_time=log_time_ns,
                                     data=bytes(data), publish_time=int(publish_time_ns),
                                     sequence=int(sequence) & 0xFFFFFFFF)
            # A chunk closed by add_message is in the file object's buffer: hand it to the OS
            # now, so that a killed process leaves every complete chunk on disk.
            self._file.flush()
            state.count += 1
            self._count += 1
            self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)

    def flush_chunk(self) -> None:
        """Close the chunk in progress (if it holds messages) and push it to the OS."""
        with self._lock:
            if not self._closed:
                self._writer.flush()

    # -- state ------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        with self._lock:
            return self._count

    def topic_counts(self) -> dict[str, int]:
        with self._lock:
            return {name: st.count for name, st in self._topics.items()}

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.bag_dir} is closed")

    def metadata(self) -> dict[str, Any]:
        """The metadata (inner mapping) this bag would get if closed now."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        return _metadata_dict(self.mcap_path.name,
                              [(st.spec, st.count) for st in self._topics.values()],
                              self._count, start, duration, self._custom_data)

    def close(self) -> BagSummary:
        """Finish the MCAP (summary, indexes, rosbag2 metadata record) and write metadata.yaml."""
        with self._lock:
            if self._closed:
                raise BagError(f"bag {self.bag_dir} is closed already")
            meta = self.metadata()
            self._writer.flush()
            self._writer.add_metadata("rosbag2", {
                "serialized_metadata": yaml.safe_dump(meta, sort_keys=False)})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._closed = True
            tmp = self.bag_dir / (METADATA_FILE + ".tmp")
            tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False),
                           encoding="utf-8")
            tmp.replace(self.bag_dir / METADATA_FILE)
            return BagSummary(self.bag_dir, self.mcap_path, self._count,
                              {name: st.count for name, st in self._topics.items()},
                              meta["starting_time"]["nanoseconds_since_epoch"],
                              meta["duration"]["nanoseconds"])

    def abort(self) -> None:
        """Close the file without summary or metadata.yaml (the bag then needs :func:`recover`)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._file.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _stamp_of_message(msg: Any) -> int | None:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None) if header is not None else getattr(msg, "clock", None)
    if stamp is None:
        return None
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def write_bag(bag_dir: str | Path, topics: Mapping[str, Sequence[Any]], *,
              qos: Mapping[str, Sequence[OfferedQos]] | None = None,
              chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES, compression: str = "none",
              custom_data: Mapping[str, str] | None = None) -> BagSummary:
    """Write rclpy messages straight to a bag, without a ROS graph (bag generation scripts).

    ``topics`` maps a topic name to a sequence of messages, each either a message (log time =
    its header stamp / Clock value, which must exist) or a ``(log_time_ns, message)`` pair.
    Every topic's type comes from its first message; an empty sequence needs the topic in
    :data:`HRSG_TOPIC_TYPES`. ``qos``: offered profiles per topic (default: one
    :class:`OfferedQos`, what a default rclpy publisher offers). Messages are written in
    log-time order across topics (stable). Same schemas, hashes and metadata as the recorder.
    """
    from rclpy.serialization import serialize_message

    entries: list[tuple[int, int, str, bytes]] = []
    specs: list[TopicSpec] = []
    order = 0
    for topic, messages in topics.items():
        type_name: str | None = None
        for item in messages:
            if isinstance(item, tuple):
                log_ns, msg = int(item[0]), item[1]
            else:
                msg = item
                stamp = _stamp_of_message(msg)
                if stamp is None:
                    raise BagError(f"{topic}: {message_type_name(msg)} has no stamp; "
                                   "give (log_time_ns, message) pairs")
                log_ns = stamp
            name = message_type_name(msg)
            if type_name is None:
                type_name = name
            elif name != type_name:
                raise BagError(f"{topic}: mixed types {type_name} and {name}")
            entries.append((log_ns, order, topic, serialize_message(msg)))
            order += 1
        if type_name is None:
            if topic not in HRSG_TOPIC_TYPES:
                raise BagError(f"{topic}: no messages and not a known hrsg topic, type unknown")
            type_name = HRSG_TOPIC_TYPES[topic]
        offered = (qos or {}).get(topic)
        specs.append(TopicSpec.local(topic, type_name, offered))
    entries.sort(key=lambda e: (e[0], e[1]))
    writer = BagWriter(bag_dir, chunk_size_bytes=chunk_size_bytes, compression=compression,
                       custom_data=custom_data)
    try:
        for spec in specs:
            writer.add_topic(spec)
        for log_ns, _, topic, data in entries:
            writer.write(topic, data, log_ns)
    except BaseException:
        writer.abort()
        raise
    return writer.close()


# --------------------------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagMessage:
    """One message as a reader gives it back."""

    log_time_ns: int
    publish_time_ns: int | None      # None where the reader does not expose it (rosbags)
    fields: dict[str, Any]


def to_plain(value: Any) -> Any:
    """A decoded message (rclpy, rosbags or mcap_ros2 flavour) as plain dicts, lists, scalars."""
    if hasattr(value, "get_fields_and_field_types"):
        return ros_message_to_dict(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # rosbags message classes: constants and __msgtype__ are ClassVar-annotated fields.
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not str(f.type).startswith(("ClassVar", "typing.ClassVar"))}
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if hasattr(value, "tolist"):                    # numpy arrays and scalars
        return to_plain(value.tolist())
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [to_plain(v) for v in value]
    slots = getattr(type(value), "__slots__", None)
    if slots:                                       # mcap_ros2 dynamic message classes
        return {name: to_plain(getattr(value, name)) for name in slots}
    raise TypeError(f"cannot convert {type(value).__name__} to plain data")


def ros_message_to_dict(msg: Any) -> dict[str, Any]:
    """An rclpy message as a plain dict, field list from ``get_fields_and_field_types()``.

    ``byte`` fields (bytes of length 1 in rclpy) become ints, as the bag readers give them.
    """
    out: dict[str, Any] = {}
    for name, typ in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if typ in ("byte", "octet") and isinstance(value, (bytes, bytearray)):
            out[name] = value[0] if len(value) == 1 else list(value)
        else:
            out[name] = to_plain(value)
    return out


def _single_mcap(bag_dir: Path) -> Path:
    meta_path = bag_dir / METADATA_FILE
    if meta_path.is_file():
        meta = read_metadata(bag_dir)
        files = meta.get("relative_file_paths") or []
        if len(files) != 1:
            raise BagError(f"{meta_path}: expected one storage file, got {files}")
        return bag_dir / files[0]
    found = sorted(bag_dir.glob("*.mcap"))
    if len(found) != 1:
        raise BagError(f"{bag_dir}: expected one .mcap file, found {[p.name for p in found]}")
    return found[0]


def read_metadata(bag_dir: str | Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BagError(f"{path} not found (a bag whose writer was killed: run "
                       f"`python -m hrsg_bags.bagio recover {bag_dir}`)") from None
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise BagError(f"{path}: no rosbag2_bagfile_information")
    return data["rosbag2_bagfile_information"]


def read_bag_rosbags(bag_dir: str | Path,
                     topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """Read a bag with ``rosbags``; types are registered from the bag's own schemas only."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    wanted = set(topics) if topics is not None else None
    out: dict[str, list[BagMessage]] = {}
    with Reader(Path(bag_dir)) as reader:
        store = get_typestore(Stores.EMPTY)
        registered: set[str] = set()
        for conn in reader.connections:
            if conn.msgtype in registered:
                continue
            if not conn.msgdef.data:
                raise BagError(f"{bag_dir}: topic {conn.topic} has no message definition")
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            registered.add(conn.msgtype)
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn in conns:
            out.setdefault(conn.topic, [])
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            out[conn.topic].append(BagMessage(int(timestamp), None, to_plain(msg)))
    return out


def read_bag_mcap(bag_dir: str | Path,
                  topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """Read a bag's MCAP with ``mcap`` + ``mcap_ros2.decoder`` (CRCs checked)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = _single_mcap(Path(bag_dir))
    wanted = list(topics) if topics is not None else None
    out: dict[str, list[BagMessage]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is not None:
            for ch in summary.channels.values():
                if wanted is None or ch.topic in wanted:
                    out.setdefault(ch.topic, [])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=wanted):
            out.setdefault(channel.topic, []).append(
                BagMessage(int(message.log_time), int(message.publish_time), to_plain(decoded)))
    return out


def mcap_channels(bag_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Per topic: schema name, schema encoding, message encoding and channel metadata."""
    from mcap.reader import make_reader

    path = _single_mcap(Path(bag_dir))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise BagError(f"{path}: no summary section")
    out: dict[str, dict[str, Any]] = {}
    for ch in summary.channels.values():
        schema = summary.schemas.get(ch.schema_id)
        out[ch.topic] = {
            "schema_name": schema.name if schema else "",
            "schema_encoding": schema.encoding if schema else "",
            "schema_data": schema.data.decode("utf-8") if schema else "",
            "message_encoding": ch.message_encoding,
            "metadata": dict(ch.metadata),
        }
    return out


# --------------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------------
@dataclass
class RecoveryReport:
    """What :func:`recover` found and did."""

    bag_dir: Path
    mcap_path: Path
    already_complete: bool = False
    original_kept_as: Path | None = None
    complete_chunks: int = 0
    messages_recovered: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)
    file_size_bytes: int = 0
    readable_bytes: int = 0          # offset up to which records were intact
    stop_reason: str = ""

    def text(self) -> str:
        if self.already_complete:
            return f"{self.bag_dir}: bag is complete (summary and metadata.yaml present); nothing to do"
        lines = [f"{self.bag_dir}: recovered {self.messages_recovered} messages from "
                 f"{self.complete_chunks} complete chunks "
                 f"({self.readable_bytes} of {self.file_size_bytes} bytes intact; "
                 f"stopped at: {self.stop_reason})"]
        lines += [f"  {topic}: {count}" for topic, count in sorted(self.topic_counts.items())]
        if self.original_kept_as is not None:
            lines.append(f"  original kept as {self.original_kept_as.name}")
        return "\n".join(lines)


@dataclass
class _Scan:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    chunks: int = 0
    complete: bool = False
    readable_bytes: int = 0
    stop_reason: str = ""


class _CountingFile:
    """Read-only file wrapper that remembers how far the reader got."""

    def __init__(self, f: Any) -> None:
        self._f = f

    def read(self, n: int = -1) -> bytes:
        return self._f.read(n)

    def tell(self) -> int:
        return self._f.tell()

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def readable(self) -> bool:
        return True


def _scan_mcap(path: Path) -> _Scan:
    scan = _Scan()
    with open(path, "rb") as raw:
        f = _CountingFile(raw)
        try:
            reader = StreamReader(f, emit_chunks=True, validate_crcs=False)  # type: ignore[arg-type]
            for record in reader.records:
                if isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)   # CRC-checked, all or nothing
                    for rec in inner:
                        _collect(scan, rec)
                    scan.chunks += 1
                elif isinstance(record, (DataEnd, Footer)):
                    scan.complete = isinstance(record, Footer) or scan.complete
                    if isinstance(record, DataEnd):
                        scan.readable_bytes = f.tell()
                        scan.stop_reason = "data end"
                        # summary section follows; data is complete
                        scan.complete = True
                        break
                    continue
                else:
                    _collect(scan, record)
                scan.readable_bytes = f.tell()
            else:
                scan.stop_reason = "end of records"
        except Exception as exc:   # truncated or corrupt tail: keep what was intact before it
            scan.stop_reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return scan


def _collect(scan: _Scan, rec: Any) -> None:
    if isinstance(rec, Schema):
        scan.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        scan.channels[rec.id] = rec
    elif isinstance(rec, Message):
        scan.messages.append(rec)


def _summary_ok(path: Path) -> bool:
    """True if the MCAP ends with a valid footer and summary both readers can use."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return summary is not None
    except Exception:
        return False


def recover(bag_dir: str | Path, *, keep_original: bool = True, force: bool = False) -> RecoveryReport:
    """Make a bag whose writer died readable again, up to its last complete chunk.

    Scans the MCAP record by record; chunks must be whole and CRC-valid (a chunk is all or
    nothing), records after the first damaged one are dropped. Rewrites the MCAP with the same
    schemas, channels (QoS, type hash), log/publish times and sequence numbers, a summary and
    a new metadata.yaml (``custom_data.hrsg_recovered``). A complete bag is left alone unless
    ``force``. Raises :class:`BagError` if no MCAP file is there or its header is unreadable.
    """
    bag = Path(bag_dir)
    if not bag.is_dir():
        raise BagError(f"{bag} is not a directory")
    found = sorted(p for p in bag.glob("*.mcap"))
    if len(found) != 1:
        raise BagError(f"{bag}: expected one .mcap file, found {[p.name for p in found]}")
    path = found[0]
    report = RecoveryReport(bag_dir=bag, mcap_path=path, file_size_bytes=path.stat().st_size)
    if not force and (bag / METADATA_FILE).is_file() and _summary_ok(path):
        report.already_complete = True
        return report
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise BagError(f"{path}: not an MCAP file (bad magic); nothing can be recovered")
    scan = _scan_mcap(path)
    report.complete_chunks = scan.chunks
    report.readable_bytes = scan.readable_bytes
    report.stop_reason = scan.stop_reason

    kept = path.with_name(path.name + TRUNCATED_SUFFIX)
    if kept.exists():
        kept = path.with_name(path.name + f"{TRUNCATED_SUFFIX}.{os.getpid()}")
    path.replace(kept)
    meta = bag / METADATA_FILE
    if meta.exists():
        meta.replace(bag / (METADATA_FILE + TRUNCATED_SUFFIX))
    writer = BagWriter(bag, mcap_name=path.name, _allow_existing_dir=True,
                       custom_data={"hrsg_recovered": "true",
                                    "hrsg_recovery": f"{scan.chunks} complete chunks; "
                                                     f"stopped at: {scan.stop_reason}"})
    topic_of: dict[int, str] = {}
    for cid, ch in sorted(scan.channels.items()):
        schema = scan.schemas.get(ch.schema_id)
        if schema is None:
            continue
        spec = TopicSpec(name=ch.topic, type_name=schema.name,
                         definition=schema.data.decode("utf-8"),
                         type_hash=ch.metadata.get("topic_type_hash", ""),
                         offered_qos=qos_profiles_from_yaml(ch.metadata.get("offered_qos_profiles")))
        writer.add_topic(spec)
        topic_of[cid] = ch.topic
    for msg in scan.messages:
        topic = topic_of.get(msg.channel_id)
        if topic is None:
            continue
        writer.write(topic, msg.data, msg.log_time, publish_time_ns=msg.publish_time,
                     sequence=msg.sequence)
    summary = writer.close()
    report.messages_recovered = summary.message_count
    report.topic_counts = summary.topic_counts
    if keep_original:
        report.original_kept_as = kept
    else:
        kept.unlink()
    return report


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------
def _nan_equal(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_nan_equal(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_nan_equal(x, y) for x, y in zip(a, b))
    return a == b


def readers_agree(bag_dir: str | Path) -> tuple[bool, str]:
    """Read a bag with both readers and compare log times and every field."""
    a = read_bag_rosbags(bag_dir)
    b = read_bag_mcap(bag_dir)
    if a.keys() != b.keys():
        return False, f"topics differ: rosbags {sorted(a)} vs mcap {sorted(b)}"
    for topic in a:
        if len(a[topic]) != len(b[topic]):
            return False, f"{topic}: {len(a[topic])} vs {len(b[topic])} messages"
        for i, (x, y) in enumerate(zip(a[topic], b[topic])):
            if x.log_time_ns != y.log_time_ns or not _nan_equal(x.fields, y.fields):
                return False, f"{topic}[{i}] differs: {x} vs {y}"
    return True, f"{sum(len(v) for v in a.values())} messages identical in both readers"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hrsg_bags.bagio {recover,info} DIR``."""
    parser = argparse.ArgumentParser(prog="python -m hrsg_bags.bagio",
                                     description="hrsg rosbag2 (MCAP) bag tools")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_rec = sub.add_parser("recover", help="rebuild summary and metadata.yaml of a bag whose "
                                           "recorder was killed, up to the last complete chunk")
    p_rec.add_argument("bag_dir")
    p_rec.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    p_rec.add_argument("--discard-original", action="store_true",
                       help="delete the truncated original instead of keeping *.mcap.truncated")
    p_info = sub.add_parser("info", help="topics, counts, and whether both readers agree")
    p_info.add_argument("bag_dir")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "recover":
            report = recover(args.bag_dir, keep_original=not args.discard_original,
                             force=args.force)
            print(report.text())
            return 0
        meta = read_metadata(args.bag_dir)
        print(f"{args.bag_dir}: rosbag2 v{meta['version']} {meta['storage_identifier']}, "
              f"{meta['message_count']} messages, duration {meta['duration']['nanoseconds'] / 1e9:.3f} s")
        for t in meta["topics_with_message_count"]:
            tm = t["topic_metadata"]
            print(f"  {tm['name']}: {tm['type']} x{t['message_count']} "
                  f"({len(tm['offered_qos_profiles'])} offered QoS profiles)")
        ok, text = readers_agree(args.bag_dir)
        print(("readers agree: " if ok else "READERS DISAGREE: ") + text)
        return 0 if ok else 1
    except BagError as exc:
        print(f"bagio: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
