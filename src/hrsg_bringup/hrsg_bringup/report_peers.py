"""``hrsg report`` sections: the fault estimators and the controllers side by side (synthetic).

Estimator table (:func:`compute_peers`): every report scenario x estimator (``pinn``, ``rls``,
``ekf``; hrsg_pinn.estimators), each in the in-process closed loop with ``smc``, formulation
``default``, timed. Columns: phi RMSE after warm-up (leaving out ``converge_window_s`` after
each jump, as ``phi_rmse`` of the metrics), convergence after each jump, drift while the valve
is commanded closed (unexcited), and the estimator's CPU time per update, p50 / p99 (thread
CPU time of the bare estimator's ``step``, without validator and guard; not wall clock, which
on a shared machine measures the other processes' load).

Controller table (:func:`controller_table`, from the main grid's documents): IAE, valve
travel, reversals per hour and full strokes per hour of ``smc``, ``pi``, ``pid``, ``pi-ff``,
``pi-ff-ftc``, ``smc-oracle`` per scenario, formulation ``default``.

Targets (:func:`peer_targets`): (1) the default estimator's phi RMSE and convergence no worse
than the best of rls/ekf, every scenario; (2) ``smc`` IAE <= 0.8 x ``pi-ff`` with travel <=
1.5 x, every fault scenario; (3) ``smc`` IAE <= 2.5 x ``smc-oracle`` after an abrupt fault,
<= 1.1 x on a slow degradation (phi ramps); (4) every estimator's update p99 < 5 ms.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_bringup.compare import format_metric
from hrsg_core.metrics import DATA_LABEL
from hrsg_core.names import (
    CONTROLLER_ORACLE,
    CONTROLLER_PI,
    CONTROLLER_PI_FF,
    CONTROLLER_PI_FF_FTC,
    CONTROLLER_PID,
    CONTROLLER_SMC,
    ESTIMATORS,
)
from hrsg_harness.closed_loop import ClosedLoop, percentiles_us
from hrsg_plant_sim.scenario import load_scenario
from hrsg_sweep.engine import Engine

#: Controllers of the controller table, in column order.
TABLE_CONTROLLERS: tuple[str, ...] = (CONTROLLER_SMC, CONTROLLER_PI, CONTROLLER_PID,
                                      CONTROLLER_PI_FF, CONTROLLER_PI_FF_FTC, CONTROLLER_ORACLE)
DEFAULT_ESTIMATOR = ESTIMATORS[0]
P99_LIMIT_US = 5000.0


@dataclass(frozen=True)
class EstimatorJob:
    scenario: str
    estimator: str


class _CpuTimed:
    """An estimator whose ``step`` records its thread CPU time (ns) in ``cpu_ns``; every other
    attribute is the estimator's."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.cpu_ns: list[int] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, meas: Any, est: Any) -> Any:
        t0 = time.thread_time_ns()
        out = self._inner.step(meas, est)
        self.cpu_ns.append(time.thread_time_ns() - t0)
        return out


def run_estimator_job(job: EstimatorJob) -> dict[str, Any]:
    """One timed run of ``smc`` with ``job.estimator`` (in a worker): ``{"job", "row", "error"}``
    with ``row`` the table's values, or ``error`` ``{"type", "message"}``."""
    try:
        sc = load_scenario(job.scenario)
        loop = ClosedLoop(sc, CONTROLLER_SMC, "default", estimator=job.estimator)
        timed = _CpuTimed(loop.pinn.guard.estimator)
        loop.pinn.guard.estimator = timed
        m = loop.run().metrics
        t = percentiles_us(np.asarray(timed.cpu_ns, dtype=np.int64))
        row = {"phi_rmse": m.get("phi_rmse"),
               "converge_s": [j.get("converge_s") for j in m.get("phi_converge_jumps") or []],
               "converge_status": m.get("phi_converge_status"),
               "drift_closed": m.get("phi_drift_closed"), "iae_c_s": m.get("iae_c_s"),
               "p50_us": t["p50_us"], "p99_us": t["p99_us"]}
    except Exception as exc:  # one failed run is reported, never stops the table
        return {"job": job, "row": None, "error": {"type": type(exc).__name__,
                                                   "message": str(exc)}}
    return {"job": job, "row": row, "error": None}


def run_grid(fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any], workers: int,
             prefix: str, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run ``fn`` (``job -> {"row", "error"}``) over dataclass ``jobs`` on the Dask engine of
    ``hrsg sweep``: ``{"rows": {job's field values: row}, "failed": [job's fields + error]}``;
    a task lost with its worker is a failure (TaskLost). Progress lines say ``[prefix i/n]``."""
    rows: dict[tuple[Any, ...], dict[str, Any]] = {}
    failed: list[dict[str, Any]] = []
    if not jobs:
        return {"rows": rows, "failed": failed}
    with Engine(workers=max(1, min(workers, len(jobs)))) as engine:
        for i, (job, r, lost) in enumerate(engine.map_unordered(fn, list(jobs), prefix=prefix),
                                           1):
            fields = dataclasses.asdict(job)
            if lost is not None or r["error"] is not None:
                err = r["error"] if lost is None else {"type": "TaskLost", "message": lost}
                failed.append({**fields, **err})
            else:
                rows[tuple(fields.values())] = r["row"]
            if progress is not None:
                progress(f"[{prefix} {i}/{len(jobs)}] "
                         + " ".join(f"{v:g} s" if isinstance(v, float) else str(v)
                                    for v in fields.values()))
    return {"rows": rows, "failed": failed}


def compute_peers(scenarios: Sequence[str], workers: int,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the estimator grid: ``{"rows": {(scenario, estimator): row}, "failed": [...]}``."""
    jobs = [EstimatorJob(s, e) for s in scenarios for e in ESTIMATORS]
    return run_grid(run_estimator_job, jobs, workers, "estimators", progress)


def _f(v: Any, key: str = "", digits: int = 4) -> str:
    return format_metric(key, v, none="—", digits=digits)


def _converge(row: Mapping[str, Any]) -> str:
    vals = row.get("converge_s") or []
    if not vals:
        return "—"
    return ", ".join("never" if v is None else f"{v:.0f}" for v in vals)


def estimator_table(rows: Mapping[tuple[str, str], Mapping[str, Any]],
                    scenarios: Sequence[str]) -> list[str]:
    """Markdown lines of the estimator table."""
    out = ["| scenario | estimator | phi RMSE | convergence after each jump, s | drift while "
           "closed | update p50 / p99, us |", "|---|---|---|---|---|---|"]
    for sc in scenarios:
        for est in ESTIMATORS:
            r = rows.get((sc, est))
            if r is None:
                continue
            out.append(f"| {sc} | {est} | {_f(r['phi_rmse'], 'phi_rmse')} | {_converge(r)} | "
                       f"{_f(r['drift_closed'], digits=3)} | {r['p50_us']:.0f} / "
                       f"{r['p99_us']:.0f} |")
    return out


def controller_table(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                     scenarios: Sequence[str]) -> list[str]:
    """Markdown lines: per scenario, IAE (degC*s) / valve travel (kg/s) / reversals per hour /
    full strokes per hour of each controller."""
    out = ["| scenario | " + " | ".join(f"{c} IAE / travel / rev/h / strokes/h"
                                        for c in TABLE_CONTROLLERS) + " |",
           "|---|" + "---|" * len(TABLE_CONTROLLERS)]
    for sc in scenarios:
        cells = []
        for c in TABLE_CONTROLLERS:
            d = docs.get((sc, c, "default"))
            cells.append("—" if d is None else
                         f"{_f(d.get('iae_c_s'), 'iae_c_s')} / "
                         f"{_f(d.get('valve_travel_kg_s'), 'valve_travel_kg_s')} / "
                         f"{_f(d.get('valve_reversals_per_h'), digits=3)} / "
                         f"{_f(d.get('valve_strokes_per_h'), digits=3)}")
        out.append(f"| {sc} | " + " | ".join(cells) + " |")
    return out


def fault_kind(scenario: str) -> str:
    """``abrupt`` (a phi jump), ``slow`` (phi ramps, no jump), ``constant`` (phi > 0 fixed),
    ``leak`` (a stuck-open leak, phi = 0) or ``none`` (healthy)."""
    sc = load_scenario(scenario)
    if sc.phi_jumps():
        return "abrupt"
    phi = np.asarray(sc.phi.sample(np.arange(sc.n_samples) * sc.dt_s))
    if float(phi.max()) <= 0.0:
        return "leak" if sc.leak.max() > 0.0 else "none"
    return "slow" if float(phi.max() - phi.min()) > 0.0 else "constant"


def ratio(a: Any, b: Any) -> float:
    """a / b; inf for b <= 0, NaN when either is missing (None)."""
    if a is None or b is None:
        return math.nan
    return float(a) / float(b) if float(b) > 0.0 else math.inf


def _estimator_checks(sc: str, rows: Mapping[tuple[str, str], Mapping[str, Any]],
                      out: list[tuple[str, str, str, str]]) -> None:
    mine = rows.get((sc, DEFAULT_ESTIMATOR))
    peers = [(e, rows[(sc, e)]) for e in ESTIMATORS[1:] if (sc, e) in rows]
    if mine is None or not peers:
        return
    rmse = [(r["phi_rmse"], e) for e, r in peers if r["phi_rmse"] is not None]
    if mine["phi_rmse"] is not None and rmse:
        best, who = min(rmse)
        out.append(("default estimator phi RMSE <= best of rls/ekf", sc,
                    f"{mine['phi_rmse']:.4f} vs {best:.4f} ({who})",
                    "met" if mine["phi_rmse"] <= best else "**not met**"))
    conv = [(max(v if v is not None else math.inf for v in r["converge_s"]), e)
            for e, r in peers if r["converge_s"]]
    if mine["converge_s"] and conv:
        worst_mine = max(v if v is not None else math.inf for v in mine["converge_s"])
        best, who = min(conv)
        out.append(("default estimator convergence <= best of rls/ekf", sc,
                    f"{worst_mine:.0f} s vs {best:.0f} s ({who})",
                    "met" if worst_mine <= best else "**not met**"))


def _controller_checks(sc: str, kind: str, docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                       out: list[tuple[str, str, str, str]]) -> None:
    smc = docs.get((sc, CONTROLLER_SMC, "default"))
    ff = docs.get((sc, CONTROLLER_PI_FF, "default"))
    orc = docs.get((sc, CONTROLLER_ORACLE, "default"))
    if smc is None:
        return
    if ff is not None and kind != "none":
        ri = ratio(smc["iae_c_s"], ff["iae_c_s"])
        rt = ratio(smc["valve_travel_kg_s"], ff["valve_travel_kg_s"])
        out.append(("under faults: smc IAE <= 0.8 x pi-ff, travel <= 1.5 x pi-ff", sc,
                    f"IAE x{ri:.3f}, travel x{rt:.3f}",
                    "met" if ri <= 0.8 and rt <= 1.5 else "**not met**"))
    limit = {"abrupt": 2.5, "slow": 1.1}.get(kind)
    if orc is not None and limit is not None:
        r = ratio(smc["iae_c_s"], orc["iae_c_s"])
        out.append((f"{kind} fault: smc IAE <= {limit} x smc-oracle", sc, f"x{r:.3f}",
                    "met" if r <= limit else "**not met**"))


def peer_targets(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                 rows: Mapping[tuple[str, str], Mapping[str, Any]],
                 kinds: Mapping[str, str]) -> list[tuple[str, str, str, str]]:
    """Rows ``(target, scenario, measured, met / **not met**)`` (module docstring)."""
    out: list[tuple[str, str, str, str]] = []
    for sc, kind in kinds.items():
        _estimator_checks(sc, rows, out)
        _controller_checks(sc, kind, docs, out)
    for est in ESTIMATORS:
        p99 = [r["p99_us"] for (s, e), r in rows.items() if e == est]
        if p99:
            worst = max(p99)
            out.append((f"{est} update p99 < {P99_LIMIT_US / 1000:g} ms", "all",
                        f"worst {worst / 1000:.2f} ms", "met" if worst < P99_LIMIT_US
                        else "**not met**"))
    return out


def render_peers(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                 peers: Mapping[str, Any] | None, scenarios: Sequence[str],
                 kinds: Mapping[str, str] | None = None) -> str:
    """The two sections and their target checks as markdown (``""`` if nothing to show);
    ``kinds``: :func:`fault_kind` of each scenario (computed if None)."""
    if not scenarios:
        return ""
    rows = peers["rows"] if peers is not None else {}
    out = ["", "## Controllers side by side", "",
           f"Formulation `default`, {DATA_LABEL}. `pi-ff` = the tuned PI plus the model "
           "feedforward the default SMC uses (what plants run); `pi-ff-ftc` = `pi-ff` divided "
           "by (1 - phi_hat + eps) with the running estimator's phi_hat.", ""]
    out += controller_table(docs, scenarios)
    if rows:
        out += ["", "## Fault estimators side by side", "",
                "`smc`, formulation `default`, with each estimator (`--estimator`). Update "
                "time: thread CPU time of one estimator step (single-threaded harness).", ""]
        out += estimator_table(rows, scenarios)
    if kinds is None:
        kinds = {sc: fault_kind(sc) for sc in scenarios}
    checks = peer_targets(docs, rows, kinds)
    if checks:
        out += ["", "### Targets of the fair-peers issue", "",
                "| target | scenario | measured | status |", "|---|---|---|---|"]
        out += ["| " + " | ".join(c) + " |" for c in checks]
    for f in (peers or {}).get("failed", []):
        out.append(f"\nEstimator run failed: {f['scenario']} {f['estimator']}: {f['type']}: "
                   f"{f['message']}")
    return "\n".join(out) + "\n"
