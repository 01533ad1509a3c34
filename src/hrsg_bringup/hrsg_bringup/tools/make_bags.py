"""Make the bags of bags/: SYNTHETIC reconstructions of the paper's Pareh-sar events.

::

    python -m hrsg_bringup.tools.make_bags [--out bags] [--only NAME ...] [--force]

One rosbag2 (v9, MCAP) directory per event (``pareh_sar_valve_degradation_1h``, ``abrupt_571``,
``leak_15_shutdown``), each the closed loop of its scenario (config/scenarios/<name>.yaml) with
the default controller (``smc``, formulation ``default``), run in-process over the same cores, in
the same order, as the lockstep ROS graph (docs/CONTRACTS.md). Topics (per sample k, stamped
t_k = k dt_s): /clock, /hrsg/truth, /hrsg/measurement, /hrsg/state_estimate,
/hrsg/fault_estimate, /hrsg/valve_command; after the last sample the closing /hrsg/truth.
Bit-identical on regeneration; ``bags/SHA256SUMS`` lists the sha256 of every bag's ``.mcap``
and ``metadata.yaml`` (tests/unit/test_make_bags.py regenerates the bags and compares).

The numbers depend on the code, config/ and the numerical libraries (torch, numpy); after an
intended change of any of them, regenerate and commit the bags (and review the replay tests'
diff, which names the first sample, topic and field that moved).

The events, the topics' fields and how the bags stay bit-identical: docs/method-notes.md, "Bags",
``hrsg_bringup/tools/make_bags.py``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from rosgraph_msgs.msg import Clock

from hrsg_bags.cdr import DeterministicCdr
from hrsg_bags.errors import BagError
from hrsg_bags.schemas import OfferedQos, TopicSpec
from hrsg_bags.writer import BagSummary, BagWriter
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate, Truth, ValveCommand
from hrsg_core.trace import Trace
from hrsg_harness.closed_loop import ClosedLoop
from hrsg_harness.run_inputs import load_node_params
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.scenario import Scenario, load_scenario

#: The bags of bags/: bag directory name -> scenario name (the same).
EVENT_BAGS: tuple[str, ...] = ("pareh_sar_valve_degradation_1h", "abrupt_571", "leak_15_shutdown")
DEFAULT_CONTROLLER = "smc"
DEFAULT_FORMULATION = "default"
SUMS_FILE = "SHA256SUMS"
#: MCAP chunk size of the event bags, bytes (lz4-compressed chunks; both readers support it).
CHUNK_SIZE_BYTES = 256 * 1024
COMPRESSION = "lz4"
GENERATOR = "python -m hrsg_bringup.tools.make_bags"
#: Why the shipped bags were last regenerated (``custom_data`` ``hrsg_reason``): the behaviour
#: change of the code or config/ that moved their numbers (docs/method-notes.md has the figures).
REGENERATION_REASON = ("PlantMeasurement gained x2_c, the measured attemperator-outlet "
                       "temperature (schema 3; NaN here: these plants have no x2 transmitter)")
DATA_LABEL = ("SYNTHETIC reconstruction of a Pareh-sar event by the hrsg-ftc simulator "
              "(config/scenarios); NOT plant data")

TOPIC_CLOCK = "/clock"
TOPIC_TRUTH = "/hrsg/truth"
TOPIC_MEASUREMENT = "/hrsg/measurement"
TOPIC_STATE = "/hrsg/state_estimate"
TOPIC_FAULT = "/hrsg/fault_estimate"
TOPIC_COMMAND = "/hrsg/valve_command"
#: Topic -> type, in the order the graph publishes them within one sample.
BAG_TOPICS: dict[str, str] = {
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
    TOPIC_TRUTH: "hrsg_msgs/msg/PlantTruth",
    TOPIC_MEASUREMENT: "hrsg_msgs/msg/PlantMeasurement",
    TOPIC_STATE: "hrsg_msgs/msg/StateEstimate",
    TOPIC_FAULT: "hrsg_msgs/msg/FaultEstimate",
    TOPIC_COMMAND: "hrsg_msgs/msg/ValveCommand",
}
#: What the graph's publishers offer, as a recorder stores it (hrsg_ros.qos: data topics
#: RELIABLE + TRANSIENT_LOCAL; /clock RELIABLE + VOLATILE; DDS does not carry the history).
DATA_QOS = OfferedQos(reliability="reliable", durability="transient_local")
CLOCK_QOS = OfferedQos(reliability="reliable", durability="volatile")


def repo_root() -> Path:
    """The workspace root: ``$HRSG_ROOT`` (env.sh) or the source tree this file is in."""
    env = os.environ.get("HRSG_ROOT")
    return Path(env) if env else Path(__file__).resolve().parents[3]


def bags_dir() -> Path:
    """Where the event bags live: ``$HRSG_BAGS_DIR`` or ``<root>/bags``."""
    env = os.environ.get("HRSG_BAGS_DIR")
    return Path(env) if env else repo_root() / "bags"


# --------------------------------------------------------------------------------------------
# The closed loop, keeping every signal
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SampleSignals:
    """The five signals of one sample of a closed-loop run."""

    meas: Measurement
    truth: Truth
    est: StateEstimate
    fault: FaultEstimate
    cmd: ValveCommand


@dataclass
class RecordedRun:
    """A closed-loop run with every per-sample signal (what a graph recording holds)."""

    scenario: Scenario
    controller: str
    formulation: str
    samples: list[SampleSignals]
    closing_truth: Truth
    trace: Trace
    inputs_sha256: str


def inputs_digest(scenario: Scenario, model_cfg: ModelConfig,
                  node_params: Mapping[str, Mapping[str, Any]], controller: str,
                  formulation: str) -> str:
    """sha256 of the parsed inputs of a run (canonical JSON; file comments and paths excluded)."""
    doc = {
        "scenario": dict(scenario.raw), "overrides": list(scenario.overrides),
        "model": {"params": asdict(model_cfg.params), "nominal": asdict(model_cfg.nominal),
                  "valve": asdict(model_cfg.valve), "setpoint_c": model_cfg.setpoint_c,
                  "substeps": model_cfg.substeps},
        "node_params": {k: dict(v) for k, v in node_params.items()},
        "controller": controller, "formulation": formulation,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def record_closed_loop(scenario: Scenario, controller: str = DEFAULT_CONTROLLER,
                       formulation: str = DEFAULT_FORMULATION, *,
                       model_cfg: ModelConfig | None = None,
                       node_params: Mapping[str, Mapping[str, Any]] | None = None) -> RecordedRun:
    """Run ``scenario`` in-process and keep every signal of every sample.

    The loop is :meth:`hrsg_harness.closed_loop.ClosedLoop.run` itself (same cores, same safety
    wrappers, same order of operations as the graph, docs/CONTRACTS.md); its ``on_sample``
    callback keeps every signal of every sample.
    """
    from hrsg_plant_sim.node import closing_truth  # lazy: rclpy

    mc = model_cfg if model_cfg is not None else load_model_config()
    params = dict(node_params) if node_params is not None else load_node_params()
    loop = ClosedLoop(scenario, controller, formulation, model_cfg=mc, node_params=params)
    samples: list[SampleSignals] = []

    def keep(meas: Any, truth: Any, est: Any, fault: Any, cmd: Any) -> None:
        samples.append(SampleSignals(meas, truth, est, fault, cmd))

    result = loop.run(on_sample=keep)
    return RecordedRun(scenario=scenario, controller=controller, formulation=formulation,
                       samples=samples, closing_truth=closing_truth(loop.plant), trace=result.trace,
                       inputs_sha256=inputs_digest(scenario, mc, params, controller, formulation))


# --------------------------------------------------------------------------------------------
# Writing a run as a bag
# --------------------------------------------------------------------------------------------
def bag_custom_data(run: RecordedRun) -> dict[str, str]:
    """The bag's ``custom_data`` (strings derived from the inputs only, see module docstring)."""
    sc = run.scenario
    return {
        "hrsg_synthetic": "true",
        "hrsg_data": DATA_LABEL,
        "hrsg_scenario": sc.name,
        "hrsg_controller": run.controller,
        "hrsg_formulation": run.formulation,
        "hrsg_estimator": names.ESTIMATORS[0],  # the default fault estimator (the PINN)
        "hrsg_n_samples": str(sc.n_samples),
        "hrsg_dt_s": repr(float(sc.dt_s)),
        "hrsg_generator": f"{GENERATOR} --only {sc.name}",
        "hrsg_reason": REGENERATION_REASON,
        "hrsg_inputs_sha256": run.inputs_sha256,
    }


def write_run_bag(run: RecordedRun, bag_dir: str | Path, *, mcap_name: str | None = None,
                  chunk_size_bytes: int = CHUNK_SIZE_BYTES,
                  compression: str = COMPRESSION) -> BagSummary:
    """Write ``run`` to a new bag directory (see the module docstring for layout and times)."""
    return write_signals_bag(bag_dir, run.samples, run.closing_truth, bag_custom_data(run),
                             mcap_name=mcap_name, chunk_size_bytes=chunk_size_bytes,
                             compression=compression)


def write_signals_bag(bag_dir: str | Path, samples: Sequence[SampleSignals],
                      closing_truth: Truth | None, custom_data: Mapping[str, str], *,
                      mcap_name: str | None = None, chunk_size_bytes: int = CHUNK_SIZE_BYTES,
                      compression: str = COMPRESSION) -> BagSummary:
    """The bag of per-sample signals: :data:`BAG_TOPICS` per sample, in the graph's order,
    stamped and logged at the sample time, deterministic bytes (:class:`DeterministicCdr`)."""

    from hrsg_ros import convert as convert  # lazy: rclpy

    bag_dir = Path(bag_dir)
    cdr = DeterministicCdr()
    writer = BagWriter(bag_dir, chunk_size_bytes=chunk_size_bytes, compression=compression,
                       custom_data=dict(custom_data),
                       mcap_name=mcap_name or f"{bag_dir.name}_0.mcap")
    seq = {topic: 0 for topic in BAG_TOPICS}

    def put(topic: str, msg: Any, t_s: float) -> None:
        ns = convert.stamp_nanoseconds(convert.stamp_from_seconds(t_s))
        seq[topic] += 1
        writer.write(topic, cdr.serialize(msg), ns, publish_time_ns=ns, sequence=seq[topic])

    try:
        for topic, type_name in BAG_TOPICS.items():
            writer.add_topic(TopicSpec.local(topic, type_name,
                                             [CLOCK_QOS if topic == TOPIC_CLOCK else DATA_QOS]))
        for s in samples:
            t = s.meas.t_s
            put(TOPIC_CLOCK, Clock(clock=convert.stamp_from_seconds(t)), t)
            put(TOPIC_TRUTH, convert.truth_to_msg(s.truth), t)
            put(TOPIC_MEASUREMENT, convert.measurement_to_msg(s.meas), t)
            put(TOPIC_STATE, convert.state_to_msg(s.est, t), t)
            put(TOPIC_FAULT, convert.fault_to_msg(s.fault, t), t)
            put(TOPIC_COMMAND, convert.command_to_msg(s.cmd, t), t)
        if closing_truth is not None:
            put(TOPIC_TRUTH, convert.truth_to_msg(closing_truth), closing_truth.t_s)
    except BaseException:
        writer.abort()
        raise
    return writer.close()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def bag_files(bag_dir: str | Path) -> list[Path]:
    """The files whose bytes define a bag: its ``.mcap`` and ``metadata.yaml``."""
    bag_dir = Path(bag_dir)
    return sorted(bag_dir.glob("*.mcap")) + [bag_dir / "metadata.yaml"]


def make_event_bag(name: str, out_dir: str | Path, *, force: bool = False,
                   controller: str = DEFAULT_CONTROLLER,
                   formulation: str = DEFAULT_FORMULATION) -> tuple[BagSummary, RecordedRun]:
    """Run scenario ``name`` and write ``out_dir/name`` (replaced only with ``force``)."""
    out_dir = Path(out_dir)
    final = out_dir / name
    if final.exists() and not force:
        raise BagError(f"{final} exists already (use --force to regenerate it)")
    run = record_closed_loop(load_scenario(name), controller, formulation)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.tmp-", dir=out_dir))
    try:
        summary = write_run_bag(run, tmp / name, mcap_name=f"{name}_0.mcap")
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp / name, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return replace(summary, bag_dir=final, mcap_path=final / summary.mcap_path.name), run


def write_sums(out_dir: str | Path, names: Sequence[str]) -> Path:
    """``SHA256SUMS`` (``sha256sum -c`` format) over the bags ``names`` present in ``out_dir``."""
    out_dir = Path(out_dir)
    lines = []
    for name in sorted(names):
        for f in bag_files(out_dir / name):
            if f.is_file():
                lines.append(f"{sha256_file(f)}  {f.relative_to(out_dir).as_posix()}")
    path = out_dir / SUMS_FILE
    path.write_text("\n".join(lines) + "\n")
    return path


def read_sums(path: str | Path) -> dict[str, str]:
    """``SHA256SUMS`` -> {relative path: sha256}."""
    out: dict[str, str] = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            digest, rel = line.split(None, 1)
            out[rel.strip().lstrip("*")] = digest
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m hrsg_bringup.tools.make_bags``."""
    parser = argparse.ArgumentParser(
        prog="python -m hrsg_bringup.tools.make_bags",
        description="write the SYNTHETIC Pareh-sar event bags (closed loop, default SMC)")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"directory of the bags (default {bags_dir()})")
    parser.add_argument("--only", nargs="+", choices=EVENT_BAGS, default=None,
                        help="make only these bags")
    parser.add_argument("--force", action="store_true", help="replace existing bags")
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else bags_dir()
    names = list(args.only or EVENT_BAGS)
    try:
        for name in names:
            t0 = time.perf_counter()
            summary, run = make_event_bag(name, out, force=args.force)
            size = sum(f.stat().st_size for f in bag_files(summary.bag_dir))
            print(f"{summary.bag_dir}: {summary.message_count} messages, "
                  f"{summary.duration_ns / 1e9:g} s of sample time, {size / 1e6:.2f} MB, "
                  f"{time.perf_counter() - t0:.1f} s — SYNTHETIC", flush=True)
    except (ConfigError, BagError) as exc:
        print(f"make_bags: error: {exc}", file=sys.stderr)
        return 2
    present = [n for n in EVENT_BAGS if (out / n / "metadata.yaml").is_file()]
    sums = write_sums(out, present)
    print(f"wrote {sums}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
