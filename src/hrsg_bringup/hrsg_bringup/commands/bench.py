"""``hrsg bench``: benchmark figures as JSON on stdout.

Sections, in order. By default only the fast in-process ones (:data:`SECTIONS`) run; the
optional groups are opt-in (``--graph``, ``--replay``, ``--long-run``, ``--sweep``, ``--dcs``,
or name them in ``--sections``)::

    hrsg bench                      # environment, components, harness
    hrsg bench --graph --replay     # ... plus graph_lockstep, graph_realtime, replay
    hrsg bench --sections harness graph_lockstep

Default sections: ``environment``, ``components`` (per-sample step time of each core, p50 /
p99 / mean in microseconds), ``harness`` (wall time and real-time factor). Opt-in: ``--graph``
(:mod:`hrsg_dev.bench_graph`), ``--replay`` (:mod:`hrsg_dev.bench_replay`), ``--long-run``
(:mod:`hrsg_dev.bench_long_run`), ``--sweep`` (:mod:`hrsg_sweep.bench`), ``--dcs``
(:mod:`hrsg_virtual_dcs.bench`).

Adding a section: put ``name -> callable(BenchOptions) -> dict`` into :data:`SECTIONS` (runs by
default), or ship a module listed in :data:`SECTION_MODULES` exporting ``SECTIONS: dict[str,
callable]`` (loaded if the module exists; opt-in through the flag named there).
What each section measures: docs/method-notes.md, "Command line and tools",
``hrsg_bringup/commands/bench.py``.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_core.config import ConfigError
from hrsg_core.metrics import json_safe
from hrsg_harness.closed_loop import (
    CONTROLLERS,
    FORMULATIONS,
    ClosedLoop,
    limit_torch_threads,
    percentiles_us,
)
from hrsg_plant_sim.scenario import DEFAULT_SCENARIO, load_scenario

COMMAND = "bench"
HELP = "print benchmark figures as JSON (component step times, harness real-time factor)"


@dataclass(frozen=True)
class BenchOptions:
    """What a section may read: the scenario (name or path), controller and formulation."""

    scenario: str = DEFAULT_SCENARIO
    controller: str = "smc"
    formulation: str = "default"
    torch_threads: int | None = 1


def section_environment(opt: BenchOptions) -> dict[str, Any]:
    import torch  # lazy: torch

    limit_torch_threads(opt.torch_threads)
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpu_count": os.cpu_count(), "numpy": np.__version__, "torch": torch.__version__,
            "torch_threads": torch.get_num_threads()}


def section_components(opt: BenchOptions) -> dict[str, Any]:
    """Per-component step times over one timed run (module docstring)."""
    sc = load_scenario(opt.scenario)
    res = ClosedLoop(sc, opt.controller, opt.formulation,
                     torch_threads=opt.torch_threads).run(timed=True)
    t = res.timings_ns
    assert t is not None
    learn = res.trace["learning_active"]
    return {
        "scenario": sc.name, "controller": opt.controller, "formulation": opt.formulation,
        "n_samples": sc.n_samples, "dt_s": sc.dt_s,
        "plant_us": percentiles_us(t["plant"]),
        "smo_us": percentiles_us(t["smo"]),
        "pinn_us": percentiles_us(t["pinn"]),
        "pinn_update_us": percentiles_us(t["pinn"][learn]),
        "pinn_hold_us": percentiles_us(t["pinn"][~learn]),
        "controller_us": percentiles_us(t["controller"]),
        "trace_us": percentiles_us(t["trace"]),
        "timed_wall_s": res.wall_s,
    }


def section_harness(opt: BenchOptions) -> dict[str, Any]:
    """Real-time factor of the plain (un-instrumented) harness."""
    sc = load_scenario(opt.scenario)
    loop = ClosedLoop(sc, opt.controller, opt.formulation, torch_threads=opt.torch_threads)
    cpu0 = time.process_time()
    res = loop.run()
    cpu_s = time.process_time() - cpu0
    sim_s = sc.n_samples * sc.dt_s
    return {"scenario": sc.name, "controller": opt.controller, "formulation": opt.formulation,
            "n_samples": sc.n_samples, "dt_s": sc.dt_s, "simulated_s": sim_s,
            "wall_s": res.wall_s, "rtf": res.metrics["rtf"],
            "per_sample_us": 1e6 * res.wall_s / max(1, sc.n_samples),
            "cpu_s": cpu_s, "rtf_cpu": sim_s / cpu_s if cpu_s > 0 else None,
            "load_avg_1min": os.getloadavg()[0]}


#: Registered sections, in output order.
SECTIONS: dict[str, Callable[[BenchOptions], dict[str, Any]]] = {
    "environment": section_environment,
    "components": section_components,
    "harness": section_harness,
}

#: Optional modules contributing sections (each exports ``SECTIONS``), loaded if present, and
#: the ``--FLAG`` that adds their sections to a default run (opt-in).
SECTION_MODULES: dict[str, str] = {"hrsg_dev.bench_graph": "graph",
                                   "hrsg_dev.bench_replay": "replay",
                                   "hrsg_dev.bench_long_run": "long_run",
                                   "hrsg_sweep.bench": "sweep",
                                   "hrsg_virtual_dcs.bench": "dcs"}


def optional_sections() -> dict[str, dict[str, Callable[[BenchOptions], dict[str, Any]]]]:
    """Opt-in flag -> the sections of its module (modules that are not installed: none)."""
    out: dict[str, dict[str, Callable[[BenchOptions], dict[str, Any]]]] = {}
    for name, flag in SECTION_MODULES.items():
        try:
            if importlib.util.find_spec(name) is None:
                continue
        except ModuleNotFoundError:       # its package is not installed
            continue
        out.setdefault(flag, {}).update(importlib.import_module(name).SECTIONS)
    return out


def all_sections() -> dict[str, Callable[[BenchOptions], dict[str, Any]]]:
    """Every section: the default ones, then the opt-in ones."""
    out = dict(SECTIONS)
    for group in optional_sections().values():
        out.update(group)
    return out


def default_sections(flags: Any = ()) -> list[str]:
    """What runs without ``--sections``: :data:`SECTIONS`, plus the groups whose flag is set."""
    chosen = list(SECTIONS)
    for flag, group in optional_sections().items():
        if flag in flags:
            chosen += [s for s in group if s not in chosen]
    return chosen


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sections", nargs="+", default=None, metavar="NAME",
                   help="sections to run (default: " + ", ".join(SECTIONS) + ", plus those of "
                        "--graph / --replay; known: " + ", ".join(all_sections()) + ")")
    p.add_argument("--graph", action="store_true",
                   help="also run the ROS-graph sections (graph_lockstep, graph_realtime: "
                        "node processes, minutes; use unshare -n)")
    p.add_argument("--replay", action="store_true",
                   help="also run the replay section (the 1-hour bag through observer + PINN)")
    p.add_argument("--long-run", action="store_true",
                   help="also run long_run_memory and bag_read_memory: peak memory of hrsg "
                        "sim and of reading a bag, 1 h against 24 h (minutes)")
    p.add_argument("--sweep", action="store_true",
                   help="also run the Dask sections sweep and backfill (hrsg_sweep.bench: "
                        "throughput with 1 and 2 workers, overhead per run; minutes)")
    p.add_argument("--dcs", action="store_true",
                   help="also run dcs_latency: DCS tag change -> RemoteOut written over secured "
                        "OPC UA (hrsg_virtual_dcs.bench; about 2 minutes)")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO,
                   help=f"scenario name or file (default {DEFAULT_SCENARIO})")
    p.add_argument("--controller", default="smc", choices=CONTROLLERS)
    p.add_argument("--formulation", default="default", choices=FORMULATIONS)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch intra-op threads for the runs (default 1, as the harness; "
                        "$HRSG_TORCH_THREADS overrides)")


def main(args: argparse.Namespace) -> int:
    sections = all_sections()
    flags = {f for f in ("graph", "replay", "long_run", "sweep", "dcs") if getattr(args, f, False)}
    chosen = list(args.sections) if args.sections else default_sections(flags)
    if args.sections:
        chosen += [s for s in default_sections(flags) if s not in chosen and s not in SECTIONS]
    unknown = [s for s in chosen if s not in sections]
    if unknown:
        print(f"hrsg bench: error: unknown section {unknown[0]!r} (known: {', '.join(sections)})",
              file=sys.stderr)
        return 2
    opt = BenchOptions(scenario=args.scenario, controller=args.controller,
                       formulation=args.formulation, torch_threads=max(1, args.torch_threads))
    try:
        load_scenario(opt.scenario)
        out = {name: sections[name](opt) for name in chosen}
    except ConfigError as exc:
        print(f"hrsg bench: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(json_safe({"data": "synthetic (hrsg_plant_sim)", **out}), indent=2,
                     allow_nan=False))
    return 0
