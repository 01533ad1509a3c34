"""``hrsg run``: the scenario through the ROS 2 node graph, one process per node.

::

    hrsg run --scenario NAME|FILE --controller smc|pid|pi|pi-ff|pi-ff-ftc|smc-oracle|smc-nofault
             [--formulation paper|default] [--estimator pinn|rls|ekf]
             [--mode lockstep|realtime] [--rate R] [--record BAG_DIR] [--out DIR] [--diagnosis]
             [--set key=value ...] [--timeout S] [--live [HOST:]PORT]
             [--domain-id N [--share-domain]] [--no-compare] [--no-plots]
             [--respawn NODE,...|all | --no-respawn] [--respawn-delay S] [--max-respawns N]

Starts hrsg_plant_sim, hrsg_observer, hrsg_pinn and hrsg_controller as separate processes
(:mod:`hrsg_bringup.orchestrator`), runs the plant, prints the metrics table and (with ``--out``)
writes the same ``metrics.json``, ``trace.csv`` and figures as ``hrsg sim`` (plus
``run_params.yaml`` and a ``graph`` block in metrics.json). Everything is checked before any
process starts.

Exit status: 0 run complete; 1 a node failed, the graph did not connect, or the run stalled /
exceeded ``--timeout`` (the message names the node and shows its last log lines); 2 invalid
configuration (nothing started); 3 the run completed but is invalid (late ticks / missed
commands); 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM. All child processes are stopped
in every case. The options in full: docs/method-notes.md, "Command line and tools",
``hrsg_bringup/commands/run.py``.
"""
from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrsg_bringup.commands.sim import COMPARISON_CONTROLLER, COMPARISON_DIR, format_table, write_run
from hrsg_bringup.live_option import add_live_argument, live_address
from hrsg_bringup.orchestrator import (
    CONTROLLERS,
    FORMULATIONS,
    GraphRunConfig,
    GraphRunResult,
    run_graph,
    split_overrides,
)
from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.metrics import metrics_document, write_metrics_json
from hrsg_core.metrics import run_validity as judge
from hrsg_core.rundir import add_output_arguments, check_outputs, estimate_run_bytes, save_run
from hrsg_core.trace import write_trace_csv
from hrsg_harness.closed_loop import ClosedLoop, RunResult
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import list_scenarios
from hrsg_ros.session import GraphError, Interrupted, dump_parameters

COMMAND = "run"
HELP = "run one scenario through the ROS 2 node graph (one process per node)"


EPILOG = ("exit status: 0 run complete and valid; 1 a node failed, the graph did not connect, or "
          "the run stalled / exceeded --timeout; 2 invalid configuration, environment or output "
          "path (nothing started); 3 the run completed but is invalid: more late ticks or missed "
          "commands than config/graph.yaml (hrsg_orchestrator.validity) allows (written with "
          '"valid": false); 130 / 143 interrupted by SIGINT / SIGTERM')



def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = EPILOG

    add_plant_argument(p)
    p.add_argument("--scenario", required=True,
                   help=f"scenario file or shipped name ({', '.join(list_scenarios())})")
    p.add_argument("--controller", default="smc", choices=CONTROLLERS)
    p.add_argument("--formulation", default="default", choices=FORMULATIONS,
                   help="paper = equations as printed; default = what we run (default)")
    p.add_argument("--estimator", default=names.ESTIMATORS[0], metavar="|".join(names.ESTIMATORS),
                   help="fault estimator (default pinn, the paper's online PINN)")
    p.add_argument("--mode", default=names.LOCKSTEP, choices=names.TIMING_MODES,
                   help="lockstep: deterministic, equals hrsg sim (default); realtime: the plant "
                        "is paced by the wall clock at dt_s / rate")
    p.add_argument("--rate", type=float, default=1.0,
                   help="realtime: simulated seconds per wall-clock second (default 1)")
    add_output_arguments(p, out_help="write metrics.json, trace.csv and the figures here",
                         record_help="record every topic into a rosbag2 (MCAP) directory")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override (duration_s=600) or node parameter "
                        "(hrsg_controller.<name>=...); repeatable")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="fail if the run (after start) takes longer than S wall seconds")
    p.add_argument("--connect-timeout", type=float, default=60.0, metavar="S",
                   help="fail if the graph is not connected within S seconds (default 60)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID, 0..232 (default: $ROS_DOMAIN_ID, else a free one in "
                        "1..101)")
    add_share_domain_argument(p)
    p.add_argument("--respawn", default=None, metavar="NODE[,NODE]",
                   help="realtime: restart these nodes (hrsg_observer, hrsg_pinn, hrsg_controller, "
                        "or 'all') when their process exits (default in realtime: all; "
                        "docs/reliability.md)")
    p.add_argument("--no-respawn", action="store_true",
                   help="realtime: a node that exits fails the run (no restart)")
    p.add_argument("--respawn-delay", type=float, default=1.0, metavar="S",
                   help="wait S seconds before a respawn (default 1)")
    p.add_argument("--max-respawns", type=int, default=3, metavar="N",
                   help="respawns allowed per node; one more exit fails the run (default 3)")
    p.add_argument("--diagnosis", action="store_true",
                   help="also run the valve diagnosis node (beyond the paper): ValveHealth, "
                        "the observer takes its leak estimate")
    add_live_argument(p)
    p.add_argument("--no-compare", action="store_true",
                   help="skip the in-process PID comparison run of the figures")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")


def add_share_domain_argument(p: argparse.ArgumentParser) -> None:
    """``--share-domain`` (``hrsg run``, ``hrsg replay``): docs/graph.md, Isolation."""
    p.add_argument("--share-domain", action="store_true",
                   help="run beside other hrsg graphs on the same ROS_DOMAIN_ID, every node in "
                        "a namespace of its own (/hrsg_run_<id>); without it a domain where "
                        "another hrsg run or graph is live is refused (exit 2)")


def _graph_block(res: GraphRunResult, cfg: GraphRunConfig) -> dict[str, Any]:
    block: dict[str, Any] = {
        "runner": "hrsg run (ROS 2 node graph)", "mode": cfg.mode, "rate": cfg.rate,
        "ros_domain_id": res.domain_id, "startup_s": res.startup_s, "received": res.received,
        "plant": res.plant_stats}
    if res.valve_health is not None:
        block["valve_health"] = res.valve_health
    return block


def write_outputs(res: GraphRunResult, cfg: GraphRunConfig, out: Path, compare: bool,
                  plots: bool, *, force: bool = False,
                  validity: tuple[bool, str | None] = (True, None)) -> tuple[Path, dict[str, Any]]:
    """metrics.json, trace.csv, run_params.yaml and the figures (as hrsg sim), atomically
    (:func:`hrsg_core.rundir.save_run`); returns (the directory written, the document)."""
    scenario = res.scenario
    ref: RunResult | None = None
    if compare and cfg.controller != COMPARISON_CONTROLLER:
        ref = ClosedLoop(scenario, COMPARISON_CONTROLLER, cfg.formulation,
                         estimator=cfg.estimator).run()

    def write(tmp: Path) -> dict[str, Any]:
        doc = metrics_document(res.metrics, scenario, cfg.controller, cfg.formulation,
                               valid=validity[0], invalid_reason=validity[1])
        doc["graph"] = _graph_block(res, cfg)
        write_metrics_json(doc, tmp / "metrics.json")
        write_trace_csv(res.trace, tmp / "trace.csv")
        (tmp / "run_params.yaml").write_text(dump_parameters(res.run_params))
        if ref is not None:
            write_run(ref, tmp / COMPARISON_DIR, cfg.formulation)
        if plots:
            from hrsg_bringup.plots import plot_paper_figures  # lazy: matplotlib

            plot_paper_figures(
                res.trace, tmp, controller=cfg.controller,
                subtitle=f"scenario {scenario.name}, formulation {cfg.formulation}, ROS graph "
                         f"({cfg.mode})",
                pid_trace=ref.trace if ref is not None else None, warmup_s=scenario.warmup_s,
                u_max_kg_s=load_model_config().valve.u_max_kg_s)
        return doc

    return save_run(out, write, force=force,
                    warn=lambda line: print(f"hrsg run: {line}", file=sys.stderr))


def run_validity(res: GraphRunResult) -> tuple[bool, str | None]:
    """``(valid, invalid_reason)`` of a graph run against config/graph.yaml's limits."""
    from hrsg_harness.preflight import load_validity_limits  # lazy: startup

    limits = load_validity_limits()
    st = res.plant_stats
    n = res.scenario.n_samples
    return judge(n, int(st.get("late_ticks", 0)), int(st.get("commands", n)),
                 max_late_tick_share=limits.max_late_tick_share,
                 max_missed_command_share=limits.max_missed_command_share)


def graph_failure(prog: str, exc: GraphError) -> int:
    """Print why a graph run failed on stderr; returns the exit status (130 / 128 + signal when
    interrupted, else 1)."""
    if isinstance(exc, Interrupted):
        print(f"{prog}: {exc}", file=sys.stderr)
        return 128 + exc.signum if exc.signum != signal.SIGINT else 130
    print(f"{prog}: error: {exc}", file=sys.stderr)
    return 1


def respawn_nodes(args: argparse.Namespace) -> tuple[str, ...]:
    """The nodes to respawn: ``--respawn`` as given, none with ``--no-respawn`` or in lockstep,
    else (realtime) every respawnable node. Raises ConfigError for both options at once."""
    from hrsg_harness.preflight import RESPAWNABLE  # lazy: startup

    if args.no_respawn:
        if args.respawn is not None:
            raise ConfigError("--no-respawn", "--respawn " + args.respawn,
                              "give either --respawn NODE,... or --no-respawn")
        return ()
    if args.respawn is None:
        return tuple(RESPAWNABLE) if args.mode == "realtime" else ()
    items = [t.strip() for t in args.respawn.split(",") if t.strip()]
    return tuple(RESPAWNABLE) if items == ["all"] else tuple(items)


def main(args: argparse.Namespace) -> int:
    from hrsg_harness.preflight import check_graph_options, load_validity_limits  # lazy: startup
    from hrsg_pinn.estimators import load_peer_config  # lazy: torch

    err = sys.stderr
    if apply_plant_argument(args, "hrsg run"):
        return 2
    try:
        domain_id = check_graph_options(args.domain_id, args.timeout, args.connect_timeout)
        live = live_address(args, "hrsg run")
        cfg = GraphRunConfig(scenario=args.scenario, controller=args.controller,
                             formulation=args.formulation, estimator=args.estimator,
                             mode=args.mode, rate=args.rate,
                             overrides=tuple(args.overrides), record_dir=args.record,
                             timeout_s=args.timeout, connect_timeout_s=args.connect_timeout,
                             domain_id=domain_id, share_domain=args.share_domain,
                             respawn=respawn_nodes(args),
                             respawn_delay_s=args.respawn_delay, max_respawns=args.max_respawns,
                             diagnosis=args.diagnosis, live=live)
        split_overrides(cfg.overrides)
        load_peer_config()           # config/estimators.yaml, read by the estimator node
        load_validity_limits()
        check_outputs(out=args.out, record=args.record, force=args.force,
                      need_bytes=estimate_run_bytes(0, 2))
        res = run_graph(cfg)
    except ConfigError as exc:
        print(f"hrsg run: error: {exc}", file=err)
        return 2
    except GraphError as exc:
        return graph_failure("hrsg run", exc)

    valid, reason = run_validity(res)
    where = args.out
    if args.out is not None:
        where, doc = write_outputs(res, cfg, args.out, not args.no_compare, not args.no_plots,
                                   force=args.force, validity=(valid, reason))
    else:
        doc = metrics_document(res.metrics, res.scenario, cfg.controller, cfg.formulation,
                               valid=valid, invalid_reason=reason)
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
    vh = res.valve_health
    if vh is not None:
        print(f"valve health at sample {vh['sample_index']}: {vh['fault_class']} "
              f"({vh['level_name']}, confidence {vh['class_confidence']:.2f}): {vh['message']}")
    if where is not None:
        print(f"wrote {where}/metrics.json, trace.csv, run_params.yaml"
              + ("" if args.no_plots else ", *.png"))
    if args.record is not None:
        print(f"recorded {args.record}")
    if not valid:
        print(f"hrsg run: error: invalid run: {reason} (exit 3)", file=err)
        return 3
    return 0


def run(argv: Sequence[str]) -> int:
    """``hrsg run`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg run")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
