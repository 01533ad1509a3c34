"""The work unit of a campaign: one run = a pure function of its :class:`RunSpec` (and seed).

:func:`run_one` resolves the run's ``--set`` items exactly as ``hrsg sim`` does
(:func:`hrsg_harness.run_inputs.resolve_run_inputs`), runs the in-process harness
(:class:`hrsg_harness.closed_loop.ClosedLoop`, equal to the lockstep graph by contract) and
returns one result row. A run that raises gives a row with ``status = "failed"`` and the error;
it is never retried. :func:`run_batch` runs a list of runs in order (one Dask task).
:func:`reproduce_command` is the ``hrsg sim`` command line that gives the same numbers.
"""
from __future__ import annotations

import functools
import json
import math
import os
import shlex
import socket
import time
from collections.abc import Sequence
from typing import Any

from hrsg_harness.closed_loop import ClosedLoop
from hrsg_harness.run_inputs import resolve_run_inputs
from hrsg_plant_sim.model import load_model_config
from hrsg_sweep.spec import METRICS, RunSpec

STATUS_OK = "ok"
STATUS_FAILED = "failed"


@functools.cache
def _model_cfg() -> Any:
    return load_model_config()


def _number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(float(v)):
        return float(v)
    return math.nan


def base_row(run: RunSpec) -> dict[str, Any]:
    """The identifying columns of a run's row (spec, seed, reproduce command)."""
    return {"run_id": run.run_id, "cell": run.cell, "draw": run.draw, "variant": run.variant,
            "controller": run.controller, "formulation": run.formulation,
            "scenario": run.scenario, "seed": run.seed,
            "set_items": json.dumps(list(run.set_items)),
            "values": json.dumps(dict(run.values)), "reproduce": reproduce_command(run)}


def failed_row(run: RunSpec, error: str, worker: str = "") -> dict[str, Any]:
    """The row of a run that did not produce metrics (``error``: one line)."""
    return {**base_row(run), "status": STATUS_FAILED, "error": error, "worker": worker,
            **{m: math.nan for m in METRICS}}


def run_one(run: RunSpec) -> dict[str, Any]:
    """Run one campaign run in this process; never raises for a failing run (module docstring)."""
    worker = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        sc, params = resolve_run_inputs(run.scenario, run.set_items)
        res = ClosedLoop(sc, run.controller, run.formulation, model_cfg=_model_cfg(),
                         node_params=params).run()
    except Exception as exc:  # recorded per run; one failing run must not stop the campaign
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        row = failed_row(run, msg, worker)
        row["wall_s"] = time.perf_counter() - t0
        return row
    metrics = {m: _number(res.metrics.get(m)) for m in METRICS}
    return {**base_row(run), "status": STATUS_OK, "error": "", "worker": worker, **metrics}


def run_batch(runs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """:func:`run_one` over ``runs``, in order (the body of one Dask task)."""
    return [run_one(r) for r in runs]


def reproduce_command(run: RunSpec, out: str | None = None) -> str:
    """The ``hrsg sim`` command that reruns ``run`` (same scenario, overrides, seed, numbers)."""
    argv = ["hrsg", "sim", "--scenario", run.scenario, "--controller", run.controller,
            "--formulation", run.formulation]
    for item in run.set_items:
        argv += ["--set", item]
    argv += ["--no-compare", "--out", out or f"repro/run_{run.run_id}"]
    return shlex.join(argv)
