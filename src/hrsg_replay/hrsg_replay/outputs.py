"""A replay's outputs: metrics.json, trace.csv and the figures, or its signals as a bag."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rosgraph_msgs.msg import Clock

from hrsg_bags.cdr import DeterministicCdr
from hrsg_bags.provenance import data_label, replay_custom_data
from hrsg_bags.schemas import OfferedQos, TopicSpec
from hrsg_bags.writer import BagWriter
from hrsg_core.metrics import write_metrics_json
from hrsg_core.names import (
    TOPIC_CLOCK,
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_RECOMMENDATION,
    TOPIC_STATE,
)
from hrsg_core.rundir import atomic_run_dir
from hrsg_core.trace import write_trace_csv
from hrsg_replay.analysis import build_trace, replay_metrics
from hrsg_replay.figures import plot_replay
from hrsg_replay.inprocess import ReplayResult
from hrsg_replay.plan import OBSERVER, PINN
from hrsg_replay.regression import Comparison
from hrsg_ros import convert


def write_replay_outputs(result: ReplayResult, out: str | Path, *, plots: bool = True,
                         comparison: Comparison | None = None,
                         extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """metrics.json, trace.csv and the figures into ``out`` (atomically). Returns the metrics."""
    tr = build_trace(result)
    doc = replay_metrics(result, tr, comparison)
    if extra:
        doc.update(extra)
    with atomic_run_dir(out) as tmp:
        write_metrics_json(doc, tmp / "metrics.json")
        write_trace_csv(tr, tmp / "trace.csv")
        if plots:
            label = (data_label(result.source.synthetic)
                     + f", {result.source.description.split(' — ')[0]}, replay ({result.runner})")
            plot_replay(tr, tmp, title=label, u_max_kg_s=result.model_cfg.valve.u_max_kg_s,
                        with_phi=PINN in result.cfg.nodes or result.feeds.fault_from_recording,
                        with_observer=OBSERVER in result.cfg.nodes,
                        with_shadow=result.recommendations is not None)
    return doc


def write_replay_bag(result: ReplayResult, bag_dir: str | Path) -> Path:
    """The replay's measurements, /clock and the replayed nodes' topics (the controller's on
    /hrsg/valve_recommendation) as a new bag, stamped with sample times. Raises BagError if
    ``bag_dir`` exists."""


    cdr = DeterministicCdr()
    topics = {TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
              TOPIC_MEASUREMENT: "hrsg_msgs/msg/PlantMeasurement"}
    if result.produced(OBSERVER):
        topics[TOPIC_STATE] = "hrsg_msgs/msg/StateEstimate"
    if result.produced(PINN):
        topics[TOPIC_FAULT] = "hrsg_msgs/msg/FaultEstimate"
    if result.recommendations is not None:
        topics[TOPIC_RECOMMENDATION] = "hrsg_msgs/msg/ValveCommand"
    writer = BagWriter(bag_dir, compression="lz4", chunk_size_bytes=256 * 1024,
                       custom_data=replay_custom_data(
                           getattr(result.source, "custom_data", None),
                           synthetic=result.source.synthetic,
                           description=result.source.description, nodes=result.cfg.nodes))
    try:
        for name, typ in topics.items():
            writer.add_topic(TopicSpec.local(name, typ, [OfferedQos(
                durability="volatile" if name == TOPIC_CLOCK else "transient_local")]))
        for i, s in enumerate(result.samples):
            t = s.meas.t_s
            ns = convert.stamp_nanoseconds(convert.stamp_from_seconds(t))
            msgs = [(TOPIC_CLOCK, Clock(clock=convert.stamp_from_seconds(t))),
                    (TOPIC_MEASUREMENT, convert.measurement_to_msg(s.meas))]
            st, fa = result.states[i], result.faults[i]
            rec = result.recommendations[i] if result.recommendations is not None else None
            if TOPIC_STATE in topics and st is not None:
                msgs.append((TOPIC_STATE, convert.state_to_msg(st, t)))
            if TOPIC_FAULT in topics and fa is not None:
                msgs.append((TOPIC_FAULT, convert.fault_to_msg(fa, t)))
            if rec is not None:
                msgs.append((TOPIC_RECOMMENDATION, convert.command_to_msg(rec, t)))
            for name, msg in msgs:
                writer.write(name, cdr.serialize(msg), ns, publish_time_ns=ns)
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return Path(bag_dir)
