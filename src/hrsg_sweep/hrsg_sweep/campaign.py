"""A Monte-Carlo campaign end to end: expand, skip what is stored, run on the engine, summarise.

:func:`run_campaign` expands the spec (:func:`hrsg_sweep.spec.expand_runs`), opens the results
store (:class:`hrsg_sweep.store.ResultStore`; with ``resume`` the runs already stored are
skipped), cuts the rest into tasks of ``batch_size`` runs (:func:`hrsg_sweep.work.run_batch`),
writes each task's rows as it finishes, and at the end writes the summary
(:func:`hrsg_sweep.summary.write_summary`). A task that comes back with an error (its worker
died more often than the scheduler allows) has its runs recorded as failed with that error.

Before anything is created: ``out`` must be a directory that can be written (or created), the
scheduler must accept a connection (:func:`hrsg_sweep.engine.check_scheduler_reachable`), and
a resumed campaign must have the stored spec's ``limits`` (a verdict over rows judged against
other limits would not be the campaign's). A campaign whose engine cannot start leaves no
directory behind.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import yaml

from hrsg_core.config import ConfigError
from hrsg_core.rundir import check_out_dir
from hrsg_sweep.engine import Engine, auto_batch_size, batches, check_scheduler_reachable
from hrsg_sweep.progress import ProgressBar
from hrsg_sweep.spec import RunSpec, SweepSpec, expand_runs, parse_sweep_spec, spec_digest
from hrsg_sweep.store import ResultStore
from hrsg_sweep.summary import write_summary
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
    t0 = time.perf_counter()
    check_out_dir(out, force=True)
    check_scheduler_reachable(scheduler)
    if resume:
        check_same_limits(spec, Path(out))
    runs = expand_runs(spec)
    store = ResultStore.open(out, spec_digest(spec), resume=resume,
                             meta={"name": spec.name, "spec": spec.source, "runs": len(runs)})
    for part in store.damaged:
        print(f"warning: {part}: unreadable results part (cut short?) set aside; its runs run "
              "again", file=stream if stream is not None else sys.stderr)
    (store.root / "spec.yaml").write_text(spec.text)
    done = store.done_ids()
    todo: list[RunSpec] = [r for r in runs if r.run_id not in done]
    failed_before = sum(1 for r in store.read().to_pylist() if r["status"] == STATUS_FAILED)
    ran = failed = 0
    engine_cm = Engine(scheduler, workers)
    try:
        engine_cm.__enter__()
    except BaseException:
        engine_cm.__exit__(None, None, None)
        store.remove_if_unused()
        raise
    with _entered(engine_cm) as engine:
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


@contextmanager
def _entered(engine: Engine) -> Iterator[Engine]:
    """An Engine already entered, closed on leaving."""
    try:
        yield engine
    finally:
        engine.__exit__(None, None, None)


def check_same_limits(spec: SweepSpec, out: Path) -> None:
    """ConfigError (``--resume``) if the campaign stored in ``out`` (its spec.yaml) has other
    ``limits`` than ``spec``."""
    stored = out / "spec.yaml"
    if not stored.is_file():
        return
    try:
        text = stored.read_text(encoding="utf-8")
        old = parse_sweep_spec(yaml.safe_load(text), str(stored), text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError, ConfigError):
        return            # the digest check of ResultStore.open judges the campaign
    if old.limits != spec.limits:
        raise ConfigError("--resume", str(out), f"the stored campaign's limits ({stored}: "
                          f"{[lim.text() for lim in old.limits]}) differ from {spec.source}'s "
                          f"({[lim.text() for lim in spec.limits]}): resume with the same "
                          "limits, or judge the stored rows in a new campaign directory")
