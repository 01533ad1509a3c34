"""``python -m hrsg_bags {info,recover} DIR``: describe a bag, or rebuild one cut short.

Exit codes: 0 done; 1 ``info``: the two readers disagree; 2 the bag cannot be read or
recovered (one line ``hrsg_bags: error: ...`` on stderr naming the file and the fault).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from hrsg_bags import provenance
from hrsg_bags.errors import BagError
from hrsg_bags.metadata import read_metadata
from hrsg_bags.reader import readers_agree
from hrsg_bags.recover import recover

PROG = "python -m hrsg_bags"


def info_lines(bag_dir: str, meta: Mapping[str, Any]) -> list[str]:
    """The header, provenance and per-topic lines ``info`` prints for a checked metadata."""
    duration = meta["duration"].get("nanoseconds", 0)
    raw = meta.get("custom_data")
    custom: Mapping[str, Any] = raw if isinstance(raw, dict) else {}
    lines = [f"{bag_dir}: rosbag2 v{meta['version']} {meta['storage_identifier']}, "
             f"{meta['message_count']} messages, duration {float(duration) / 1e9:.3f} s"]
    line = "data: " + provenance.data_label(provenance.is_synthetic(custom))
    if provenance.is_interrupted(custom):
        line += (f"; INTERRUPTED ({custom.get(provenance.INTERRUPTED_BY, '?')}) after "
                 f"{custom.get(provenance.INTERRUPTED_SAMPLES, '?')} samples")
    lines.append(line)
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        lines.append(f"  {tm['name']}: {tm['type']} x{t.get('message_count', '?')} "
                     f"({len(tm.get('offered_qos_profiles') or [])} offered QoS profiles)")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m hrsg_bags``."""
    parser = argparse.ArgumentParser(prog=PROG, description="hrsg rosbag2 (MCAP) bag tools")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_rec = sub.add_parser("recover", help="rebuild summary and metadata.yaml of a bag whose "
                                           "recorder was killed, up to the last complete chunk")
    p_rec.add_argument("bag_dir")
    p_rec.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    p_rec.add_argument("--discard-original", action="store_true",
                       help="delete the truncated original instead of keeping *.mcap.truncated")
    p_info = sub.add_parser("info", help="topics, counts, provenance, and whether both "
                                         "readers agree")
    p_info.add_argument("bag_dir")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "recover":
            report = recover(args.bag_dir, keep_original=not args.discard_original,
                             force=args.force)
            print(report.text())
            return 0
        for line in info_lines(args.bag_dir, read_metadata(args.bag_dir)):
            print(line)
        ok, text = readers_agree(args.bag_dir)
        print(("readers agree: " if ok else "READERS DISAGREE: ") + text)
        return 0 if ok else 1
    except BagError as exc:
        print(f"hrsg_bags: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"hrsg_bags: error: {exc.filename or args.bag_dir}: cannot be read "
              f"({exc.strerror or exc})", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
