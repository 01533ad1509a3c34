"""``hrsg identify``: the plant model of this superheater from historian data.

::

    hrsg identify CSV... --tags config/dcs_tags.yaml --out DIR [--window START..END]
        [--plant BASE] [--band DEGC] [--check-plan OLD/identify.json] [--force]

Reads the exports through the DCS CSV reader, decides which of eq. 2's K1, K2, K3, m_in the
record determines and fits those with 95 % intervals (:mod:`hrsg_identify.pipeline`), and
writes ``DIR/plant.yaml`` (the project's format, with provenance comments; coefficients not
identifiable keep the base value, marked so), ``DIR/identify.md`` with ``identify_fit.png``
and ``identify.json``, including a spray-bump test plan (x1 within +-``--band`` degC) for what
is not identifiable. ``--check-plan`` names an earlier run's identify.json: the run then says
whether this record determines that plan's targets. ``--plant`` names the base configuration
(default config/plant.yaml). The outputs are written into a staging directory inside DIR and
moved into place together. Exit 0; 1 when a ``--check-plan`` target is still not identifiable;
2 on bad options, a bad tag map or a record the identification refuses (one-line reason naming
the tag and the stretch; nothing written); 130 when interrupted (nothing written unless the
outputs were already complete, and then said so).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from types import FrameType

from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_core.rundir import check_out_dir
from hrsg_plant_sim.model import load_model_config

COMMAND = "identify"
HELP = ("identify the plant model (eq. 2: K1, K2, K3, m_in with confidence intervals) from "
        "DCS historian CSV exports; writes plant.yaml and a report")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("csv", nargs="+", type=Path, help="historian CSV export(s)")
    p.add_argument("--tags", type=Path, default=None,
                   help="tag map (default config/dcs_tags.yaml); map the attemperator outlet "
                        "temperature to signal x2_c to use it")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--window", default=None, metavar="START..END",
                   help="part of the record: ISO times (tag map's UTC offset) or seconds from "
                        "the record start; either side may be empty")
    p.add_argument("--band", type=float, default=None, metavar="DEGC",
                   help="x1 excursion the test plan's spray bumps may cause, degC "
                        f"({BAND_RANGE_C[0]:g}..{BAND_RANGE_C[1]:g}; default 3)")
    p.add_argument("--check-plan", type=Path, default=None, metavar="IDENTIFY_JSON",
                   help="identify.json of an earlier run: say whether this record determines "
                        "the coefficients of that run's test plan (exit 1 if not)")
    p.add_argument("--force", action="store_true", help="replace the outputs in a non-empty --out")
    add_plant_argument(p)


BAND_RANGE_C = (0.5, 20.0)
OUTPUT_NAMES = ("identify_fit.png", "identify.json", "identify.md", "plant.yaml")


def _plan_targets(path: Path) -> list[str]:
    """The test plan's targets of an earlier identify.json; ValueError with the reason."""
    from hrsg_identify.fit import PARAMS  # lazy: scipy

    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--check-plan {path}: not a readable identify.json ({exc})") from None
    plan = doc.get("test_plan") if isinstance(doc, dict) else None
    targets = plan.get("targets") if isinstance(plan, dict) else None
    if (not isinstance(targets, list) or not targets
            or not all(isinstance(t, str) and t in PARAMS for t in targets)):
        raise ValueError(f"--check-plan {path}: holds no test plan targets (expected "
                         f"test_plan.targets, a non-empty list of {', '.join(PARAMS)})")
    return list(targets)


def _late_interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGINT once the outputs are complete: say so and end with 130, no traceback."""
    try:
        sys.stdout.flush()
        print("hrsg identify: interrupted after the outputs were complete", file=sys.stderr,
              flush=True)
    finally:
        os._exit(130)


def _commit(staging: Path, out: Path) -> None:
    """Move the staged outputs into ``out`` with SIGINT held off, plant.yaml last."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        for name in OUTPUT_NAMES:
            os.replace(staging / name, out / name)
        staging.rmdir()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def main(args: argparse.Namespace) -> int:
    from hrsg_identify.pipeline import identify  # lazy: scipy
    from hrsg_identify.plan import DEFAULT_BAND_C  # lazy: scipy
    from hrsg_identify.plantfile import write_plant_yaml  # lazy: scipy
    from hrsg_identify.record import IdentifyError  # lazy: startup
    from hrsg_identify.report import check_lines, write_report  # lazy: scipy

    prog = "hrsg identify"
    err = sys.stderr
    rc = apply_plant_argument(args, prog)
    if rc:
        return rc
    for f in args.csv:
        if not f.is_file():
            print(f"{prog}: error: {f} is not a file", file=err)
            return 2
    band = DEFAULT_BAND_C if args.band is None else float(args.band)
    if not (math.isfinite(band) and BAND_RANGE_C[0] <= band <= BAND_RANGE_C[1]):
        print(f"{prog}: error: --band {args.band}: must be a number of degC in "
              f"{BAND_RANGE_C[0]:g}..{BAND_RANGE_C[1]:g}", file=err)
        return 2
    targets: list[str] = []
    if args.check_plan is not None:
        try:
            targets = _plan_targets(args.check_plan)
        except ValueError as exc:
            print(f"{prog}: error: {exc}", file=err)
            return 2
    tags = args.tags if args.tags is not None else config_path("dcs_tags.yaml")
    out = Path(args.out)
    created = not out.exists()
    staging: Path | None = None
    try:
        try:
            check_out_dir(args.out, force=args.force)
            base_file = config_path("plant.yaml")
            base = load_model_config(base_file)
            ident = identify(args.csv, tags, base, args.window, band_c=band)
        except (ConfigError, IdentifyError) as exc:
            print(f"{prog}: error: {exc}", file=err)
            return 2
        out.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".identify-staging-", dir=out))
        plant = out / "plant.yaml"
        write_plant_yaml(ident, staging / "plant.yaml", str(base_file))
        check = check_lines(ident, targets, str(args.check_plan)) if targets else []
        write_report(ident, staging, str(plant), check)
        _commit(staging, out)
        staging = None
        if getattr(args, "_command_main", None) is not None:   # the hrsg process itself
            signal.signal(signal.SIGINT, _late_interrupt)
    except KeyboardInterrupt:
        _discard(staging, out if created else None)
        print(f"{prog}: interrupted; nothing written (no plant.yaml, no report)", file=err)
        return 130
    except BaseException:
        _discard(staging, out if created else None)
        raise
    for k in ident.not_identified:
        print(f"{prog}: {k}: {ident.not_identified[k]}", file=err)
    fit = ident.fit
    print("identified: " + ", ".join(
        f"{k} = {getattr(fit.params, k):.6g} [{fit.ci95[k][0]:.6g}, {fit.ci95[k][1]:.6g}]"
        for k in fit.free))
    print(f"validation (held back): x1 RMSE {ident.validation.rmse_x1_c:.3f} degC "
          f"(base model {ident.validation.rmse_x1_base_c:.3f})")
    for line in check:
        print(line)
    print(f"wrote {plant} and {out / 'identify.md'}")
    return 1 if any(k not in fit.free for k in targets) else 0


def _discard(staging: Path | None, created_out: Path | None) -> None:
    """Remove a staging directory and an --out this run created (if left empty)."""
    if staging is not None:
        shutil.rmtree(staging, ignore_errors=True)
    if created_out is not None:
        try:
            created_out.rmdir()
        except OSError:
            pass

