"""Bags written from rclpy messages without a ROS graph (tests, bag generation scripts).

The ROS side of :mod:`hrsg_bags.writer`: the messages are serialized with
``rclpy.serialization``; the bag is the same as the recorder's (schemas, hashes, metadata).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message

from hrsg_bags.errors import BagError
from hrsg_bags.schemas import HRSG_TOPIC_TYPES, OfferedQos, TopicSpec, message_type_name
from hrsg_bags.writer import DEFAULT_CHUNK_SIZE_BYTES, BagSummary, BagWriter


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

