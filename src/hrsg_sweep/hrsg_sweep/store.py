"""The results store of a campaign: Parquet, one row per run, written as results arrive.

Layout of ``DIR/results/``: one ``part-<first run_id>-<n>.parquet`` per finished task (written
to a temporary name, fsynced, renamed), so an interrupted campaign loses at most the tasks in
flight; the directory reads as one table with ``pyarrow.parquet.read_table(DIR/results)``.
Columns: :data:`STRING_COLUMNS`, :data:`INT_COLUMNS` and every metric of
:data:`hrsg_sweep.spec.METRICS` (float64, NaN where a run has none). ``DIR/campaign.json``
holds the spec's digest; :meth:`ResultStore.open` refuses to resume a different spec, and a
``campaign.json`` that is not a JSON object with a digest (ConfigError). On resume a part that
cannot be read (cut short by a crash or a full disk) is moved to ``DIR/damaged/`` (out of
``results/``, which stays one readable table) and named in :attr:`ResultStore.damaged`; its
runs count as not stored and run again.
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
from hrsg_core.metrics import json_safe
from hrsg_sweep.spec import METRICS

INT_COLUMNS: tuple[str, ...] = ("run_id", "cell", "draw", "seed")
STRING_COLUMNS: tuple[str, ...] = ("variant", "controller", "formulation", "scenario", "status",
                                   "error", "worker", "set_items", "values", "reproduce")
SCHEMA = pa.schema([*(pa.field(c, pa.int64()) for c in INT_COLUMNS),
                    *(pa.field(c, pa.string()) for c in STRING_COLUMNS),
                    *(pa.field(m, pa.float64()) for m in METRICS)])
RESULTS_DIR = "results"
CAMPAIGN_FILE = "campaign.json"
DAMAGED_DIR = "damaged"


class ResultStore:
    """Append-only Parquet parts under ``root/results`` (module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.dir = self.root / RESULTS_DIR
        self.damaged: list[Path] = []
        self.created = False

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
            old = read_campaign_file(cfile)
            if not resume:
                raise ConfigError("--out", str(root), "holds a campaign already: pass --resume "
                                  "to continue it, or choose a new directory")
            if old.get("digest") != digest:
                raise ConfigError("--out", str(root), f"holds another campaign (spec digest "
                                  f"{old.get('digest')}, this spec {digest}): --resume needs "
                                  f"the same spec")
        elif store.root.exists() and any(store.root.iterdir()):
            raise ConfigError("--out", str(root), "exists and is not an empty campaign directory")
        if not cfile.is_file():
            store.created = True
            store.dir.mkdir(parents=True, exist_ok=True)
            _atomic_write(cfile, json.dumps({"digest": digest, **meta}, indent=1).encode())
        store.dir.mkdir(parents=True, exist_ok=True)
        if resume:
            store.damaged = store.quarantine_damaged()
        return store

    def quarantine_damaged(self) -> list[Path]:
        """Move every part that cannot be read to ``root/damaged/``; returns the new paths
        (their runs are then not stored)."""
        out = []
        for p in sorted(self.dir.glob("part-*.parquet")):
            try:
                pq.read_table(p, schema=SCHEMA)
            except (OSError, pa.ArrowException):
                bad = self.root / DAMAGED_DIR / p.name
                bad.parent.mkdir(exist_ok=True)
                os.replace(p, bad)
                out.append(bad)
        for tmp in self.dir.glob("part-*.tmp"):       # a write cut short before its rename
            tmp.unlink()
        return out

    def remove_if_unused(self) -> None:
        """Delete what :meth:`open` created when no row was written (a campaign that could not
        start leaves nothing behind)."""
        if not self.created or any(self.dir.glob("part-*")):
            return
        for name in (CAMPAIGN_FILE, "spec.yaml"):
            (self.root / name).unlink(missing_ok=True)
        if self.dir.is_dir() and not any(self.dir.iterdir()):
            self.dir.rmdir()
        if self.root.is_dir() and not any(self.root.iterdir()):
            self.root.rmdir()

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


def read_campaign_file(path: Path) -> dict[str, Any]:
    """The ``campaign.json`` document; ConfigError naming it when it is unreadable, empty,
    not JSON or without a ``digest``."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(path, "(file)", f"damaged campaign file ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:120]}): move it away to start the "
                          "campaign afresh in another directory") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("digest"), str):
        raise ConfigError(path, "digest", "damaged campaign file: must be a JSON object with "
                          "the spec's digest")
    return doc


def rows(table: pa.Table) -> list[dict[str, Any]]:
    return table.to_pylist()


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def write_json(path: Path, doc: Any) -> None:
    """``doc`` as JSON (no NaN: they become null), atomically."""
    _atomic_write(path, (json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n").encode())


def column(rows_: Iterable[Mapping[str, Any]], name: str) -> list[Any]:
    return [r[name] for r in rows_]
