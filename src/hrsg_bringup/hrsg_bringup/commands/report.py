"""``hrsg report [--out docs/results]``: every scenario x controller x formulation (synthetic).

See :mod:`hrsg_bringup.report` for what is run, written and checked. Exit status: 0, 2 for a
bad configuration found before running, 1 if any run failed (listed in results.md too).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrsg_core.config import ConfigError
from hrsg_core.rundir import check_out_dir
from hrsg_harness.closed_loop import CONTROLLERS, FORMULATIONS

COMMAND = "report"
HELP = ("run every shipped scenario with every controller and formulation (synthetic data); "
        "write results.md, results.json and the figures")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("docs/results"),
                   help="output directory (default docs/results)")
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                   help="only these scenarios (default: all shipped but the test-only ones)")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    p.add_argument("--formulations", nargs="+", default=list(FORMULATIONS), choices=FORMULATIONS)
    p.add_argument("--workers", type=int, default=2, choices=(1, 2),
                   help="worker processes (at most 2)")


def main(args: argparse.Namespace) -> int:
    from hrsg_bringup.report import run_report

    problem = check_out_dir(args.out)
    if problem:
        print(f"hrsg report: error: --out {problem}", file=sys.stderr)
        return 2
    try:
        res = run_report(args.out, scenarios=args.scenarios, controllers=args.controllers,
                         formulations=args.formulations, workers=args.workers,
                         progress=lambda msg: print(msg, flush=True))
    except ConfigError as exc:
        print(f"hrsg report: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/results.md, results.json, figures/ "
          f"({len(res['docs'])} runs, {res['wall_s']:.0f} s) — synthetic data")
    if res["failed"]:
        for f in res["failed"]:
            print(f"hrsg report: run failed: {f['scenario']} {f['controller']} {f['formulation']}:"
                  f" {f['type']}: {f['message']}", file=sys.stderr)
        return 1
    return 0
