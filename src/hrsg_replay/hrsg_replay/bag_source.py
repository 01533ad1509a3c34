"""Bag replay source: :class:`BagSource` (a rosbag2 MCAP directory) and :func:`open_source`.

The ROS-free replay interface (:class:`~hrsg_replay.sources.MeasurementSource`,
:class:`~hrsg_replay.sources.RecordedSource`, the CSV source, the validation and
renumbering of samples) lives in :mod:`hrsg_replay.sources`; the bag source is here
because it reads bags with :mod:`hrsg_bags.bagio` and hrsg_plant_sim (the lowest package)
never imports hrsg_bringup.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from hrsg_bags.bagio import BagError, read_bag_mcap, read_metadata
from hrsg_core.signals import SOURCE_BAG, SOURCE_SIMULATOR
from hrsg_replay.sources import (
    TOPIC_COMMAND,
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_STATE,
    TOPIC_TRUTH,
    RecordedSource,
    SampleKeeper,
    command_from_fields,
    fault_from_fields,
    measurement_from_fields,
    open_csv_source,
    state_from_fields,
    truth_from_fields,
)


class BagSource(RecordedSource):
    """A bag directory (rosbag2, MCAP) with at least /hrsg/measurement.

    Recorded /hrsg/truth, /hrsg/state_estimate, /hrsg/fault_estimate and /hrsg/valve_command are
    attached to the measurement with the same ``sample_index`` (a missing one is None). The
    closing truth (sample index = last measurement's + 1) is kept when the last measurement is.
    ``metadata`` is the bag's ``rosbag2_bagfile_information``; ``custom_data`` its custom data
    (``hrsg_synthetic: "true"`` marks the bags of hrsg_bringup.tools.make_bags).
    """

    kind = "bag"
    source_code = SOURCE_BAG

    def __init__(self, bag_dir: str | Path, *, max_samples: int | None = None,
                 validation_file: str | Path | None = None) -> None:
        self.bag_dir = Path(bag_dir)
        self.metadata = read_metadata(self.bag_dir)
        self.custom_data: dict[str, str] = dict(self.metadata.get("custom_data") or {})
        topics = (TOPIC_MEASUREMENT, TOPIC_TRUTH, TOPIC_STATE, TOPIC_FAULT, TOPIC_COMMAND)
        data = read_bag_mcap(self.bag_dir, topics=topics)
        meas_msgs = data.get(TOPIC_MEASUREMENT) or []
        if not meas_msgs:
            raise BagError(f"{self.bag_dir}: no {TOPIC_MEASUREMENT} messages to replay")

        def by_index(topic: str, conv: Any) -> dict[int, Any]:
            out: dict[int, Any] = {}
            for m in data.get(topic) or []:
                sig = conv(m.fields)
                out[int(sig.sample_index)] = sig
            return out

        self.topics_present = sorted(t for t in topics if data.get(t))
        truths = by_index(TOPIC_TRUTH, truth_from_fields)
        states = by_index(TOPIC_STATE, state_from_fields)
        faults = by_index(TOPIC_FAULT, fault_from_fields)
        commands = by_index(TOPIC_COMMAND, command_from_fields)
        measurements = sorted((measurement_from_fields(m.fields) for m in meas_msgs),
                              key=lambda m: m.sample_index)
        keeper = SampleKeeper(self.source_code, max_samples, validation_file)
        last_kept_src: int | None = None
        for meas in measurements:
            if keeper.full:
                break
            k = meas.sample_index
            if keeper.offer(meas, truths.get(k), states.get(k), faults.get(k), commands.get(k)):
                last_kept_src = k
        # Truth of the sample after the last kept one carries the spray over the last kept
        # interval (the recording's closing truth, or the next sample's when cut short).
        closing = None
        if last_kept_src is not None and last_kept_src + 1 in truths:
            closing = replace(truths[last_kept_src + 1], sample_index=len(keeper.kept))
        dts = [s.meas.dt_s for s in keeper.kept[:1]] or [measurements[0].dt_s]
        self.synthetic = self.custom_data.get("hrsg_synthetic", "").lower() == "true" or \
            all(m.source == SOURCE_SIMULATOR for m in measurements)
        self.description = (f"bag {self.bag_dir.name}"
                            + (f" (scenario {self.custom_data['hrsg_scenario']})"
                               if self.custom_data.get("hrsg_scenario", self.bag_dir.name)
                               != self.bag_dir.name else "")
                            + (" — SYNTHETIC data" if self.synthetic else ""))
        super().__init__(keeper.kept, keeper.skipped, dts[0], closing)
        self.n_source_samples = len(measurements)

    def has(self, topic: str) -> bool:
        """Whether the bag carries messages on ``topic``."""
        return topic in self.topics_present


def open_source(spec: str, *, tags: str | Path | None = None, max_samples: int | None = None,
                validation_file: str | Path | None = None) -> RecordedSource:
    """A replay source from ``bag:DIR``, ``csv:FILE`` or a bare path (a directory is a bag,
    a file a CSV). ``tags``: the CSV tag map (default config/dcs_tags.yaml). A CSV is opened by
    :func:`hrsg_replay.sources.open_csv_source`."""
    kind, sep, rest = spec.partition(":")
    if sep and kind in ("bag", "csv"):
        path = Path(rest)
    else:
        path = Path(spec)
        kind = "bag" if path.is_dir() else "csv"
    if kind == "bag":
        return BagSource(path, max_samples=max_samples, validation_file=validation_file)
    return open_csv_source(path, tags=tags, max_samples=max_samples,
                           validation_file=validation_file)


__all__ = ["BagSource", "open_source"]
