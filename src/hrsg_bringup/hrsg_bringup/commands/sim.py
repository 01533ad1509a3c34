"""``hrsg sim``: one scenario, in-process closed loop, synthetic data.

::

    hrsg sim --scenario NAME|FILE --controller smc|pid|pi|smc-oracle|smc-nofault
             [--formulation paper|default] [--set key=value ...] [--params FILE]
             [--no-compare] [--no-plots] --out DIR

Writes ``DIR/metrics.json``, ``DIR/trace.csv`` and the six figures (:mod:`hrsg_bringup.plots`);
unless ``--no-compare`` (or the controller is ``pid`` itself) it also runs the plant's PID on the
same scenario for the paper's comparison figures and writes that run to ``DIR/comparison_pid/``
(its own metrics.json and trace.csv). Prints a short metrics table.

Every input is validated before anything is written: a bad scenario, ``--set`` override, node
parameter file or plant config prints ``hrsg sim: error: <file>: <key>: <problem, allowed
range>`` and exits 2 with nothing written to DIR. Outputs go to a temp dir renamed into place
at the end (:mod:`hrsg_core.rundir`).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError
from hrsg_core.metrics import metrics_document, write_metrics_json
from hrsg_core.rundir import atomic_run_dir, check_out_dir
from hrsg_core.trace import write_trace_csv
from hrsg_harness.closed_loop import (
    CONTROLLERS,
    FORMULATIONS,
    ClosedLoop,
    RunResult,
    load_node_params,
)
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import list_scenarios, load_scenario

COMMAND = "sim"
HELP = "run one scenario in-process (synthetic data): metrics.json, trace.csv, plots"

COMPARISON_CONTROLLER = "pid"
COMPARISON_DIR = "comparison_pid"

#: Rows of the printed table: (metric key, label).
TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ("iae_c_s", "IAE, degC*s"),
    ("max_abs_err_c", "max |x1 - ref|, degC"),
    ("frac_within_1c", "within +-1 degC"),
    ("overshoot_c", "overshoot, degC"),
    ("valve_travel_kg_s", "valve travel, kg/s"),
    ("spray_kg", "spray, kg"),
    ("phi_rmse", "phi RMSE"),
    ("phi_converge_s", "phi convergence, s"),
    ("x2_rmse_c", "x2 RMSE, degC"),
    ("rtf", "real-time factor"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True,
                   help=f"scenario file or shipped name ({', '.join(list_scenarios())})")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--formulation", default="default", choices=FORMULATIONS,
                   help="paper = equations as printed; default = what we run (default)")
    p.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[],
                   metavar="KEY=VALUE",
                   help="override scenario keys (dotted, YAML values), e.g. --set seed=3 "
                        "fault.phi='[[0,0],[200,0],[200,0.4]]'; repeatable")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="ros__parameters file for observer/PINN/controller (default config/nodes.yaml)")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the PID comparison run (the figures then show this controller only)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    p.add_argument("--out", required=True, type=Path, help="output directory")


def format_table(columns: Mapping[str, Mapping[str, Any]]) -> str:
    """Plain-text table: one row per metric, one column per run label."""
    labels = list(columns)
    width = max(len(lbl) for _, lbl in TABLE_ROWS)
    colw = max(12, *(len(c) for c in labels))

    def fmt(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = [" " * width + "  " + "  ".join(c.rjust(colw) for c in labels)]
    for key, lbl in TABLE_ROWS:
        lines.append(lbl.ljust(width) + "  " + "  ".join(
            fmt(columns[c].get(key)).rjust(colw) for c in labels))
    return "\n".join(lines)


def _write_run(result: RunResult, out: Path, formulation: str) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(result.metrics, result.scenario, result.controller, formulation)
    write_metrics_json(doc, out / "metrics.json")
    write_trace_csv(result.trace, out / "trace.csv")
    return doc


def main(args: argparse.Namespace) -> int:
    err = sys.stderr
    try:
        scenario = load_scenario(args.scenario, list(args.overrides))
        model_cfg = load_model_config()
        node_params = load_node_params(args.params)
        loop = ClosedLoop(scenario, args.controller, args.formulation, model_cfg=model_cfg,
                          node_params=node_params, node_params_file=args.params)
        compare = None
        if not args.no_compare and args.controller != COMPARISON_CONTROLLER:
            compare = ClosedLoop(scenario, COMPARISON_CONTROLLER, args.formulation,
                                 model_cfg=model_cfg, node_params=node_params,
                                 node_params_file=args.params)
    except ConfigError as exc:
        print(f"hrsg sim: error: {exc}", file=err)
        return 2
    problem = check_out_dir(args.out)
    if problem:
        print(f"hrsg sim: error: --out {problem}", file=err)
        return 2

    result = loop.run()
    ref = compare.run() if compare is not None else None
    with atomic_run_dir(args.out) as tmp:
        doc = _write_run(result, tmp, args.formulation)
        if ref is not None:
            doc_ref = _write_run(ref, tmp / COMPARISON_DIR, args.formulation)
        if not args.no_plots:
            from hrsg_bringup.plots import plot_paper_figures

            plot_paper_figures(
                result.trace, tmp, controller=args.controller,
                subtitle=f"scenario {scenario.name}, formulation {args.formulation}",
                pid_trace=ref.trace if ref is not None else None, warmup_s=scenario.warmup_s,
                u_max_kg_s=model_cfg.valve.u_max_kg_s)
    cols = {args.controller: doc}
    if ref is not None:
        cols[COMPARISON_CONTROLLER] = doc_ref
    print(f"scenario {scenario.name} ({scenario.source}), formulation {args.formulation}, "
          f"{scenario.n_samples} samples of {scenario.dt_s:g} s — synthetic data (hrsg_plant_sim)")
    print(format_table(cols))
    print(f"wrote {args.out}/metrics.json, trace.csv"
          + ("" if args.no_plots else ", *.png")
          + (f", {COMPARISON_DIR}/" if ref is not None else ""))
    return 0


def run(argv: Sequence[str]) -> int:
    """``hrsg sim`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg sim")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
