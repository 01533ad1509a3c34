"""``hrsg diagnose``: valve and outlet-transmitter diagnosis of a recording, offline.

::

    hrsg diagnose BAG|CSV [--out DIR] [--tags FILE] [--setpoint C] [--plant FILE] [--force]

Reads a bag directory (``/hrsg/measurement``) or a DCS historian CSV export (through the tag
map) with :func:`hrsg_replay.bag_source.open_source`, runs the diagnosis of
:mod:`hrsg_diagnosis` (config/diagnosis.yaml, config/plant.yaml) over every kept sample, and
writes ``diagnosis.png``, ``diagnosis.md`` and ``diagnosis.json`` into ``--out`` (default
``out/diagnose/<source name>``). The diagnosis needs only x1, the spray command and d1..d7;
``--setpoint`` gives the outlet setpoint (default: config/diagnosis.yaml, i.e. plant.yaml's);
``--plant`` the unit's model (e.g. the plant.yaml of ``hrsg identify``) instead of
config/plant.yaml. Valve stiction (S, J, % of range) is fitted on the valve position where it
is recorded, else on the spray inverted from x1 (:mod:`hrsg_diagnosis.stiction`), and named in
the outputs and on the console. Where
the valve position is recorded, a valve class the model-based estimate
raises while the position follows the command is reported as ``model_mismatch`` (WARN). A bag
marked interrupted (cut short, recovered) is named so in the outputs and on the console.
Exit 0; 2 for a missing source, a directory or unreadable/binary file given as a CSV, a
recording without the needed topic or tags, a bad option or a bad config (one line naming what
is missing; nothing written).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

from hrsg_bags.errors import BagError
from hrsg_bags.provenance import INTERRUPTED_BY, is_interrupted
from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.rundir import check_out_dir
from hrsg_core.signals import setpoint_in_force
from hrsg_diagnosis.config import load_diagnosis_config

COMMAND = "diagnose"
HELP = ("diagnose the spray valve (loss of effectiveness, passing, stuck) and the outlet "
        "transmitter from a bag or historian CSV; writes a plot, a summary and JSON")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="bag directory or historian CSV file (bag:DIR / csv:FILE)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default out/diagnose/<source name>)")
    p.add_argument("--tags", type=Path, default=None,
                   help="tag map of a CSV (default config/dcs_tags.yaml)")
    p.add_argument("--setpoint", type=float, default=None,
                   help="outlet setpoint, degC (default config/diagnosis.yaml)")
    p.add_argument("--force", action="store_true", help="replace the outputs in a non-empty --out")

    add_plant_argument(p)


def main(args: argparse.Namespace) -> int:
    from hrsg_diagnosis.diagnoser import make_diagnoser  # lazy: startup
    from hrsg_diagnosis.outputs import write_outputs  # lazy: startup
    from hrsg_diagnosis.timeline import Timeline  # lazy: startup
    from hrsg_replay.bag_source import open_source  # lazy: rclpy

    prog = "hrsg diagnose"
    err = sys.stderr
    path = Path(args.source.partition(":")[2] if args.source.startswith(("bag:", "csv:"))
                else args.source)
    if not path.exists():
        print(f"{prog}: error: {path} does not exist (a bag directory or a CSV file)", file=err)
        return 2
    if args.setpoint is not None and not (math.isfinite(args.setpoint)
                                          and 0.0 < args.setpoint < 700.0):
        print(f"{prog}: error: --setpoint {args.setpoint} must be a temperature in (0, 700) "
              "degC", file=err)
        return 2
    if apply_plant_argument(args, prog):
        return 2
    out = args.out if args.out is not None else Path("out/diagnose") / path.stem
    try:
        check_out_dir(out, force=args.force)
        cfg = load_diagnosis_config()
        if args.setpoint is not None:
            cfg = replace(cfg, setpoint_c=float(args.setpoint))
        diag = make_diagnoser(cfg)
        source = open_source(args.source, tags=args.tags)
    except (ConfigError, BagError, OSError, ValueError) as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    report = getattr(source, "report", None)
    if report is not None and report.errors and not report.header_line:   # not read as a CSV
        print(f"{prog}: error: {path}: not a readable historian CSV: {report.errors[0]}",
              file=err)
        return 2
    if source.n_samples == 0:
        why = (f"; first: {source.skipped[0].reason} {source.skipped[0].detail}".rstrip()
               if source.skipped else "")
        print(f"{prog}: error: {path}: no valid samples to diagnose (the diagnosis needs x1, "
              f"the spray command and d1..d7; {len(source.skipped)} samples rejected{why})",
              file=err)
        return 2
    tl = Timeline()
    ref = diag.setpoint_c
    for s in source.samples():
        sp = setpoint_in_force(s.meas, ref)     # the record's measured setpoint where it has one
        h = diag.step(s.meas, sp)
        tl.add(h, s.meas.x1_c, sp, s.meas.u_cmd_kg_s)
    skipped = [{"source_index": k.source_index, "t_s": k.t_s, "reason": k.reason,
                "detail": k.detail} for k in source.skipped]
    description = getattr(source, "description", str(path))
    custom = getattr(source, "custom_data", None)
    if is_interrupted(custom):
        cut = (f"INTERRUPTED recording ({(custom or {}).get(INTERRUPTED_BY, 'cut short')}): "
               f"the diagnosis covers only the {source.n_samples} samples it holds")
        description = f"{description} — {cut}"
        print(f"{prog}: warning: {path}: {cut}", file=err)
    out.mkdir(parents=True, exist_ok=True)
    files = write_outputs(tl, out, description, diag.forecast(), source.dt_s, skipped)
    last = tl.records[-1]
    print(f"{last.fault_class} ({last.class_confidence:.2f}): {last.message}")
    st = tl.stiction_summary()
    if st["samples_seen"]:
        print(f"stiction seen on {st['samples_seen']} samples from {st['t_first_s']:.0f} s: "
              f"S = {st['s_pct']:.2f} % (+- {2 * st['s_std_pct']:.2f}), J = {st['j_pct']:.2f} % "
              "of range")
    print("wrote " + ", ".join(str(f) for f in files))
    return 0
