"""``hrsg identify``: the plant model of this superheater from historian data.

::

    hrsg identify CSV... --tags config/dcs_tags.yaml --out DIR [--window START..END]
        [--plant BASE] [--force]

Reads the exports through the DCS CSV reader, fits eq. 2's K1, K2, K3, m_in with 95 %
intervals (:mod:`hrsg_identify.pipeline`), and writes ``DIR/plant.yaml`` (the project's format,
with provenance comments; values the record cannot determine keep the base value, marked so),
``DIR/identify.md`` with ``identify_fit.png`` and ``identify.json``. ``--plant`` names the base
configuration (default config/plant.yaml). Exit 0; 2 on bad options, a bad tag map or a record
the identification refuses (one-line reason naming the tag and the stretch; nothing written).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_core.rundir import check_out_dir

COMMAND = "identify"
HELP = ("identify the plant model (eq. 2: K1, K2, K3, m_in with confidence intervals) from "
        "DCS historian CSV exports; writes plant.yaml and a report")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("csv", nargs="+", type=Path, help="historian CSV export(s)")
    p.add_argument("--tags", type=Path, default=None,
                   help="tag map (default config/dcs_tags.yaml); map the attemperator outlet "
                        "temperature to aux:x2_c to use it")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--window", default=None, metavar="START..END",
                   help="part of the record: ISO times (tag map's UTC offset) or seconds from "
                        "the record start; either side may be empty")
    p.add_argument("--force", action="store_true", help="replace the outputs in a non-empty --out")
    add_plant_argument(p)


def main(args: argparse.Namespace) -> int:
    from hrsg_identify.pipeline import identify
    from hrsg_identify.plantfile import write_plant_yaml
    from hrsg_identify.record import IdentifyError
    from hrsg_identify.report import write_report
    from hrsg_plant_sim.model import load_model_config

    prog = "hrsg identify"
    err = sys.stderr
    rc = apply_plant_argument(args, prog)
    if rc:
        return rc
    for f in args.csv:
        if not f.is_file():
            print(f"{prog}: error: {f} is not a file", file=err)
            return 2
    tags = args.tags if args.tags is not None else config_path("dcs_tags.yaml")
    try:
        check_out_dir(args.out, force=args.force)
        base_file = config_path("plant.yaml")
        base = load_model_config(base_file)
        ident = identify(args.csv, tags, base, args.window)
    except (ConfigError, IdentifyError) as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plant = out / "plant.yaml"
    write_plant_yaml(ident, plant, str(base_file))
    md = write_report(ident, out, str(plant))
    for k in ident.not_identified:
        print(f"{prog}: {k} not identified: {ident.not_identified[k]}", file=err)
    fit = ident.fit
    print("identified: " + ", ".join(
        f"{k} = {getattr(fit.params, k):.6g} [{fit.ci95[k][0]:.6g}, {fit.ci95[k][1]:.6g}]"
        for k in fit.free))
    print(f"validation (held back): x1 RMSE {ident.validation.rmse_x1_c:.3f} degC "
          f"(base model {ident.validation.rmse_x1_base_c:.3f})")
    print(f"wrote {plant} and {md}")
    return 0
