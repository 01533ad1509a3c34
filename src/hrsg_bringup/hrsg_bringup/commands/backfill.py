"""``hrsg backfill``: historian exports of several units / months through the estimators on Dask.

::

    hrsg backfill [UNIT=]CSV ... --out DIR [--tags config/dcs_tags.yaml] [--chunk-h H]
                  [--overlap-min M] [--controller smc|pid|pi|pi-ff|pi-ff-ftc|smc-nofault]
                  [--formulation paper|default] [--setpoint-c C] [--params FILE]
                  [--scheduler tcp://HOST:8786] [--workers N] [--plant FILE] [--no-plots]

Each unit's exports (:mod:`hrsg_sweep.backfill`: ``UNIT=PATH``, or the file stem names the
unit) are joined on one time axis, cut into chunks of ``--chunk-h`` hours each replayed with
``--overlap-min`` minutes of warm-up before it, through the observer, the PINN and the
controller in shadow mode, in parallel on an embedded Dask LocalCluster on 127.0.0.1 (or on
``--scheduler``), and stitched into ``DIR/<unit>/`` (metrics.json, trace.csv, figures, as
``hrsg replay-csv`` writes them), the valve diagnosis of each unit (``DIR/<unit>/diagnosis/``,
as ``hrsg diagnose`` writes it) and ``DIR/backfill.json``. ``--plant`` gives the units' model
(e.g. the plant.yaml of ``hrsg identify``) instead of config/plant.yaml.

Checked before any cluster starts (exit 2, one line, nothing written): the options, ``--out``
(new or empty, writable), unit names (each becomes ``DIR/<unit>/``), the scheduler (it must
accept a connection), the exports and tag map, ``--plant``, ``--params`` and the node
parameters (a dry replay of the first samples). Exit status: 0 every unit written; 1 a unit
failed (the others are written); 2 invalid input, nothing run; 130 interrupted.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.names import FORMULATIONS, REPLAY_CONTROLLERS
from hrsg_core.rundir import check_out_dir

COMMAND = "backfill"
HELP = ("historian CSV exports of several units/months through observer + PINN + shadow "
        "controller in parallel chunks on Dask, stitched per unit")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("csv", nargs="+", metavar="[UNIT=]CSV", help="historian CSV exports")
    p.add_argument("--out", required=True, type=Path, help="output directory (new or empty)")
    p.add_argument("--tags", type=Path, default=None, help="tag map (default config/dcs_tags.yaml)")
    p.add_argument("--chunk-h", type=float, default=6.0,
                   help="recording hours per parallel chunk (default 6)")
    p.add_argument("--overlap-min", type=float, default=30.0,
                   help="warm-up minutes replayed before each chunk and dropped (default 30)")
    p.add_argument("--controller", default="smc", choices=REPLAY_CONTROLLERS,
                   help="shadow controller (default smc)")
    p.add_argument("--formulation", default="default", choices=FORMULATIONS)
    p.add_argument("--setpoint-c", type=float, default=None,
                   help="the shadow controller's constant setpoint, degC (default plant.yaml)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="ros__parameters file for observer/PINN/controller "
                        "(default config/nodes.yaml)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="Dask cluster at tcp://HOST:8786 (default: embedded LocalCluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: one per CPU)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")

    add_plant_argument(p)


def main(args: argparse.Namespace) -> int:
    from hrsg_sweep.backfill import (  # lazy: torch
        load_inputs,
        load_units,
        parse_inputs,
        plan_chunks,
        replay_config,
        run_backfill,
    )
    from hrsg_sweep.engine import Engine, check_scheduler_reachable  # lazy: startup

    prog = "hrsg backfill"
    try:
        Engine(args.scheduler, args.workers)          # checks the options, starts nothing
        check_out_dir(args.out)
        inputs = parse_inputs(args.csv)
        check_scheduler_reachable(args.scheduler)
        if apply_plant_argument(args, prog):
            return 2
        cfg = replay_config(args.controller, args.formulation, args.setpoint_c, args.params)
        chunk_s, overlap_s = args.chunk_h * 3600.0, args.overlap_min * 60.0
        units = load_units(inputs, args.tags)
        for unit, src in units.items():
            plan_chunks(unit, src, chunk_s, overlap_s)
        model_cfg, node_params = load_inputs(cfg, units)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        doc = run_backfill(units, cfg, args.out, chunk_s=chunk_s, overlap_s=overlap_s,
                           scheduler=args.scheduler, workers=args.workers,
                           plots=not args.no_plots, model_cfg=model_cfg, node_params=node_params)
    except ConfigError as exc:                       # the scheduler went away meanwhile
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    failed = 0
    for unit, e in doc["units"].items():
        if "error" in e:
            failed += 1
            print(f"  {unit}: FAILED: {e['error']}")
        else:
            print(f"  {unit}: {e['samples']} samples, {e['recording_h']:.2f} h in {e['chunks']} "
                  f"chunks -> {e['out']}" + (" (SYNTHETIC data)" if e["synthetic"] else ""))
    rate = doc["recording_h_per_wall_h"]
    print(f"backfill: {doc['recording_h']:.2f} recording hours in {doc['wall_s']:.1f} s "
          f"({rate:.0f} recording h per wall h) on {doc['engine']}; valve diagnosis in "
          f"<unit>/diagnosis/; wrote {args.out}/backfill.json" if rate else
          f"backfill: wrote {args.out}/backfill.json")
    return 1 if failed else 0


def run(argv: Sequence[str]) -> int:
    """``hrsg backfill`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg backfill")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
