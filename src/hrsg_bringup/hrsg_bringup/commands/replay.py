"""``hrsg replay``: a recorded bag through the estimators and the controller, open loop.

::

    hrsg replay BAG [--nodes observer,pinn,controller]
        [--controller smc|pid|pi|pi-ff|pi-ff-ftc|smc-nofault] [--formulation paper|default]
        [--estimator pinn|rls|ekf]
        [--scenario NAME|FILE | --setpoint-c C] [--params FILE]
        [--record OUT] [--out DIR] [--in-process] [--max-samples N] [--shadow] [--check]
        [--domain-id N [--share-domain]] [--timeout S] [--window N] [--no-plots]

Feeds the bag's /hrsg/measurement to the chosen nodes (separate processes, lockstep,
:func:`hrsg_replay.graph_replay.run_replay_graph`; ``--in-process``: the cores directly); nodes
not chosen are fed from the bag's recorded topic. The controller always runs in SHADOW mode.
Prints and (``--out DIR``) writes ``metrics.json``, ``trace.csv`` and the figures
(:data:`hrsg_replay.figures.REPLAY_FIGURES`). ``--check`` exits 1 unless the replayed nodes
reproduce the recorded values exactly (float64), printing the first differences.

Exit status: 0 done; 1 the replay graph failed or ``--check`` found a difference; 2 invalid
arguments or an unreadable source; 130 / 143 interrupted. The options and outputs in full:
docs/method-notes.md, "Command line and tools", ``hrsg_bringup/commands/replay.py``.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrsg_bags.errors import BagError
from hrsg_bringup.commands.run import add_share_domain_argument, graph_failure
from hrsg_bringup.live_option import add_live_argument, live_address
from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.names import FORMULATIONS, REPLAY_CONTROLLERS
from hrsg_core.rundir import add_output_arguments, check_outputs, save_run
from hrsg_replay.plan import ALL_NODES, ReplayConfig, ReplayError, parse_nodes

COMMAND = "replay"
HELP = ("replay a bag's measurements through observer/PINN/controller (open loop, shadow "
        "mode); phi_hat vs phi_true, shadow vs DCS command")


def add_common_arguments(p: argparse.ArgumentParser, csv: bool = False) -> None:
    """Arguments shared by ``hrsg replay`` and (``csv``) ``hrsg replay-csv``."""
    add_plant_argument(p)

    p.add_argument("--nodes", default=",".join(ALL_NODES),
                   help="nodes to run, comma separated, from observer,pinn,controller "
                        + ("(default all; an export has no recorded estimates, so observer and "
                           "pinn must both run)" if csv else
                           "(default all); the others are fed from the recording"))
    p.add_argument("--controller", default="smc", choices=REPLAY_CONTROLLERS,
                   help="controller computing the shadow recommendation (default smc)")
    p.add_argument("--formulation", default="default", choices=FORMULATIONS,
                   help="PINN and controller formulation (default: default)")
    p.add_argument("--estimator", default="pinn", metavar="pinn|rls|ekf",
                   help="fault estimator of the pinn node (default pinn, the paper's online PINN)")
    sp = p.add_mutually_exclusive_group()
    sp.add_argument("--scenario", default=None,
                    help="take the controller's setpoint schedule from this scenario")
    sp.add_argument("--setpoint-c", type=float, default=None,
                    help="constant setpoint for the controller, degC (default: "
                         + ("" if csv else "the bag's scenario, else ")
                         + "setpoint_c of config/plant.yaml)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="ros__parameters file for observer/PINN/controller "
                        "(default config/nodes.yaml)")

    add_output_arguments(p, out_help="write metrics.json, trace.csv and the figures here",
                         record_help="record the replay's topics into a bag directory")
    p.add_argument("--in-process", action="store_true",
                   help="run the cores in this process (no ROS): the reference replay")
    p.add_argument("--max-samples", type=int, default=None, metavar="N",
                   help="replay only the first N valid samples")
    p.add_argument("--shadow", action="store_true",
                   help="shadow mode for the controller (the default and only mode of a replay)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 unless the replayed nodes reproduce the recorded values exactly"
                        + (" (an export records none: always 1)" if csv else ""))
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID, 0..232 (default: $ROS_DOMAIN_ID, else a free one in "
                        "1..101)")

    add_share_domain_argument(p)
    add_live_argument(p)
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="fail if the graph replay takes longer than S wall seconds")
    p.add_argument("--connect-timeout", type=float, default=60.0, metavar="S")
    p.add_argument("--window", type=int, default=16,
                   help="graph: samples the player runs ahead of the slowest node (speed only)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory (rosbag2, MCAP) with /hrsg/measurement")
    add_common_arguments(p)


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}{unit}"
    return f"{v}{unit}"


def summary_lines(doc: dict[str, Any]) -> list[str]:
    """The printed summary of a replay's metrics document."""
    r = doc["replay"]
    lines = [f"replay ({r['runner']}) of {doc['data']}: {doc['n_samples']} samples of "
             f"{doc['dt_s']:g} s, {doc['skipped_samples']} skipped, {len(doc['gaps'])} gaps; "
             f"nodes {','.join(r['nodes'])}"
             + (f" (fed from the recording: {', '.join(r['fed_from_recording'])})"
                if r["fed_from_recording"] else ""),
             f"  wall {_fmt(doc['wall_s'], ' s')}, real-time factor {_fmt(doc['rtf'])}"]
    pt = doc["phi_true"]
    for key, label in (("phi_hat_vs_phi_true", "phi_hat vs phi_true"),
                       ("phi_hat_vs_truth", "phi_hat vs simulator phi")):
        m = doc.get(key)
        if m:
            lines.append(f"  {label}: RMSE {_fmt(m['rmse'])}, bias {_fmt(m['bias'])}, max "
                         f"{_fmt(m['max_abs_err'])} over {m['n_compared']} samples; lag "
                         f"{_fmt(m['lag_s'], ' s')}")
            lines.append("    " + _settling_text(m))
    lines.append(f"  phi_true usable on {100 * pt['frac_usable']:.1f} % of samples "
                 f"(u_cmd >= {pt['u_min_kg_s']:g} kg/s, {pt['smoothing']})")
    if "x2_rmse_c" in doc:
        lines.append(f"  SMO x2 RMSE vs simulator truth: {_fmt(doc['x2_rmse_c'], ' degC')}")
    s = doc.get("shadow")
    if s and s.get("n_compared"):
        lines.append(f"  shadow ({r['controller']}) vs DCS command: mean diff "
                     f"{_fmt(s['mean_diff_kg_s'], ' kg/s')}, max |diff| "
                     f"{_fmt(s['max_abs_diff_kg_s'], ' kg/s')}, corr {_fmt(s['correlation'])}; "
                     f"more spray {100 * s['frac_more_spray']:.1f} %, less "
                     f"{100 * s['frac_less_spray']:.1f} %, same (+-{s['tolerance_kg_s']:g}) "
                     f"{100 * s['frac_same']:.1f} % of the time")
    reg = doc.get("regression")
    if reg:
        if reg["compared"]:
            lines.append("  regression vs recorded estimates: "
                         + (("IDENTICAL (float64)" if reg["identical"] else
                             f"AGREES within the {reg['tolerance']}") + " on "
                            + ", ".join(reg["compared"]) + f"; {reg['largest']}"
                            if reg["agrees"] else f"{reg['n_differences']} DIFFERENCES beyond "
                            f"the {reg['tolerance']}, first: "
                            + "; ".join(reg["first_differences"][:2])))
        for topic, why in reg.get("not_compared", {}).items():
            lines.append(f"  not compared with the recording: {topic} ({why})")
    return lines


def _settling_text(m: dict[str, Any]) -> str:
    """What ``time_to_within`` found, and where phi_hat ends (the two can disagree)."""
    tol, hold = m["tol"], m["hold_s"]
    if m["status"] == "no_event":
        head = f"no event (the reference never left its start by more than {tol:g})"
    elif m["status"] == "within":
        head = (f"event at {_fmt(m['t_event_s'], ' s')}; first held within {tol:g} for "
                f"{hold:g} s from {_fmt(m['time_to_within_s'], ' s')} after it (once; it may "
                "leave the band again)")
    else:
        head = (f"event at {_fmt(m['t_event_s'], ' s')}; never held within {tol:g} for "
                f"{hold:g} s")
    if m.get("end_mean_err") is None:
        return head
    return (f"{head}; at the end (last {m['end_window_s']:g} s) phi_hat - reference = "
            f"{m['end_mean_err']:+.3f} mean, {m['end_max_abs_err']:.3f} max |.|: "
            + ("within" if m["within_at_end"] else "NOT within") + f" {tol:g}")


def run_replay_command(args: argparse.Namespace, spec: str, prog: str,
                       tags: Path | None = None, dt_s: float | None = None) -> int:
    """The shared body of ``hrsg replay`` / ``hrsg replay-csv`` (``tags``, ``dt_s``: the CSV's
    tag map and resample period); returns the exit status."""
    from hrsg_replay.analysis import replay_metrics  # lazy: torch
    from hrsg_replay.graph_replay import run_replay_graph  # lazy: torch
    from hrsg_replay.inprocess import replay_inprocess  # lazy: torch
    from hrsg_replay.outputs import write_replay_bag, write_replay_outputs  # lazy: torch
    from hrsg_replay.regression import compare_with_recording  # lazy: torch

    err = sys.stderr
    if apply_plant_argument(args, prog):
        return 2
    try:
        cfg = ReplayConfig(nodes=parse_nodes(args.nodes), controller=args.controller,
                              formulation=args.formulation, estimator=args.estimator,
                              scenario=args.scenario,
                              setpoint_c=args.setpoint_c, params_file=args.params)
        from hrsg_pinn.estimators import load_peer_config  # lazy: torch

        load_peer_config()           # config/estimators.yaml, read by the estimator
        if args.max_samples is not None and args.max_samples < 1:
            raise ConfigError("--max-samples", str(args.max_samples), "must be >= 1")
        from hrsg_harness.preflight import check_graph_options  # lazy: startup

        args.domain_id = check_graph_options(args.domain_id, args.timeout, args.connect_timeout)
        check_outputs(out=args.out, record=args.record, force=args.force)
        if args.live is not None and args.in_process:
            raise ConfigError("--live", args.live, "serves the ROS graph's topics; --in-process "
                              "runs no graph (drop one of the two)")

        live = live_address(args, prog)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    try:
        if args.in_process:
            from hrsg_replay.bag_source import open_source  # lazy: rclpy

            source = open_source(spec, tags=tags, dt_s=dt_s, max_samples=args.max_samples)
            result = replay_inprocess(source, cfg, timed=True)
            if args.record is not None:
                write_replay_bag(result, args.record)
        else:
            from hrsg_ros.session import GraphError  # lazy: rclpy

            try:
                result = run_replay_graph(spec, cfg, tags=tags, dt_s=dt_s,
                                          max_samples=args.max_samples,
                                             record_dir=args.record, domain_id=args.domain_id,
                                             share_domain=args.share_domain,
                                             connect_timeout_s=args.connect_timeout,
                                             timeout_s=args.timeout, window=args.window,
                                             live=live)
            except GraphError as exc:
                return graph_failure(prog, exc)
    except (ConfigError, BagError, ReplayError, OSError) as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    comparison = compare_with_recording(result)
    if args.out is not None:
        args.out, doc = save_run(args.out, lambda d: write_replay_outputs(
            result, d, plots=not args.no_plots, comparison=comparison), force=args.force,
            warn=lambda line: print(f"{prog}: {line}", file=err))
    else:
        doc = replay_metrics(result, comparison=comparison)
    for line in summary_lines(doc):
        print(line)
    if args.out is not None:
        print(f"wrote {args.out}/metrics.json, trace.csv" + ("" if args.no_plots else ", *.png"))
    if args.record is not None:
        print(f"recorded {args.record}")
    if args.check:
        if not comparison.compared:
            print(f"{prog}: --check: {comparison.message}", file=err)
            return 1
        if not comparison.agrees:
            print(comparison.message, file=err)
            return 1
        print(f"check: {comparison.message}")
    return 0


def main(args: argparse.Namespace) -> int:
    if not args.bag.is_dir():
        print(f"hrsg replay: error: {args.bag} is not a bag directory", file=sys.stderr)
        return 2
    return run_replay_command(args, f"bag:{args.bag}", "hrsg replay")


def run(argv: Sequence[str]) -> int:
    """``hrsg replay`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg replay")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
