"""The crash-safe writer of every bag we write: rosbag2 metadata v9 + one chunked MCAP file.

Each closed chunk (with its message index) is handed to the OS at once, so a killed writer
leaves a file whose complete chunks are readable (:mod:`hrsg_bags.recover`). Times are ns:
``log_time`` = receive time, ``publish_time`` = the message's own stamp (header.stamp or
Clock.clock) unless given, ``sequence`` = publisher sequence number (low 32 bits).
Raises :class:`BagError` on bad input or use after close.
"""
from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import version as _pkg_version
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter

from hrsg_bags.errors import BagError
from hrsg_bags.metadata import SERIALIZATION_FORMAT, metadata_dict, write_metadata
from hrsg_bags.schemas import (
    SCHEMA_ENCODING,
    TopicSpec,
    cdr_stamp_ns,
    qos_profiles_to_yaml,
    stamp_field,
)

DEFAULT_CHUNK_SIZE_BYTES = 32 * 1024
#: The MCAP header's ``library`` field: this package and the ``mcap`` version.
WRITER_LIBRARY = f"hrsg_bags (mcap {_pkg_version('mcap')})"


@dataclass
class _TopicState:
    spec: TopicSpec
    channel_id: int
    stamp: str | None
    count: int = 0
    last_publish_ns: int | None = None


@dataclass(frozen=True)
class BagSummary:
    """What a closed bag holds (times in ns)."""

    bag_dir: Path
    mcap_path: Path
    message_count: int
    topic_counts: dict[str, int]
    starting_time_ns: int
    duration_ns: int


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
        self._writer.start(profile="ros2", library=WRITER_LIBRARY)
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
                known = self._topics[spec.name].spec.type_name
                if known != spec.type_name:
                    raise BagError(f"topic {spec.name} already recorded as {known}, "
                                   f"not {spec.type_name}")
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

    def update_custom_data(self, entries: Mapping[str, str]) -> None:
        """``custom_data`` entries of metadata.yaml (strings only, as rosbag2)."""
        with self._lock:
            self._custom_data.update({str(k): str(v) for k, v in entries.items()})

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
            state.last_publish_ns = int(publish_time_ns)
            self._count += 1
            self._start_ns = (log_time_ns if self._start_ns is None
                              else min(self._start_ns, log_time_ns))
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

    def last_publish_time_ns(self, topic: str) -> int | None:
        """Publish time (ns) of the last message written on ``topic``; None if none was."""
        with self._lock:
            state = self._topics.get(topic)
            return state.last_publish_ns if state is not None else None

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.bag_dir} is closed")

    def metadata(self) -> dict[str, Any]:
        """The metadata (inner mapping) this bag would get if closed now."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        return metadata_dict(self.mcap_path.name,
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
            write_metadata(self.bag_dir, meta)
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
