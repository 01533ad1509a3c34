"""``hrsg bench --sweep``: the engine's figures (opt-in; minutes on 2 cores). SYNTHETIC data.

Sections:

* ``sweep`` — one campaign of :data:`BENCH_RUNS` runs (short_test cut to 300 s, SMC and PI
  alternating, fault size and K1 drawn) run three ways: in this process without Dask (the
  runs' own time), on an embedded LocalCluster with 1 and with 2 workers. Reports runs/s of
  each, the 2-worker speed-up, and the overhead per run = (1-worker campaign wall - in-process
  wall) / runs (cluster start, worker imports, scheduling, Parquet writes);
* ``backfill`` — a :data:`BACKFILL_H`-hour SYNTHETIC export (:mod:`hrsg_sweep.synthetic`)
  replayed whole in this process, then back-filled in 1-hour chunks (+10 min warm-up) on 2
  workers: recording hours per wall hour of each, and of the closed-loop harness alone on the
  same length.

Every section also reports the 1-minute load average before and after: on shared cores the wall
figures depend on the other load.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.scenario import load_scenario

BENCH_RUNS = 40
BACKFILL_H = 2.0


def _bench_spec(runs: int) -> Any:
    from hrsg_sweep.spec import parse_sweep_spec  # lazy: startup

    raw = {"name": "bench", "scenario": "short_test", "runs": runs // 2, "master_seed": 1,
           "variants": [{"controller": "smc"}, {"controller": "pi"}],
           "variables": {"size": {"uniform": [0.2, 0.6]}, "k1": {"uniform": [0.97, 1.03]}},
           "set": {"duration_s": 300, "fault.phi": [[0, 0.0], [100, 0.0], [100, "$size"]],
                   "plant_mismatch.K1": "$k1"}}
    return parse_sweep_spec(raw, "(bench)")


def section_sweep(opt: Any = None, runs: int = BENCH_RUNS) -> dict[str, Any]:
    from hrsg_sweep.campaign import run_campaign  # lazy: pyarrow
    from hrsg_sweep.spec import expand_runs  # lazy: startup
    from hrsg_sweep.work import run_one  # lazy: startup

    spec = _bench_spec(runs)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    rows = [run_one(r) for r in expand_runs(spec)]
    inproc = time.perf_counter() - t0
    out: dict[str, Any] = {"runs": spec.n_runs, "in_process_s": inproc,
                           "run_s_mean": sum(r["wall_s"] for r in rows) / len(rows),
                           "in_process_runs_per_s": spec.n_runs / inproc}
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-sweep-") as tmp:
        for w in (1, 2):
            res = run_campaign(spec, Path(tmp) / f"w{w}", workers=w, plots=False,
                               stream=open(os.devnull, "w"))
            out[f"workers_{w}"] = {"wall_s": res.wall_s, "runs_per_s": spec.n_runs / res.wall_s,
                                   "batch_size": res.batch_size, "failed": res.failed}
    out["speedup_2_vs_1"] = out["workers_2"]["runs_per_s"] / out["workers_1"]["runs_per_s"]
    out["overhead_per_run_s"] = (out["workers_1"]["wall_s"] - inproc) / spec.n_runs
    out["loadavg_1min"] = [load0, os.getloadavg()[0]]
    return out


def section_backfill(opt: Any = None, hours: float = BACKFILL_H) -> dict[str, Any]:
    from hrsg_replay.inprocess import replay_inprocess  # lazy: torch
    from hrsg_sweep.backfill import load_units, replay_config, run_backfill  # lazy: torch
    from hrsg_sweep.synthetic import write_export  # lazy: startup

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-backfill-") as tmp:
        csv = write_export(Path(tmp), "bench", duration_s=hours * 3600)
        units = load_units({"bench": [csv]}, Path(tmp) / "tags.yaml")
        cfg = replay_config()
        t0 = time.perf_counter()
        whole = replay_inprocess(units["bench"], cfg)
        whole_s = time.perf_counter() - t0
        doc = run_backfill(units, cfg, Path(tmp) / "out", chunk_s=3600.0, overlap_s=600.0,
                           workers=2, plots=False, stream=open(os.devnull, "w"))
        t0 = time.perf_counter()
        run_closed_loop(load_scenario("short_test", [f"duration_s={hours * 3600}"]), "smc")
        harness_s = time.perf_counter() - t0
    rec_h = whole.simulated_s / 3600
    return {"recording_h": rec_h,
            "replay_in_process_h_per_wall_h": rec_h * 3600 / whole_s,
            "backfill_2_workers_h_per_wall_h": doc["recording_h_per_wall_h"],
            "backfill_wall_s": doc["wall_s"],
            "harness_smc_h_per_wall_h": hours * 3600 / harness_s,
            "loadavg_1min": [load0, os.getloadavg()[0]]}


SECTIONS = {"sweep": section_sweep, "backfill": section_backfill}
