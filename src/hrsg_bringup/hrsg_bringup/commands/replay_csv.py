"""``hrsg replay-csv``: a DCS historian export through the estimators and the controller.

::

    hrsg replay-csv FILE [--tags config/dcs_tags.yaml] [--nodes observer,pinn[,controller]]
        [the other options of hrsg replay]

Reads the export with :mod:`hrsg_replay.dcs_csv` (tag map ``--tags``), prints its counted
report — bad rows with line numbers, unknown tags, non-monotonic timestamps, bad-quality cells,
gaps — and replays the VALID samples (:class:`hrsg_replay.sources.CsvSource`: a
sample missing any required signal, or rejected by the measurement validator of
config/safety.yaml, is skipped, so no estimator sees a NaN; the rest are renumbered and a
skipped stretch is a jump in time, which the SMO bridges and after which the PINN refills its
derivative window with phi_hat held — see that module). An export has no recorded estimates, so
the observer and the PINN both run; the controller (optional) gives the shadow recommendation,
compared with the export's own command tag. With ``--out DIR`` the report is also written to
``DIR/dcs_report.txt``.

Exit status as ``hrsg replay``; 2 also when the export has errors (e.g. a mapped tag missing)
that leave nothing to replay.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from hrsg_bringup.commands.replay import add_common_arguments, run_replay_command
from hrsg_core.config import ConfigError

COMMAND = "replay-csv"
HELP = ("replay a DCS historian CSV export (counted data-quality report, invalid samples "
        "skipped) through observer/PINN/controller in shadow mode")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="historian CSV export")
    p.add_argument("--tags", type=Path, default=None,
                   help="tag map (default config/dcs_tags.yaml)")
    add_common_arguments(p)


def main(args: argparse.Namespace) -> int:
    from hrsg_replay.dcs_csv import load_tag_map
    from hrsg_replay.sources import CsvSource

    prog = "hrsg replay-csv"
    err = sys.stderr
    if not args.file.is_file():
        print(f"{prog}: error: {args.file} is not a file", file=err)
        return 2
    try:
        tag_map = load_tag_map(args.tags)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=err)
        return 2
    source = CsvSource(args.file, tag_map, max_samples=args.max_samples)
    report = source.report.text(max_lines=20)
    print(report)
    print(f"replaying {source.n_samples} valid samples of {len(source.result.measurements)} "
          f"({len(source.skipped)} skipped: "
          + (", ".join(f"{k} {v}" for k, v in _reasons(source).items()) or "none") + "); "
          + ("SYNTHETIC data" if source.synthetic else "plant data"))
    for g in source.gaps()[:10]:
        print(f"  replay gap after sample {g.after_index}: {g.t_before_s:g} .. {g.t_after_s:g} s "
              f"({g.missing_samples} samples not replayed; SMO bridges, PINN restarts its window)")
    if not source.report.ok or source.n_samples == 0:
        print(f"{prog}: error: nothing to replay ({len(source.report.errors)} error(s) in the "
              "export report above)", file=err)
        return 2

    code = run_replay_command(args, f"csv:{args.file}", prog, tags=args.tags)
    if args.out is not None and args.out.is_dir():
        (args.out / "dcs_report.txt").write_text(report + "\n")
    return code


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
