"""A Monte-Carlo campaign end to end: expand, skip what is stored, run on the engine, summarise.

:func:`run_campaign` expands the spec (:func:`hrsg_sweep.spec.expand_runs`), opens the results
store (:class:`hrsg_sweep.store.ResultStore`; with ``resume`` the runs already stored are
skipped), cuts the rest into tasks of ``batch_size`` runs (:func:`hrsg_sweep.work.run_batch`),
writes each task's rows as it finishes, and at the end writes the summary
(:func:`hrsg_sweep.summary.write_summary`). A task that comes back with an error (its worker
died more often than the scheduler allows) has its runs recorded as failed with that error.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from hrsg_sweep.engine import Engine, auto_batch_size, batches
from hrsg_sweep.progress import ProgressBar
from hrsg_sweep.spec import RunSpec, SweepSpec, expand_runs, spec_digest
from hrsg_sweep.store import ResultStore
from hrsg_sweep.work import STATUS_FAILED, failed_row, run_batch


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did: runs total / run now / skipped (stored), wall time."""

    total: int
    ran: int
    skipped: int
    failed: int
    wall_s: float
    batch_size: int
    engine: str
    summary: dict[str, Any]


def run_campaign(spec: SweepSpec, out: str | Path, *, scheduler: str | None = None,
                 workers: int | None = None, resume: bool = False,
                 stream: TextIO | None = None,
                 on_task: Callable[[Engine, int], None] | None = None,
                 plots: bool = True) -> CampaignResult:
    """Run (or resume) the campaign of ``spec`` into ``out`` (module docstring).

    ``on_task(engine, tasks_done)`` is called after each stored task (measurements, tests).
    Raises ConfigError for an ``--out`` that holds another campaign.
    """
    from hrsg_sweep.summary import write_summary

    t0 = time.perf_counter()
    runs = expand_runs(spec)
    store = ResultStore.open(out, spec_digest(spec), resume=resume,
                             meta={"name": spec.name, "spec": spec.source, "runs": len(runs)})
    (store.root / "spec.yaml").write_text(spec.text)
    done = store.done_ids()
    todo: list[RunSpec] = [r for r in runs if r.run_id not in done]
    failed_before = sum(1 for r in store.read().to_pylist() if r["status"] == STATUS_FAILED)
    ran = failed = 0
    with Engine(scheduler, workers) as engine:
        size = spec.batch_size or auto_batch_size(len(todo), max(1, engine.n_workers()))
        bar = ProgressBar(len(runs), len(done), failed_before, stream=stream)
        print(f"campaign {spec.name}: {len(runs)} runs ({len(done)} stored, {len(todo)} to run) "
              f"on {engine.description}, {size} runs per task — synthetic data", file=bar.stream)
        for i, (batch, rows, error) in enumerate(engine.map_unordered(
                run_batch, batches(todo, size), prefix=f"sweep-{spec.name}"), 1):
            if error is not None:
                rows = [failed_row(r, f"task lost: {error}") for r in batch]
            store.write(rows)
            bad = sum(1 for r in rows if r["status"] == STATUS_FAILED)
            ran += len(rows)
            failed += bad
            bar.update(len(rows) - bad, bad)
            if on_task is not None:
                on_task(engine, i)
        bar.close()
        description = engine.description
    summary = write_summary(spec, store, plots=plots)
    return CampaignResult(total=len(runs), ran=ran, skipped=len(done), failed=failed,
                          wall_s=time.perf_counter() - t0, batch_size=size, engine=description,
                          summary=summary)
