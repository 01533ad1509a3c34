"""``hrsg bench`` sections of the ROS 2 node graph (loaded by :mod:`hrsg_bringup.commands.bench`).

* ``graph_lockstep`` — the lockstep graph (four node processes + the orchestrator's trace node)
  on the bench scenario (default: the 1-hour default scenario): loop wall time and real-time
  factor next to the in-process harness's on the same scenario, controller and formulation, the
  per-sample overhead of the graph, process start-up time, and whether the two runs' metrics
  are identical (they must be); CPU time per sample of each process; the load average.
* ``graph_realtime`` — the realtime graph (plant paced by the wall clock) at 1x for
  :data:`REALTIME_1X_SAMPLES` samples and at 10x for :data:`REALTIME_10X_SAMPLES` samples of
  the same scenario: loop latency p50 / p99 / max in ms, measured in the plant on its steady
  clock from publishing measurement k to receiving command k, and the ticks that had to reuse
  an older command (0 = the loop kept up).
* ``graph_live`` — the realtime loop at 10x for :data:`LIVE_SAMPLES` samples in three
  configurations, run in turn :data:`LIVE_REPEATS` times: without the live view, with
  ``--live`` and no client, and with ``--live`` and two Foxglove clients attached
  (tests/js/foxglove/client.mjs: one reads and decodes everything, one subscribes and never
  reads); per configuration the median over the repeats of latency p50 / p99 / max, each
  repeat's figures, late ticks, the p99 difference to the run without the live view, the live
  node's counters (``live: closed`` line) and whether both clients were attached from the
  first sample on (``clients_attached``: the reading client decoded sample 0 and the other one
  had subscribed before sample 0 was sent; a two-client run where they were not is no
  measurement of two clients).

Each section returns a JSON-ready dict. :data:`SECTIONS` is what ``cmd_bench`` registers.
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hrsg_bringup.orchestrator import GraphRunConfig, GraphRunResult, run_graph

#: Samples of the realtime runs (dt = 1 s: 60 s of wall time each).
REALTIME_1X_SAMPLES = 60
REALTIME_10X_SAMPLES = 600

WALL_CLOCK_METRICS = ("wall_s", "rtf")


def _quiet(line: str) -> None:
    """Node output is not part of the bench's JSON."""


def _metrics_equal(a: dict[str, Any], b: dict[str, Any]) -> bool:
    for key, value in a.items():
        if key in WALL_CLOCK_METRICS:
            continue
        other = b.get(key)
        if isinstance(value, float) and math.isnan(value):
            if not (isinstance(other, float) and math.isnan(other)):
                return False
        elif other != value:
            return False
    return True


def section_graph_lockstep(opt: Any) -> dict[str, Any]:
    """Lockstep graph vs in-process harness on ``opt.scenario`` (module docstring)."""
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario

    sc = load_scenario(opt.scenario)
    harness = ClosedLoop(sc, opt.controller, opt.formulation).run()
    res: GraphRunResult = run_graph(
        GraphRunConfig(scenario=opt.scenario, controller=opt.controller,
                       formulation=opt.formulation), echo=_quiet)
    n = sc.n_samples
    return {
        "scenario": sc.name, "controller": opt.controller, "formulation": opt.formulation,
        "n_samples": n, "dt_s": sc.dt_s, "simulated_s": n * sc.dt_s,
        "graph_wall_s": res.wall_s, "graph_rtf": res.metrics["rtf"],
        "graph_per_sample_ms": 1e3 * res.wall_s / max(1, n),
        "graph_startup_s": res.startup_s,
        "harness_wall_s": harness.wall_s, "harness_rtf": harness.metrics["rtf"],
        "harness_per_sample_ms": 1e3 * harness.wall_s / max(1, n),
        "graph_overhead_per_sample_ms": 1e3 * (res.wall_s - harness.wall_s) / max(1, n),
        "graph_cpu_per_sample_ms": {name: 1e3 * cpu / max(1, n) for name, cpu in res.cpu_s.items()},
        "metrics_identical": _metrics_equal(harness.metrics, res.metrics),
        "load_avg_1min": os.getloadavg()[0],
    }


def _realtime(opt: Any, rate: float, samples: int) -> dict[str, Any]:
    res = run_graph(GraphRunConfig(scenario=opt.scenario, controller=opt.controller,
                                   formulation=opt.formulation, mode="realtime", rate=rate,
                                   overrides=(f"duration_s={samples * 1.0}", "warmup_s=0")),
                    echo=_quiet)
    st = res.plant_stats
    period_s = res.scenario.dt_s / rate

    def ms(key: str) -> float:
        return 1e3 * float(st[key])

    return {
        "rate": rate, "n_samples": int(st["n_samples"]), "period_ms": 1e3 * period_s,
        "loop_wall_s": res.wall_s, "rtf": res.metrics["rtf"],
        "latency_p50_ms": ms("latency_p50_s"), "latency_p99_ms": ms("latency_p99_s"),
        "latency_max_ms": ms("latency_max_s"), "latency_count": int(st["latency_count"]),
        "late_ticks": int(st["late_ticks"]), "tick_lag_max_ms": ms("tick_lag_max_s"),
        "load_avg_1min": os.getloadavg()[0],
    }


def section_graph_realtime(opt: Any) -> dict[str, Any]:
    """Realtime loop latency at 1x and 10x (module docstring)."""
    return {
        "scenario": opt.scenario, "controller": opt.controller, "formulation": opt.formulation,
        "latency_definition": "plant steady clock: measurement k published -> command k received",
        "rate_1x": _realtime(opt, 1.0, REALTIME_1X_SAMPLES),
        "rate_10x": _realtime(opt, 10.0, REALTIME_10X_SAMPLES),
    }


#: Samples of each run of ``graph_live`` (10x: 30 s of wall time each).
LIVE_SAMPLES = 300
LIVE_RATE = 10.0
#: Runs of each ``graph_live`` configuration (in turn, so the machine's load hits them alike).
LIVE_REPEATS = 2


def _clients_attached(workdir: Path, clients: int) -> dict[str, Any]:
    """From the clients' records: did the reading client decode sample 0, and had the other
    one subscribed before sample 0 was sent (its connection time vs that message's log time,
    both the machine's wall clock)."""
    import json

    try:
        read = json.loads((workdir / "c0.json").read_text())
        stalled = json.loads((workdir / "c1.json").read_text()) if clients > 1 else None
    except (OSError, ValueError) as exc:
        return {"clients_attached": False, "clients_problem": f"no client record: {exc}"}
    meas = [m for m in read["messages"] if m["topic"] == "/hrsg/measurement"]
    first = meas[0] if meas else None
    first_k = int(first["msg"]["sample_index"]) if first else None
    out: dict[str, Any] = {"reader_first_sample": first_k,
                           "reader_measurements": len(meas)}
    ok = first_k == 0
    if stalled is not None:
        connected_ms = stalled.get("connectedAt")
        subscribed = bool(stalled.get("channels"))
        out["stalled_subscribed"] = subscribed
        before = (connected_ms is not None and first is not None
                  and connected_ms <= int(first["logTime"]) / 1e6)
        out["stalled_connected_before_sample_0"] = before
        ok = ok and subscribed and before
    out["clients_attached"] = ok
    return out


def _live_run(opt: Any, live: Any, clients: int, workdir: Path) -> dict[str, Any]:
    import shutil
    import signal
    import subprocess

    lines: list[str] = []
    procs: list[subprocess.Popen[bytes]] = []
    client_dir = Path(__file__).resolve().parents[4] / "tests" / "js" / "foxglove"
    node = shutil.which("node")
    if clients and (node is None or not (client_dir / "node_modules").is_dir()):
        return {"clients": clients, "skipped": f"no Foxglove client: node and {client_dir}/"
                                               "node_modules (make setup) are needed"}
    for f in workdir.glob("c*.json"):
        f.unlink()
    for i in range(clients):
        procs.append(subprocess.Popen(
            [str(node), "client.mjs", "--url", live.url, "--out", str(workdir / f"c{i}.json"),
             "--mode", "read" if i == 0 else "stall", "--connect-timeout", "120"],
            cwd=client_dir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    try:
        res = run_graph(GraphRunConfig(scenario=opt.scenario, controller=opt.controller,
                                       formulation=opt.formulation, mode="realtime",
                                       rate=LIVE_RATE, live=live,
                                       overrides=(f"duration_s={LIVE_SAMPLES * 1.0}",
                                                  "warmup_s=0")), echo=lines.append)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
    st = res.plant_stats
    closed = [ln for ln in lines if "live: closed" in ln]
    counters = {k: int(v) for k, v in (item.split("=", 1) for item in
                                       (closed[-1].split() if closed else []) if "=" in item)}
    out = {"live": live is not None, "clients": clients,
           "latency_p50_ms": 1e3 * float(st["latency_p50_s"]),
           "latency_p99_ms": 1e3 * float(st["latency_p99_s"]),
           "latency_max_ms": 1e3 * float(st["latency_max_s"]),
           "late_ticks": int(st["late_ticks"]), "n_samples": int(st["n_samples"]),
           "live_counters": counters, "load_avg_1min": os.getloadavg()[0]}
    if clients:
        out.update(_clients_attached(workdir, clients))
    return out


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def section_graph_live(opt: Any) -> dict[str, Any]:
    """Realtime loop latency without / with the live view and two clients (module docstring)."""
    import socket
    import tempfile

    from hrsg_live.address import LiveAddress

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    live = LiveAddress("127.0.0.1", port)
    configs = {"no_live": (None, 0), "live_no_client": (live, 0),
               "live_two_clients": (live, 2)}
    each: dict[str, list[dict[str, Any]]] = {name: [] for name in configs}
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-live-") as tmp:
        for _ in range(LIVE_REPEATS):
            for name, (address, clients) in configs.items():
                each[name].append(_live_run(opt, address, clients, Path(tmp)))
    runs: dict[str, dict[str, Any]] = {}
    for name, records in each.items():
        measured = [r for r in records if "latency_p99_ms" in r]
        if not measured:
            runs[name] = records[0]
            continue
        runs[name] = {
            "live": measured[0]["live"], "clients": measured[0]["clients"],
            **{key: _median([r[key] for r in measured])
               for key in ("latency_p50_ms", "latency_p99_ms", "latency_max_ms")},
            "p99_each_ms": [r["latency_p99_ms"] for r in measured],
            "late_ticks": sum(r["late_ticks"] for r in measured),
            "load_avg_1min_each": [r["load_avg_1min"] for r in measured],
            "repeats": measured}
        if measured[0]["clients"]:
            runs[name]["clients_attached"] = all(r.get("clients_attached") for r in measured)
    base = runs["no_live"].get("latency_p99_ms")
    for run in runs.values():
        if "latency_p99_ms" in run and base is not None:
            run["p99_minus_no_live_ms"] = run["latency_p99_ms"] - base
    return {"scenario": opt.scenario, "controller": opt.controller, "rate": LIVE_RATE,
            "samples": LIVE_SAMPLES, "repeats": LIVE_REPEATS,
            "goal": "p99 with two clients within 1 ms of no live view",
            "latency_definition": "plant steady clock: measurement k published -> command k "
                                  "received; per configuration the median over the repeats",
            **runs}


#: Registered by hrsg_bringup.commands.bench (SECTION_MODULES).
SECTIONS: dict[str, Callable[[Any], dict[str, Any]]] = {
    "graph_lockstep": section_graph_lockstep,
    "graph_realtime": section_graph_realtime,
    "graph_live": section_graph_live,
}
