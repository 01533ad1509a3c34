"""``hrsg bench --long-run``: peak memory over durations: ``hrsg sim`` runs and bag reads (opt-in).

``long_run_memory`` runs ``hrsg sim --scenario S --controller C --set duration_s=D --no-compare
--no-plots --out TMP`` as a child process for each duration of :data:`DURATIONS_S` (1 h and
24 h) and reports its peak resident set size (``ru_maxrss`` of that child, from ``wait4``),
wall time and trace.csv size, plus the ratio of the largest to the smallest peak (memory is
independent of duration when it is close to 1). ``bag_read_memory`` writes a synthetic 1 h and
24 h bag (:data:`BAG_DURATIONS_S`) and reads each in a child process, streamed
(:func:`hrsg_bags.messages`) and whole (:func:`hrsg_bags.reader.read_bag_mcap`): peak RSS and
peak Python allocation of the reading.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from hrsg_bags.provenance import SYNTHETIC
from hrsg_bags.reader import messages, read_bag_mcap
from hrsg_bags.schemas import TopicSpec
from hrsg_bags.writer import BagWriter
from hrsg_core import names
from hrsg_msgs.msg import FaultEstimate, PlantMeasurement, StateEstimate, ValveCommand

#: Simulated durations of the runs compared, s.
DURATIONS_S: tuple[int, ...] = (3600, 86400)


def peak_rss_run(argv: list[str]) -> tuple[int, float, int]:
    """Run ``argv``; returns (exit status, wall s, the child's peak RSS in MB)."""
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, time.monotonic() - t0, int(usage.ru_maxrss // 1024)


def section_long_run_memory(opt: Any) -> dict[str, Any]:
    """Peak RSS, wall time and trace size of ``hrsg sim`` for each of :data:`DURATIONS_S`."""
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-long-") as tmp:
        for duration in DURATIONS_S:
            out = Path(tmp) / f"d{duration}"
            argv = [sys.executable, "-m", "hrsg_bringup.cli", "sim", "--scenario", opt.scenario,
                    "--controller", opt.controller, "--formulation", opt.formulation,
                    "--set", f"duration_s={duration}", "--no-compare", "--no-plots",
                    "--out", str(out)]
            status, wall, peak = peak_rss_run(argv)
            trace = out / "trace.csv"
            runs.append({"duration_s": duration, "exit_status": status, "wall_s": wall,
                         "peak_rss_mb": peak,
                         "trace_csv_mb": trace.stat().st_size / 1e6 if trace.exists() else None})
    peaks = [r["peak_rss_mb"] for r in runs if r["exit_status"] == 0]
    return {"scenario": opt.scenario, "controller": opt.controller, "runs": runs,
            "peak_ratio_max_over_min": max(peaks) / min(peaks) if len(peaks) > 1 else None}



#: Bag lengths compared by ``bag_read_memory``, s of 1-s samples (1 h and 24 h).
BAG_DURATIONS_S: tuple[int, ...] = (3600, 86400)

#: How ``bag_read_memory`` reads a bag: streamed, or whole into memory (for comparison).
BAG_READS: tuple[str, ...] = ("messages", "read_bag_mcap")


def write_synthetic_bag(bag_dir: Path, n_samples: int) -> int:
    """A synthetic bag of ``n_samples`` 1-s samples (/hrsg/measurement, /hrsg/state_estimate,
    /hrsg/fault_estimate, /hrsg/valve_command, /clock per sample; fields are counters, not a
    simulation), written message by message with :class:`hrsg_bags.BagWriter`. Returns the
    number of messages."""
    topics = {names.TOPIC_MEASUREMENT: PlantMeasurement, names.TOPIC_STATE: StateEstimate,
              names.TOPIC_FAULT: FaultEstimate, names.TOPIC_COMMAND: ValveCommand}
    count = 0
    with BagWriter(bag_dir, custom_data={SYNTHETIC: "true"}) as writer:
        for topic, cls in topics.items():
            writer.add_topic(TopicSpec.local(topic, f"hrsg_msgs/msg/{cls.__name__}"))
        writer.add_topic(TopicSpec.local(names.TOPIC_CLOCK, "rosgraph_msgs/msg/Clock"))
        for k in range(n_samples):
            log_ns = (1_000 + k) * 1_000_000_000
            clock = Clock()
            clock.clock.sec = 1_000 + k
            writer.write(names.TOPIC_CLOCK, serialize_message(clock), log_ns)
            for topic, cls in topics.items():
                msg = cls()
                msg.header.stamp.sec = 1_000 + k
                msg.sample_index = k
                writer.write(topic, serialize_message(msg), log_ns)
            count += 1 + len(topics)
    return count


def _read_in_child(bag_dir: str, how: str) -> None:
    """Child side of :func:`read_peak`: read the bag, print messages and tracemalloc peak."""
    tracemalloc.start()
    if how == "messages":
        n = sum(1 for _ in messages(bag_dir))
    else:
        n = sum(len(v) for v in read_bag_mcap(bag_dir).values())
    print(n, tracemalloc.get_traced_memory()[1])


def read_peak(bag_dir: Path, how: str) -> dict[str, Any]:
    """Read ``bag_dir`` in a child process (``how``: one of :data:`BAG_READS`): messages,
    wall s, the child's peak RSS (MB, ``ru_maxrss``) and peak Python allocation (MB,
    ``tracemalloc``, the reading only)."""
    code = ("import sys; from hrsg_dev.bench_long_run import _read_in_child; "
            "_read_in_child(sys.argv[1], sys.argv[2])")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-c", code, str(bag_dir), how],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    fields = out.split()
    ok = proc.returncode == 0 and len(fields) == 2
    return {"read": how, "exit_status": proc.returncode, "wall_s": time.monotonic() - t0,
            "messages": int(fields[0]) if ok else None,
            "peak_rss_mb": int(usage.ru_maxrss // 1024),
            "peak_alloc_mb": int(fields[1]) / 1e6 if ok else None}


def section_bag_read_memory(opt: Any) -> dict[str, Any]:
    """Peak memory of reading a synthetic 1 h and 24 h bag, streamed and whole."""
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-bag-") as tmp:
        for duration in BAG_DURATIONS_S:
            bag = Path(tmp) / f"d{duration}"
            n = write_synthetic_bag(bag, duration)
            mcap_mb = sum(f.stat().st_size for f in bag.glob("*.mcap")) / 1e6
            for how in BAG_READS:
                runs.append({"duration_s": duration, "bag_messages": n, "mcap_mb": mcap_mb,
                             **read_peak(bag, how)})
    out: dict[str, Any] = {"data": "synthetic (counters, not a simulation)", "runs": runs}
    for how in BAG_READS:
        peaks = [r["peak_alloc_mb"] for r in runs
                 if r["read"] == how and r["peak_alloc_mb"] is not None]
        out[f"{how}_alloc_ratio_24h_over_1h"] = (peaks[-1] / peaks[0]
                                                 if len(peaks) > 1 and peaks[0] else None)
    return out


SECTIONS = {"long_run_memory": section_long_run_memory,
            "bag_read_memory": section_bag_read_memory}
