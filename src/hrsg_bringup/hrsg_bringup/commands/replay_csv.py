"""``hrsg replay-csv``: a DCS historian export through the estimators and the controller.

::

    hrsg replay-csv FILE [--tags config/dcs_tags.yaml] [--dt-s S]
        [--nodes observer,pinn[,controller]]
        [the other options of hrsg replay]

Prints the export's report (:mod:`hrsg_historian.dcs_csv`) and replays its valid samples
(:class:`hrsg_replay.csv_source.CsvSource`) through the observer and the PINN (an export has no
recorded estimates) and, optionally, the controller in shadow mode; ``--out DIR`` also gets
``dcs_report.txt``. Exit status as ``hrsg replay``; 2 also when a bad ``--tags`` / ``--dt-s`` or
the export leaves nothing to replay (the message says why).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hrsg_bags.provenance import data_label
from hrsg_bringup.commands.replay import add_common_arguments, run_replay_command
from hrsg_core.config import ConfigError, check_sample_period
from hrsg_historian.dcs_tags import load_tag_map
from hrsg_replay.csv_source import CsvSource

COMMAND = "replay-csv"
HELP = ("replay a DCS historian CSV export (counted data-quality report, invalid samples "
        "skipped) through observer/PINN/controller in shadow mode")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="historian CSV export")
    p.add_argument("--tags", type=Path, default=None,
                   help="tag map (default config/dcs_tags.yaml)")
    p.add_argument("--dt-s", type=float, default=None, metavar="S",
                   help="resample period, s, within the sample periods the estimators are "
                        "built for (default: resample.dt_s of the tag map)")
    add_common_arguments(p, csv=True)


def main(args: argparse.Namespace) -> int:
    prog = "hrsg replay-csv"
    err = sys.stderr
    if not args.file.is_file():
        print(f"{prog}: error: {args.file} is not a file", file=err)
        return 2
    if args.max_samples is not None and args.max_samples < 1:
        print(f"{prog}: error: --max-samples: {args.max_samples}: must be >= 1 (leave it out "
              "to replay every sample)", file=err)
        return 2
    if args.dt_s is not None:
        try:
            check_sample_period(args.dt_s, prog, "--dt-s")
        except ConfigError as exc:
            print(f"{prog}: error: --dt-s: {exc.problem} (the sample periods the estimators "
                  "are built for)", file=err)
            return 2
    try:
        tag_map = load_tag_map(args.tags)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    source = CsvSource(args.file, tag_map, dt_s=args.dt_s, max_samples=args.max_samples)
    report = source.report.text(max_lines=20)
    print(report)
    print(f"replaying {source.n_samples} valid samples of {len(source.result.measurements)} "
          f"({len(source.skipped)} skipped: "
          + (", ".join(f"{k} {v}" for k, v in _reasons(source).items()) or "none") + "); "
          + data_label(source.synthetic))
    for g in source.gaps()[:10]:
        print(f"  replay gap after sample {g.after_index}: {g.t_before_s:g} .. {g.t_after_s:g} s "
              f"({g.missing_samples} samples not replayed; SMO bridges, PINN restarts its window)")
    problem = nothing_to_replay(source)
    if problem:
        print(f"{prog}: error: nothing to replay: {problem}", file=err)
        return 2

    code = run_replay_command(args, f"csv:{args.file}", prog, tags=args.tags, dt_s=args.dt_s)
    if args.out is not None and args.out.is_dir():
        (args.out / "dcs_report.txt").write_text(report + "\n")
    return code


def nothing_to_replay(source: Any) -> str | None:
    """Why ``source`` (a CsvSource) cannot be replayed, in one line; None if it can."""
    errors = source.report.errors
    if errors:
        more = f" (+{len(errors) - 2} more errors above)" if len(errors) > 2 else ""
        return "; ".join(errors[:2]) + more
    if source.n_samples < 2:
        total = len(source.result.measurements)
        why = ", ".join(f"{k}: {v}" for k, v in _reasons(source).items()) or "none skipped"
        return (f"{source.n_samples} of {total} resampled samples are valid, a replay needs at "
                f"least 2 ({why})")
    return None


def _reasons(source: object) -> dict[str, int]:
    out: dict[str, int] = {}
    for s in getattr(source, "skipped", []):
        out[s.reason] = out.get(s.reason, 0) + 1
    return out


def run(argv: Sequence[str]) -> int:
    """``hrsg replay-csv`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg replay-csv")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
