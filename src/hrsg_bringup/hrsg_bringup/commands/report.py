"""``hrsg report [--out docs/results]``: every scenario x controller x formulation (synthetic).

See :mod:`hrsg_bringup.report` for what is run, written and checked. The output directory is
checked before anything runs (:func:`hrsg_core.rundir.check_out_dir`: a non-empty one only with
``--force``) and written atomically at the end. Exit status: 0, 2 for a bad configuration or
output directory found before running, 1 if any run failed (listed in results.md too).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrsg_core.config import ConfigError
from hrsg_core.rundir import add_output_arguments, check_out_dir, save_run
from hrsg_harness.closed_loop import CONTROLLERS, FORMULATIONS

COMMAND = "report"
HELP = ("run every shipped scenario with every controller and formulation (synthetic data); "
        "write results.md, results.json and the figures")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_output_arguments(p, out_help="output directory (default docs/results)",
                         out_default=Path("docs/results"))
    p.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                   help="only these scenarios (default: all shipped but the test-only ones)")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    p.add_argument("--formulations", nargs="+", default=list(FORMULATIONS), choices=FORMULATIONS)
    p.add_argument("--workers", type=int, default=2, choices=(1, 2),
                   help="worker processes (at most 2)")


def main(args: argparse.Namespace) -> int:
    from hrsg_bringup.report import compute_report, write_report  # lazy: startup

    err = sys.stderr
    try:
        check_out_dir(args.out, force=args.force)
        res = compute_report(scenarios=args.scenarios, controllers=args.controllers,
                             formulations=args.formulations, workers=args.workers,
                             progress=lambda msg: print(msg, flush=True))
    except ConfigError as exc:
        print(f"hrsg report: error: {exc}", file=err)
        return 2
    where, figures = save_run(args.out, lambda d: write_report(res, d), force=args.force,
                              warn=lambda line: print(f"hrsg report: {line}", file=err))
    print(f"wrote {where}/results.md, results.json"
          + (f", figures/ ({len(figures)} figures of {res['plots_for']})" if figures else
             " (no figures: they show the default scenario, which was not run)")
          + f" ({len(res['docs'])} runs, {res['wall_s']:.0f} s) — synthetic data")
    if res["failed"]:
        for f in res["failed"]:
            print(f"hrsg report: run failed: {f['scenario']} {f['controller']} {f['formulation']}:"
                  f" {f['type']}: {f['message']}", file=err)
        return 1
    return 0
