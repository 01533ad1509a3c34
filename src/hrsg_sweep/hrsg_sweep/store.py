"""The results store of a campaign: Parquet, one row per run, written as results arrive.

Layout of ``DIR/results/``: one ``part-<first run_id>-<n>.parquet`` per finished task (written
to a temporary name, fsynced, renamed), so an interrupted campaign loses at most the tasks in
flight; the directory reads as one table with ``pyarrow.parquet.read_table(DIR/results)``.
Columns: :data:`STRING_COLUMNS`, :data:`INT_COLUMNS` and every metric of
:data:`hrsg_sweep.spec.METRICS` (float64, NaN where a run has none). ``DIR/campaign.json``
holds the spec's digest; :meth:`ResultStore.open` refuses to resume a different spec.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from hrsg_core.config import ConfigError
from hrsg_sweep.spec import METRICS

INT_COLUMNS: tuple[str, ...] = ("run_id", "cell", "draw", "seed")
STRING_COLUMNS: tuple[str, ...] = ("variant", "controller", "formulation", "scenario", "status",
                                   "error", "worker", "set_items", "values", "reproduce")
SCHEMA = pa.schema([*(pa.field(c, pa.int64()) for c in INT_COLUMNS),
                    *(pa.field(c, pa.string()) for c in STRING_COLUMNS),
                    *(pa.field(m, pa.float64()) for m in METRICS)])
RESULTS_DIR = "results"
CAMPAIGN_FILE = "campaign.json"


class ResultStore:
    """Append-only Parquet parts under ``root/results`` (module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.dir = self.root / RESULTS_DIR

    @classmethod
    def open(cls, root: str | Path, digest: str, *, resume: bool,
             meta: Mapping[str, Any]) -> ResultStore:
        """Create the store (``root`` absent or empty) or reopen it with ``resume``.

        Raises ConfigError (``--out``) when ``root`` holds another campaign, or results without
        ``resume``.
        """
        store = cls(root)
        cfile = store.root / CAMPAIGN_FILE
        if cfile.is_file():
            old = json.loads(cfile.read_text())
            if not resume:
                raise ConfigError("--out", str(root), "holds a campaign already: pass --resume "
                                  "to continue it, or choose a new directory")
            if old.get("digest") != digest:
                raise ConfigError("--out", str(root), f"holds another campaign (spec digest "
                                  f"{old.get('digest')}, this spec {digest}): --resume needs "
                                  f"the same spec")
        elif store.root.exists() and any(store.root.iterdir()):
            raise ConfigError("--out", str(root), "exists and is not an empty campaign directory")
        store.dir.mkdir(parents=True, exist_ok=True)
        if not cfile.is_file():
            _atomic_write(cfile, json.dumps({"digest": digest, **meta}, indent=1).encode())
        return store

    def write(self, rows: Sequence[Mapping[str, Any]]) -> Path | None:
        """One part with ``rows`` (None if empty)."""
        if not rows:
            return None
        table = pa.Table.from_pylist([{c: r.get(c) for c in SCHEMA.names} for r in rows],
                                     schema=SCHEMA)
        first = min(int(r["run_id"]) for r in rows)
        path = self.dir / f"part-{first:08d}-{len(rows)}.parquet"
        n = 0
        while path.exists():     # a resumed campaign re-running a batch that was half written
            n += 1
            path = self.dir / f"part-{first:08d}-{len(rows)}-{n}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(table, tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path

    def read(self) -> pa.Table:
        """Every stored row, one per run_id (the first written wins), sorted by run_id."""
        parts = sorted(self.dir.glob("part-*.parquet"))
        if not parts:
            return SCHEMA.empty_table()
        table = pa.concat_tables([pq.read_table(p, schema=SCHEMA) for p in parts])
        ids = table.column("run_id").to_pylist()
        seen: set[int] = set()
        keep = []
        for i, rid in enumerate(ids):
            if rid not in seen:
                seen.add(rid)
                keep.append(i)
        return table.take(keep).sort_by("run_id")

    def done_ids(self) -> set[int]:
        """run_ids with a stored row (ok or failed)."""
        return set(self.read().column("run_id").to_pylist())


def rows(table: pa.Table) -> list[dict[str, Any]]:
    return table.to_pylist()


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_json(path: Path, doc: Any) -> None:
    """``doc`` as JSON (no NaN: they become null), atomically."""
    from hrsg_core.metrics import json_safe

    _atomic_write(path, (json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n").encode())


def column(rows_: Iterable[Mapping[str, Any]], name: str) -> list[Any]:
    return [r[name] for r in rows_]
