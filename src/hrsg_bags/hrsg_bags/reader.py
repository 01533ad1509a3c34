"""Bag readers: the streaming :func:`messages`, two whole-bag readers and their agreement check.

:func:`messages` yields ``(topic, BagMessage)`` in log-time order, one MCAP chunk at a time
(memory flat in bag length; CRCs checked). :func:`read_bag_mcap` (``mcap`` + ``mcap_ros2``)
and :func:`read_bag_rosbags` (``rosbags``, a typestore from the bag's own schemas) return, per
topic, a list of :class:`BagMessage` with fields as plain dicts/lists/scalars. A bag that is
cut short, corrupt, or has an hrsg topic of another type raises :class:`BagError` with one
line naming the file and the fault (for a cut-short file: the recover command), never a
reader library's traceback.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hrsg_bags.errors import BagError, describe, recover_hint
from hrsg_bags.metadata import read_metadata, storage_file
from hrsg_bags.schemas import check_topic_type

MCAP_MAGIC = b"\x89MCAP0\r\n"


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




def check_mcap_file(bag_dir: str | Path, path: Path) -> None:
    """Raise :class:`BagError` unless ``path`` starts and ends with the MCAP magic (a file cut
    short or left by a killed writer ends without it: the text names the recover command)."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        f.seek(max(0, size - len(MCAP_MAGIC)))
        tail = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic at byte 0)")
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        raise BagError(f"{path}: truncated MCAP ({size} bytes, no footer: the file was cut short "
                       f"or its writer was killed); {recover_hint(bag_dir)}")


@contextmanager
def _reading(bag_dir: str | Path, path: Path) -> Iterator[None]:
    """Turn a reader library's exception on a damaged file into one :class:`BagError` line."""
    try:
        yield
    except BagError:
        raise
    except Exception as exc:   # the libraries raise many kinds on damaged input
        raise BagError(f"{path}: corrupt MCAP ({describe(exc)[:300]}); a damaged chunk and "
                       f"what follows it can be dropped: {recover_hint(bag_dir, force=True)}"
                       ) from exc


def _checked(bag_dir: str | Path) -> Path:
    """metadata.yaml and the MCAP file of a bag, checked before any reader opens them."""
    read_metadata(bag_dir)
    path = storage_file(bag_dir)
    check_mcap_file(bag_dir, path)
    return path


def _start(bag_dir: str | Path, topics: Iterable[str] | None
           ) -> tuple[Path, frozenset[str] | None, dict[str, list[BagMessage]]]:
    """The checked MCAP file, the topics asked for (None: all) and the empty result."""
    return _checked(bag_dir), (frozenset(topics) if topics is not None else None), {}


def _rosbags_typestore(reader: Any, path: Path) -> Any:
    """A ``rosbags`` typestore holding the types of the bag's own schemas only."""

    store = get_typestore(Stores.EMPTY)
    registered: set[str] = set()
    for conn in reader.connections:
        check_topic_type(path, conn.topic, conn.msgtype)
        if conn.msgtype in registered:
            continue
        if not conn.msgdef.data:
            raise BagError(f"{path}: topic {conn.topic} has no message definition")
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        registered.add(conn.msgtype)
    return store


def read_bag_rosbags(bag_dir: str | Path,
                     topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """Read a bag with ``rosbags``; types are registered from the bag's own schemas only."""
    path, wanted, out = _start(bag_dir, topics)
    with _reading(bag_dir, path), Reader(Path(bag_dir)) as reader:
        store = _rosbags_typestore(reader, path)
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn in conns:
            out.setdefault(conn.topic, [])
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            out[conn.topic].append(BagMessage(int(timestamp), None, to_plain(msg)))
    return out


def _time_bound(name: str, value: int | None) -> int | None:
    """A log-time bound in ns (None: open); raises ValueError for anything else."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name}={value!r}: a log time must be an int of ns >= 0 or None")
    return value


def messages(bag_dir: str | Path, topics: Iterable[str] | None = None,
             start: int | None = None, stop: int | None = None
             ) -> Iterator[tuple[str, BagMessage]]:
    """``(topic, message)`` of a bag in log-time order, decoded one chunk at a time.

    ``topics``: the topics to yield (None: all); ``start`` (inclusive) and ``stop``
    (exclusive): log-time bounds in ns (None: open). Every channel's type is checked before
    the first message. Raises :class:`BagError` for a damaged bag, ValueError for a bad bound.
    """
    lo, hi = _time_bound("start", start), _time_bound("stop", stop)
    path = _checked(bag_dir)
    wanted = sorted(frozenset(topics)) if topics is not None else None
    with _reading(bag_dir, path), open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            raise BagError(f"{path}: no summary section; {recover_hint(bag_dir, force=True)}")
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            check_topic_type(path, ch.topic, schema.name if schema else "")
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=wanted, starting_at=lo, ending_before=hi):
            yield channel.topic, BagMessage(int(message.log_time), int(message.publish_time),
                                            to_plain(decoded))


def read_bag_mcap(bag_dir: str | Path,
                  topics: Iterable[str] | None = None) -> dict[str, list[BagMessage]]:
    """The whole bag (or ``topics`` of it) in memory, per topic, read by :func:`messages`;
    every asked-for topic the bag has is a key, also one without messages."""
    wanted = frozenset(topics) if topics is not None else None
    out: dict[str, list[BagMessage]] = {
        topic: [] for topic in bag_topic_types(bag_dir) if wanted is None or topic in wanted}
    for topic, msg in messages(bag_dir, topics=wanted):
        out.setdefault(topic, []).append(msg)
    return out


def mcap_channels(bag_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Per topic: schema name, schema encoding, message encoding and channel metadata."""
    path = _checked(bag_dir)
    with _reading(bag_dir, path), open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise BagError(f"{path}: no summary section; {recover_hint(bag_dir, force=True)}")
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



def bag_topic_types(bag_dir: str | Path) -> dict[str, str]:
    """topic -> ``pkg/msg/Type`` of every channel of a bag's MCAP (checked as the readers
    check it; an hrsg topic with another type raises :class:`BagError`)."""
    path = _checked(bag_dir)
    out: dict[str, str] = {}
    with _reading(bag_dir, path), open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        if summary is None:
            raise BagError(f"{path}: no summary section; {recover_hint(bag_dir, force=True)}")
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            check_topic_type(path, ch.topic, schema.name if schema else "")
            out[ch.topic] = schema.name if schema else ""
    return out


def bag_time_range(bag_dir: str | Path) -> tuple[int, int]:
    """``(first, last)`` message log time of a bag's MCAP, ns (its summary's statistics); raises
    :class:`BagError` for a bag without statistics or without messages."""
    path = _checked(bag_dir)
    with _reading(bag_dir, path), open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    stats = None if summary is None else summary.statistics
    if stats is None or stats.message_count == 0:
        raise BagError(f"{path}: no messages (or no statistics record) to play")
    return int(stats.message_start_time), int(stats.message_end_time)


def iter_raw_messages(bag_dir: str | Path) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log_time_ns, CDR bytes)`` of every message of a bag, in log-time order (CRCs
    checked); a damaged file raises :class:`BagError`."""
    path = _checked(bag_dir)
    with _reading(bag_dir, path), open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            yield channel.topic, int(message.log_time), bytes(message.data)
