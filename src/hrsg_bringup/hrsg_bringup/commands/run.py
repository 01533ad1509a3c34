"""``hrsg run``: the scenario through the ROS 2 node graph, one process per node.

::

    hrsg run --scenario NAME|FILE --controller smc|pid|pi|smc-oracle|smc-nofault
             [--formulation paper|default] [--mode lockstep|realtime] [--rate R]
             [--record BAG_DIR] [--out DIR] [--set key=value ...] [--timeout S]
             [--domain-id N] [--no-compare] [--no-plots]
             [--respawn NODE,...|all [--respawn-delay S] [--max-respawns N]]

Starts hrsg_plant_sim, hrsg_observer, hrsg_pinn and hrsg_controller as separate processes
(:mod:`hrsg_bringup.orchestrator`), waits until the graph is connected, starts the plant,
builds the trace from the topics, stops everything, prints the metrics table and (with
``--out``) writes the same ``metrics.json``, ``trace.csv`` and figures as ``hrsg sim`` (plus
``run_params.yaml``, the node parameters of the run, and a ``graph`` block in metrics.json).
The PID comparison curves of the figures come from an in-process PID run, as in ``hrsg sim``
(``--no-compare`` skips it).

``--set`` keys starting with a node name set that node's ROS parameter
(``--set hrsg_controller.smc_default.k_kg_s=2``); every other key overrides the scenario
(``--set duration_s=600``).

Exit status: 0 run complete; 1 a node failed, the graph did not connect, or the run stalled /
exceeded ``--timeout`` (the message names the node and shows its last log lines); 2 invalid
configuration (nothing started); 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM. All child
processes are stopped in every case.
"""
from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrsg_bringup.orchestrator import (
    CONTROLLERS,
    FORMULATIONS,
    GraphError,
    GraphRunConfig,
    GraphRunResult,
    Interrupted,
    dump_parameters,
    run_graph,
    split_overrides,
)
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_plant_sim.scenario import list_scenarios
from hrsg_ros import graph as graph

COMMAND = "run"
HELP = "run one scenario through the ROS 2 node graph (one process per node)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True,
                   help=f"scenario file or shipped name ({', '.join(list_scenarios())})")
    p.add_argument("--controller", default="smc", choices=CONTROLLERS)
    p.add_argument("--formulation", default="default", choices=FORMULATIONS,
                   help="paper = equations as printed; default = what we run (default)")
    p.add_argument("--mode", default=names.LOCKSTEP, choices=names.TIMING_MODES,
                   help="lockstep: deterministic, equals hrsg sim (default); realtime: the plant "
                        "is paced by the wall clock at dt_s / rate")
    p.add_argument("--rate", type=float, default=1.0,
                   help="realtime: simulated seconds per wall-clock second (default 1)")
    p.add_argument("--record", type=Path, default=None, metavar="BAG_DIR",
                   help="record every topic into a rosbag2 (MCAP) directory (must not exist)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write metrics.json, trace.csv and the figures here")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override (duration_s=600) or node parameter "
                        "(hrsg_controller.<name>=...); repeatable")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="fail if the run (after start) takes longer than S wall seconds")
    p.add_argument("--connect-timeout", type=float, default=60.0, metavar="S",
                   help="fail if the graph is not connected within S seconds (default 60)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else a free one in 1..101)")
    p.add_argument("--respawn", default="", metavar="NODE[,NODE]",
                   help="realtime: restart these nodes (hrsg_observer, hrsg_pinn, hrsg_controller, "
                        "or 'all') when their process exits (docs/reliability.md)")
    p.add_argument("--respawn-delay", type=float, default=1.0, metavar="S",
                   help="wait S seconds before a respawn (default 1)")
    p.add_argument("--max-respawns", type=int, default=3, metavar="N",
                   help="respawns allowed per node; one more exit fails the run (default 3)")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the in-process PID comparison run of the figures")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")


def _graph_block(res: GraphRunResult, cfg: GraphRunConfig) -> dict[str, Any]:
    return {"runner": "hrsg run (ROS 2 node graph)", "mode": cfg.mode, "rate": cfg.rate,
            "ros_domain_id": res.domain_id, "startup_s": res.startup_s,
            "received": res.received, "plant": res.plant_stats}


def write_outputs(res: GraphRunResult, cfg: GraphRunConfig, out: Path, compare: bool,
                  plots: bool) -> dict[str, Any]:
    """metrics.json, trace.csv, run_params.yaml and the figures (as hrsg sim), atomically."""
    from hrsg_bringup.commands.sim import COMPARISON_CONTROLLER, COMPARISON_DIR, _write_run
    from hrsg_core.metrics import metrics_document, write_metrics_json
    from hrsg_core.rundir import atomic_run_dir
    from hrsg_core.trace import write_trace_csv
    from hrsg_harness.closed_loop import ClosedLoop, RunResult
    from hrsg_plant_sim.model import load_model_config

    scenario = res.scenario
    ref: RunResult | None = None
    if compare and cfg.controller != COMPARISON_CONTROLLER:
        ref = ClosedLoop(scenario, COMPARISON_CONTROLLER, cfg.formulation).run()
    with atomic_run_dir(out) as tmp:
        doc = metrics_document(res.metrics, scenario, cfg.controller, cfg.formulation)
        doc["graph"] = _graph_block(res, cfg)
        write_metrics_json(doc, tmp / "metrics.json")
        write_trace_csv(res.trace, tmp / "trace.csv")
        (tmp / "run_params.yaml").write_text(dump_parameters(res.run_params))
        if ref is not None:
            _write_run(ref, tmp / COMPARISON_DIR, cfg.formulation)
        if plots:
            from hrsg_bringup.plots import plot_paper_figures

            plot_paper_figures(
                res.trace, tmp, controller=cfg.controller,
                subtitle=f"scenario {scenario.name}, formulation {cfg.formulation}, ROS graph "
                         f"({cfg.mode})",
                pid_trace=ref.trace if ref is not None else None, warmup_s=scenario.warmup_s,
                u_max_kg_s=load_model_config().valve.u_max_kg_s)
    return doc


def _respawn_nodes(text: str) -> tuple[str, ...]:
    from hrsg_harness.preflight import RESPAWNABLE

    items = [t.strip() for t in text.split(",") if t.strip()]
    return tuple(RESPAWNABLE) if items == ["all"] else tuple(items)


def main(args: argparse.Namespace) -> int:
    err = sys.stderr
    try:
        cfg = GraphRunConfig(scenario=args.scenario, controller=args.controller,
                             formulation=args.formulation, mode=args.mode, rate=args.rate,
                             overrides=tuple(args.overrides), record_dir=args.record,
                             timeout_s=args.timeout, connect_timeout_s=args.connect_timeout,
                             domain_id=args.domain_id,
                             respawn=_respawn_nodes(args.respawn),
                             respawn_delay_s=args.respawn_delay, max_respawns=args.max_respawns)
        split_overrides(cfg.overrides)
    except ConfigError as exc:
        print(f"hrsg run: error: {exc}", file=err)
        return 2
    if args.record is not None and args.record.exists():
        print(f"hrsg run: error: --record {args.record} exists already (a bag is never overwritten)",
              file=err)
        return 2
    if args.out is not None:
        from hrsg_core.rundir import check_out_dir

        problem = check_out_dir(args.out)
        if problem:
            print(f"hrsg run: error: --out {problem}", file=err)
            return 2
    try:
        res = run_graph(cfg)
    except ConfigError as exc:
        print(f"hrsg run: error: {exc}", file=err)
        return 2
    except Interrupted as exc:
        print(f"hrsg run: {exc}", file=err)
        return 128 + exc.signum if exc.signum != signal.SIGINT else 130
    except GraphError as exc:
        print(f"hrsg run: error: {exc}", file=err)
        return 1
    from hrsg_bringup.commands.sim import format_table
    from hrsg_core.metrics import metrics_document

    doc = (write_outputs(res, cfg, args.out, not args.no_compare, not args.no_plots)
           if args.out is not None else metrics_document(res.metrics, res.scenario, cfg.controller,
                                                         cfg.formulation))
    sc = res.scenario
    print(f"scenario {sc.name} ({sc.source}), controller {cfg.controller}, formulation "
          f"{cfg.formulation}, {sc.n_samples} samples of {sc.dt_s:g} s, ROS graph {cfg.mode}"
          + (f" at rate {cfg.rate:g}" if cfg.mode == names.REALTIME else "")
          + " — synthetic data (hrsg_plant_sim)")
    print(format_table({cfg.controller: doc}))
    stats = res.plant_stats
    if cfg.mode == names.REALTIME and "latency_p50_s" in stats:
        print(f"loop latency (measurement published -> command at the plant): "
              f"p50 {1e3 * float(stats['latency_p50_s']):.2f} ms, "
              f"p99 {1e3 * float(stats['latency_p99_s']):.2f} ms; late ticks {stats['late_ticks']}")
    if args.out is not None:
        print(f"wrote {args.out}/metrics.json, trace.csv, run_params.yaml"
              + ("" if args.no_plots else ", *.png"))
    if args.record is not None:
        print(f"recorded {args.record}")
    return 0


def run(argv: Sequence[str]) -> int:
    """``hrsg run`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg run")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
