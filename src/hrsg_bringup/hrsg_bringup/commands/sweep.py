"""``hrsg sweep``: a Monte-Carlo robustness campaign on Dask (synthetic data).

::

    hrsg sweep SPEC.yaml --out DIR [--scheduler tcp://HOST:8786] [--workers N] [--resume]
               [--no-plots]

Runs every run of the spec (:mod:`hrsg_sweep.spec`: variants x grid cells x draws, seeded from
``master_seed``) through the in-process harness on an embedded Dask LocalCluster on 127.0.0.1
(``--workers`` processes, default one per CPU) or on the cluster at ``--scheduler``. Rows are
written to ``DIR/results/*.parquet`` as tasks finish (``--resume`` continues an interrupted
campaign in the same DIR); a progress bar goes to stderr; at the end ``DIR/summary.md``,
``summary.json`` and the figures (:mod:`hrsg_sweep.summary`), with an ``hrsg sim`` command per
worst case.

The spec is validated before anything starts (unknown key, empty range, a variable's extreme
value outside a scenario or node parameter range): ``hrsg sweep: error: <file>: <key>: <problem>``
and exit 2. Exit status: 0 campaign complete and verdict PASS (or no limits in the spec);
1 verdict FAIL; 2 invalid input; 130 interrupted (the rows stored so far stay; ``--resume``).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hrsg_core.config import ConfigError

COMMAND = "sweep"
HELP = "Monte-Carlo campaign over a sweep spec on Dask (synthetic data): results, summary, verdict"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", type=Path, help="sweep spec (e.g. config/sweeps/mc_short.yaml)")
    p.add_argument("--out", required=True, type=Path, help="campaign directory")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="use the Dask cluster at tcp://HOST:8786 (default: an embedded "
                        "LocalCluster on 127.0.0.1)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: one per CPU)")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign stored in --out (same spec): skip stored runs")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")


def main(args: argparse.Namespace) -> int:
    from hrsg_sweep.campaign import run_campaign  # lazy: pyarrow
    from hrsg_sweep.engine import Engine  # lazy: startup
    from hrsg_sweep.spec import load_sweep_spec, validate_runs  # lazy: startup

    prog = "hrsg sweep"
    try:
        Engine(args.scheduler, args.workers)          # checks the options, starts nothing
        spec = load_sweep_spec(args.spec)
        n = validate_runs(spec)
        print(f"{prog}: spec {spec.source}: {spec.n_runs} runs "
              f"({spec.n_cells} cells x {spec.runs} draws x {len(spec.variants)} variants); "
              f"{n} extreme-value runs checked", file=sys.stderr)
        res = run_campaign(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                           resume=args.resume, plots=not args.no_plots)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    v = res.summary["verdict"]
    print(f"{res.total} runs ({res.skipped} stored before, {res.ran} run now, {res.failed} "
          f"failed now) in {res.wall_s:.1f} s on {res.engine}")
    for c in v["checks"]:
        print(f"  {'pass' if c['pass'] else 'FAIL'}  {c['variant']}: {c['limit']} — "
              f"{100 * c['fraction']:.1f} % of {c['runs']} runs")
    print(f"verdict: {('PASS' if v['pass'] else 'FAIL') if v['limits_given'] else 'no limits'}; "
          f"wrote {args.out}/summary.md, summary.json, results/")
    return 0 if v["pass"] or not v["limits_given"] else 1


def run(argv: Sequence[str]) -> int:
    """``hrsg sweep`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg sweep")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
