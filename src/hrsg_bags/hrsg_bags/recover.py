"""Crash recovery: make a bag whose writer died (or whose file was cut short) readable again,
up to its last complete, CRC-valid chunk (``python -m hrsg_bags recover DIR``).

The rebuilt MCAP keeps schemas, channels (QoS, type hash), log/publish times and sequence
numbers; the new metadata.yaml keeps the previous ``custom_data`` (if readable) and marks the
bag recovered and interrupted (:mod:`hrsg_bags.provenance`). The damaged original is kept as
``<name>.mcap.truncated`` unless discarded.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from hrsg_bags import provenance
from hrsg_bags.errors import BagError, describe
from hrsg_bags.metadata import METADATA_FILE, TRUNCATED_SUFFIX, only_mcap, read_metadata
from hrsg_bags.reader import MCAP_MAGIC
from hrsg_bags.schemas import TopicSpec, qos_profiles_from_yaml
from hrsg_bags.writer import BagWriter
from hrsg_core.names import TOPIC_MEASUREMENT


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
            return (f"{self.bag_dir}: bag is complete (summary and metadata.yaml present); "
                    "nothing to do")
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
            scan.stop_reason = describe(exc)
    return scan


def _collect(scan: _Scan, rec: Any) -> None:
    if isinstance(rec, Schema):
        scan.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        scan.channels[rec.id] = rec
    elif isinstance(rec, Message):
        scan.messages.append(rec)


def _previous_custom_data(bag: Path) -> dict[str, str] | None:
    """``custom_data`` of the bag's metadata.yaml; None if there is no readable one."""
    if not (bag / METADATA_FILE).is_file():
        return None
    try:
        custom = read_metadata(bag).get("custom_data")
    except BagError:
        return None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _summary_ok(path: Path) -> bool:
    """True if the MCAP ends with a valid footer and summary both readers can use."""

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return summary is not None
    except Exception:
        return False


def recover(bag_dir: str | Path, *, keep_original: bool = True,
            force: bool = False) -> RecoveryReport:
    """Make a bag whose writer died readable again, up to its last complete chunk.

    Scans the MCAP record by record; chunks must be whole and CRC-valid (a chunk is all or
    nothing), records after the first damaged one are dropped. Rewrites the MCAP with the same
    schemas, channels (QoS, type hash), log/publish times and sequence numbers, a summary and
    a new metadata.yaml (custom_data: :func:`hrsg_bags.provenance.recovered`). A bag with a
    readable metadata.yaml and summary is left alone unless ``force``. Raises
    :class:`BagError` if no MCAP file is there or its header is unreadable.
    """
    bag = Path(bag_dir)
    path = only_mcap(bag)
    report = RecoveryReport(bag_dir=bag, mcap_path=path, file_size_bytes=path.stat().st_size)
    if not force and _previous_custom_data(bag) is not None and _summary_ok(path):
        report.already_complete = True
        return report
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic); nothing can be recovered")
    scan = _scan_mcap(path)
    report.complete_chunks = scan.chunks
    report.readable_bytes = scan.readable_bytes
    report.stop_reason = scan.stop_reason

    previous = _previous_custom_data(bag)
    meas_ids = {cid for cid, ch in scan.channels.items() if ch.topic == TOPIC_MEASUREMENT}
    samples = [m for m in scan.messages if m.channel_id in meas_ids]
    custom = provenance.recovered(
        previous, f"{scan.chunks} complete chunks; stopped at: {scan.stop_reason}", len(samples),
        max((m.publish_time for m in samples), default=None))
    kept = path.with_name(path.name + TRUNCATED_SUFFIX)
    if kept.exists():
        kept = path.with_name(path.name + f"{TRUNCATED_SUFFIX}.{os.getpid()}")
    path.replace(kept)
    meta = bag / METADATA_FILE
    if meta.exists():
        meta.replace(bag / (METADATA_FILE + TRUNCATED_SUFFIX))
    writer = BagWriter(bag, mcap_name=path.name, _allow_existing_dir=True, custom_data=custom)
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

