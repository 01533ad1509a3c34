"""Bag replay source: :class:`BagSource` (a rosbag2 MCAP directory) and :func:`open_source`.

The bag is streamed (:func:`hrsg_bags.reader.messages`) and each recorded message converted by
the graph's own :mod:`hrsg_ros.convert` ``*_from_msg`` functions (through
:func:`~hrsg_ros.convert.message_view`), so a replay reads exactly what the nodes published.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.provenance import data_label, is_synthetic
from hrsg_bags.reader import messages
from hrsg_core.names import (
    TOPIC_COMMAND,
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_STATE,
    TOPIC_TRUTH,
)
from hrsg_core.signals import SOURCE_BAG, SOURCE_SIMULATOR, Measurement
from hrsg_replay.csv_source import open_csv_source
from hrsg_replay.sources import RecordedSource, SampleKeeper
from hrsg_ros import convert

#: Recorded signals attached to a measurement by ``sample_index``, and their converters.
_ATTACHED: dict[str, Callable[[Any], Any]] = {
    TOPIC_TRUTH: convert.truth_from_msg,
    TOPIC_STATE: convert.state_from_msg,
    TOPIC_FAULT: convert.fault_from_msg,
    TOPIC_COMMAND: convert.command_from_msg,
}


class BagSource(RecordedSource):
    """A bag directory (rosbag2, MCAP) with at least /hrsg/measurement.

    Recorded /hrsg/truth, /hrsg/state_estimate, /hrsg/fault_estimate and /hrsg/valve_command are
    attached to the measurement with the same ``sample_index`` (None where missing); the closing
    truth is the truth of the sample after the last kept one. ``metadata``: the bag's
    ``rosbag2_bagfile_information``; ``custom_data`` its custom data. Raises BagError for a bag
    without measurements.
    """

    kind = "bag"
    source_code = SOURCE_BAG

    def __init__(self, bag_dir: str | Path, *, max_samples: int | None = None,
                 validation_file: str | Path | None = None) -> None:
        self.bag_dir = Path(bag_dir)
        self.metadata = read_metadata(self.bag_dir)
        self.custom_data: dict[str, str] = dict(self.metadata.get("custom_data") or {})
        topics = (TOPIC_MEASUREMENT, *_ATTACHED)
        # topic -> sample_index -> signal (a later message with the same index wins)
        by_index: dict[str, dict[int, Any]] = {topic: {} for topic in _ATTACHED}
        meas_list: list[Measurement] = []
        for topic, msg in messages(self.bag_dir, topics=topics):
            view = convert.message_view(msg.fields)
            if topic == TOPIC_MEASUREMENT:
                meas_list.append(convert.measurement_from_msg(view))
            else:
                sig = _ATTACHED[topic](view)
                by_index[topic][int(sig.sample_index)] = sig
        if not meas_list:
            raise BagError(f"{self.bag_dir}: no {TOPIC_MEASUREMENT} messages to replay")
        truths, states = by_index[TOPIC_TRUTH], by_index[TOPIC_STATE]
        faults, commands = by_index[TOPIC_FAULT], by_index[TOPIC_COMMAND]
        measurements = sorted(meas_list, key=lambda m: m.sample_index)
        keeper = SampleKeeper(self.source_code, max_samples, validation_file)
        last_kept_src: int | None = None
        for meas in measurements:
            if keeper.full:
                break
            k = meas.sample_index
            if keeper.offer(meas, truths.get(k), states.get(k), faults.get(k), commands.get(k)):
                last_kept_src = k
        closing = None
        if last_kept_src is not None and last_kept_src + 1 in truths:
            closing = replace(truths[last_kept_src + 1], sample_index=len(keeper.kept))
        dt = keeper.kept[0].meas.dt_s if keeper.kept else measurements[0].dt_s
        self.synthetic = is_synthetic(self.custom_data,
                                      all(m.source == SOURCE_SIMULATOR for m in measurements))
        scenario = self.custom_data.get("hrsg_scenario", self.bag_dir.name)
        self.description = (f"bag {self.bag_dir.name}"
                            + (f" (scenario {scenario})" if scenario != self.bag_dir.name else "")
                            + (f" — {data_label(True)}" if self.synthetic else ""))
        super().__init__(keeper.kept, keeper.skipped, dt, closing)
        self.n_source_samples = len(measurements)


def open_source(spec: str, *, tags: str | Path | None = None, dt_s: float | None = None,
                max_samples: int | None = None,
                validation_file: str | Path | None = None) -> RecordedSource:
    """A replay source from ``bag:DIR``, ``csv:FILE`` or a bare path (a directory is a bag, a
    file a CSV). ``tags`` and ``dt_s``: the CSV's tag map and resample period (a bag keeps its
    own period). Raises BagError / ConfigError."""
    kind, sep, rest = spec.partition(":")
    if sep and kind in ("bag", "csv"):
        path = Path(rest)
    else:
        path = Path(spec)
        kind = "bag" if path.is_dir() else "csv"
    if kind == "bag":
        return BagSource(path, max_samples=max_samples, validation_file=validation_file)
    return open_csv_source(path, tags=tags, dt_s=dt_s, max_samples=max_samples,
                           validation_file=validation_file)


__all__ = ["BagSource", "open_source"]
