"""``hrsg report``: every shipped scenario x controller x formulation, in-process, synthetic data.

Writes into the output directory (default docs/results):

* ``results.md`` — "synthetic data" header, the full metrics table, a paper-vs-default
  side-by-side of the SMC, the check of the issue's targets (met / not met, with numbers), the
  controllers and the fault estimators side by side (:mod:`hrsg_bringup.report_peers`) and,
  per faulty scenario, the default against pi-ff, pi-ff-ftc and the oracle at every sample
  period (:mod:`hrsg_bringup.report_dt`);
* ``results.json`` — every run's metrics document (as in ``hrsg sim``'s metrics.json);
* ``figures/*.png`` — the six paper figures for the default scenario (when it is run) and the
  valve-duty trade-off (:mod:`hrsg_bringup.report_valve`) when the grid has two controllers or more.

Scenarios: config/scenarios/*.yaml except the test-only :data:`TEST_ONLY_SCENARIOS`. Runs are
spread over at most 2 worker processes, one thread each, by the Dask engine of ``hrsg sweep``
(:class:`hrsg_sweep.engine.Engine`: an embedded LocalCluster on 127.0.0.1).

The seven target checks: docs/method-notes.md, "Command line and tools", ``hrsg_bringup/report.py``.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_bringup.compare import format_metric
from hrsg_bringup.report_dt import compute_periods, period_scenarios, sample_period_section
from hrsg_bringup.report_peers import compute_peers, fault_kind, render_peers
from hrsg_bringup.report_valve import FIGURE as VALVE_FIGURE
from hrsg_bringup.report_valve import plot_tradeoff, valve_section
from hrsg_core.metrics import DATA_LABEL, json_safe, metrics_document
from hrsg_core.names import CONTROLLER_ORACLE
from hrsg_harness.closed_loop import CONTROLLERS, FORMULATIONS, run_closed_loop
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import DEFAULT_SCENARIO, list_scenarios, load_scenario
from hrsg_sweep.engine import Engine

TEST_ONLY_SCENARIOS: tuple[str, ...] = ("short_test",)
MAX_WORKERS = 2

TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("iae_c_s", "IAE degC*s"),
    ("max_abs_err_c", "max err degC"),
    ("frac_within_1c", "within 1 C, %"),
    ("valve_travel_kg_s", "travel kg/s"),
    ("valve_reversals_per_h", "reversals/h"),
    ("valve_strokes_per_h", "strokes/h"),
    ("frac_at_rate_limit", "at rate limit, %"),
    ("x1_osc_index", "x1 osc. index"),
    ("spray_kg", "spray kg"),
    ("phi_rmse", "phi RMSE"),
    ("phi_converge_s", "phi conv s"),
    ("x2_rmse_c", "x2 RMSE degC"),
)


def report_scenarios() -> list[str]:
    """Shipped scenarios the report runs (all but the test-only ones)."""
    return [s for s in list_scenarios() if s not in TEST_ONLY_SCENARIOS]


@dataclass(frozen=True)
class Job:
    scenario: str
    controller: str
    formulation: str
    keep_trace: bool = False


def run_job(job: Job) -> dict[str, Any]:
    """Run one job (in a worker).

    Returns ``{"job", "doc": metrics document, "trace": Trace | None, "error": None}``, or on any
    exception ``doc`` None and ``error`` = ``{"type", "message", "traceback"}`` (plain strings:
    exceptions themselves need not survive pickling back to the parent, and one failed run must
    not stop or hang the grid).
    """

    try:
        sc = load_scenario(job.scenario)
        res = run_closed_loop(sc, job.controller, job.formulation)
        doc = metrics_document(res.metrics, sc, job.controller, job.formulation)
    except Exception as exc:  # reported per run in results.md / results.json
        return {"job": job, "doc": None, "trace": None,
                "error": {"type": type(exc).__name__, "message": str(exc),
                          "traceback": traceback.format_exc()}}
    return {"job": job, "doc": doc, "trace": res.trace if job.keep_trace else None,
            "error": None}


def _fmt(v: Any, digits: int = 4, key: str = "") -> str:
    return format_metric(key, v, none="—", digits=digits)


def valve_range_allows(scenario_name: str) -> tuple[bool, str]:
    """Whether the quasi-steady command holding the setpoint stays in [0, u_max] after warm-up."""
    sc = load_scenario(scenario_name)
    cfg = load_model_config()
    dem = Plant(sc, cfg).quasi_steady_demand()
    m = dem["t_s"] >= sc.warmup_s
    u = dem["u_cmd_needed_kg_s"][m]
    u_max = cfg.valve.u_max_kg_s
    lo, hi = float(np.min(u)), float(np.max(u))
    if lo < 0.0:
        return False, (f"needs a command down to {lo:.2f} kg/s < 0 (spray through the leak / "
                       f"heat deficit: spray can only cool)")
    if hi > u_max:
        return False, f"needs up to {hi:.2f} kg/s > u_max = {u_max:g} kg/s"
    return True, f"needed command {lo:.2f} .. {hi:.2f} kg/s within [0, {u_max:g}]"


def _scenario_facts(name: str) -> dict[str, Any]:
    sc = load_scenario(name)
    mismatch = any(abs(v - 1.0) > 1e-12 for v in sc.plant_mismatch.values())
    faulty = sc.phi.max() > 0.0 or sc.leak.max() > 0.0
    allows, why = valve_range_allows(name)
    return {"mismatch": mismatch, "faulty": faulty, "jumps": len(sc.phi_jumps()) > 0,
            "leak": sc.leak.max() > 0.0, "valve_allows": allows, "valve_why": why,
            "duration_s": sc.duration_s}


def _check(rows: list[tuple[str, str, str, str]], target: str, scenario: str, measured: str,
           ok: bool | None) -> None:
    status = "n/a" if ok is None else ("met" if ok else "**not met**")
    rows.append((target, scenario, measured, status))


def target_checks(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                  facts: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, str, str, str]]:
    """Rows ``(target, scenario, measured, met / not met / n/a)`` (module docstring)."""
    rows: list[tuple[str, str, str, str]] = []
    for sc, f in facts.items():
        smc = docs.get((sc, "smc", "default"))
        if smc is None:
            continue
        lim = 0.06 if f["mismatch"] else 0.03
        v = smc.get("phi_rmse")
        _check(rows, f"phi RMSE <= {lim:g} after convergence", sc, f"{_fmt(v, 3)}"
               + (" (leak: outside the multiplicative model)" if f["leak"] else ""),
               None if v is None else v <= lim)
        if f["jumps"]:
            v = smc.get("phi_converge_s")
            status = smc.get("phi_converge_status")
            _check(rows, "convergence <= 150 s after an abrupt fault", sc,
                   f"{_fmt(v, 4)} s" if v is not None else f"never ({status})",
                   v is not None and v <= 150.0)
        v = smc.get("phi_drift_closed")
        _check(rows, "phi_hat drift < 0.02 while valve closed", sc,
               "valve never closed after warm-up" if v is None else f"{_fmt(v, 3)}",
               None if v is None else v < 0.02)
        v = smc.get("x2_rmse_c")
        _check(rows, "x2 RMSE <= 0.5 degC", sc, f"{_fmt(v, 3)} degC",
               None if v is None else v <= 0.5)
        orc = docs.get((sc, CONTROLLER_ORACLE, "default"))
        if orc is not None:
            a, b = smc["iae_c_s"], orc["iae_c_s"]
            ratio = a / b if b > 0 else math.inf
            _check(rows, "SMC IAE within 5 % of smc-oracle", sc,
                   f"{_fmt(a)} vs {_fmt(b)} (x{ratio:.3f})", a <= 1.05 * b)
        pi = docs.get((sc, "pi", "default"))
        if pi is not None and f["faulty"]:
            a, b = smc["iae_c_s"], pi["iae_c_s"]
            ta, tb = smc["valve_travel_kg_s"], pi["valve_travel_kg_s"]
            ri = a / b if b > 0 else math.inf
            rt = ta / tb if tb > 0 else math.inf
            _check(rows, "under faults: SMC IAE <= 0.8 x PI, travel <= 1.5 x PI", sc,
                   f"IAE x{ri:.3f} ({_fmt(a)} vs {_fmt(b)}), travel x{rt:.3f} "
                   f"({_fmt(ta)} vs {_fmt(tb)})", ri <= 0.8 and rt <= 1.5)
        v = smc.get("frac_within_1c")
        if f["valve_allows"]:
            _check(rows, "100 % within +-1 degC after warm-up", sc,
                   f"{_fmt(None if v is None else 100.0 * v, 5)} %", v is not None and v >= 1.0)
        else:
            _check(rows, "100 % within +-1 degC after warm-up", sc,
                   f"{_fmt(None if v is None else 100.0 * v, 5)} %; valve range does not allow: "
                   f"{f['valve_why']}", None)
    return rows


def render_markdown(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                    facts: Mapping[str, Mapping[str, Any]], *, wall_s: float,
                    figures: Sequence[str], default_scenario: str,
                    failed: Sequence[Mapping[str, Any]] = ()) -> str:
    """The results.md text (``failed``: runs that raised, listed with their error)."""
    scen = list(facts)
    out: list[str] = [
        "# Results — synthetic data",
        "",
        f"**All numbers below come from the simulator ({DATA_LABEL}); none is plant data.** "
        "The plant, its disturbances and faults are our documented synthetic reconstruction "
        "(config/plant.yaml, config/scenarios/*.yaml).",
        "",
        f"Generated by `hrsg report` on {_dt.date.today().isoformat()} "
        f"({len(docs)} runs, {wall_s:.0f} s wall). Metrics after each scenario's warm-up, on the "
        "true x1; definitions in `hrsg_bringup/metrics.py`. `—` = undefined (e.g. no fault jump).",
        "",
        "## All runs",
        "",
    ]
    head = ["scenario", "controller", "formulation"] + [lbl for _, lbl in TABLE_COLUMNS]
    out.append("| " + " | ".join(head) + " |")
    out.append("|" + "---|" * len(head))
    for sc in scen:
        for c in CONTROLLERS:
            for fm in FORMULATIONS:
                d = docs.get((sc, c, fm))
                if d is None:
                    continue
                vals = [_fmt(d.get(k), key=k) for k, _ in TABLE_COLUMNS]
                out.append("| " + " | ".join([sc, c, fm] + vals) + " |")
    out += ["", "## SMC: paper formulation vs default, side by side", "",
            "`paper` = eq. 3-7 as printed; `default` = measured-signal PINN residual, excitation "
            "gate, anchored regularisation (docs/method-notes.md).", ""]
    keys = ("iae_c_s", "max_abs_err_c", "frac_within_1c", "valve_travel_kg_s", "phi_rmse",
            "phi_converge_s", "x2_rmse_c")
    labels = dict(TABLE_COLUMNS)
    head = ["scenario"] + [f"{labels[k]} paper / default" for k in keys]
    out.append("| " + " | ".join(head) + " |")
    out.append("|" + "---|" * len(head))
    for sc in scen:
        p, d = docs.get((sc, "smc", "paper")), docs.get((sc, "smc", "default"))
        if p is None or d is None:
            continue
        out.append("| " + " | ".join([sc] + [f"{_fmt(p.get(k), key=k)} / {_fmt(d.get(k), key=k)}"
                                             for k in keys]) + " |")
    out += ["", "## Targets of the issue", "",
            "Checked on `smc`, formulation `default`, honestly: a target not met is marked so.",
            "", "| target | scenario | measured | status |", "|---|---|---|---|"]
    for row in target_checks(docs, facts):
        out.append("| " + " | ".join(row) + " |")
    n_met = sum(1 for r in target_checks(docs, facts) if r[3] == "met")
    n_not = sum(1 for r in target_checks(docs, facts) if r[3] != "met" and r[3] != "n/a")
    out += ["", f"{n_met} checks met, {n_not} not met."]
    if failed:
        out += ["", "## Failed runs", "", "These runs raised an error; their rows are missing "
                "above and no target involving them is checked.", "",
                "| scenario | controller | formulation | error |", "|---|---|---|---|"]
        for f in failed:
            msg = str(f["message"]).replace("|", "\\|").replace("\n", " ")
            out.append(f"| {f['scenario']} | {f['controller']} | {f['formulation']} | "
                       f"{f['type']}: {msg} |")
    if figures:
        out += ["", f"## Figures (scenario `{default_scenario}`, SMC default vs PID, synthetic)",
                ""]
        for fig in figures:
            out.append(f"![{Path(fig).stem}](figures/{Path(fig).name})")
    out.append("")
    return "\n".join(out)


def compute_report(*, scenarios: Sequence[str] | None = None,
                   controllers: Sequence[str] = CONTROLLERS,
                   formulations: Sequence[str] = FORMULATIONS, workers: int = MAX_WORKERS,
                   default_scenario: str = DEFAULT_SCENARIO,
                   progress: Any = None) -> dict[str, Any]:
    """Run the grid (nothing written). Returns ``{"docs": {(scenario, controller, formulation):
    doc}, "wall_s", "facts", "failed": [runs that raised, with type/message/traceback],
    "plots_for": the scenario of the figures or None, "traces": {controller: trace},
    "peers": the estimator grid, "periods": the per-period grid (:mod:`hrsg_bringup.report_dt`)
    or None}``.
    ConfigError for an unknown or invalid scenario before anything runs."""
    t0 = time.perf_counter()
    names = list(scenarios) if scenarios is not None else report_scenarios()
    facts = {n: _scenario_facts(n) for n in names}   # validates every scenario first
    plots_for = default_scenario if default_scenario in names else None
    jobs = [Job(s, c, f, keep_trace=(s == plots_for and f == "default" and c in ("smc", "pid")))
            for s in names for c in controllers for f in formulations]
    # Longest runs first so the two workers finish together.
    jobs.sort(key=lambda j: -facts[j.scenario]["duration_s"])
    workers = max(1, min(int(workers), MAX_WORKERS, len(jobs)))
    results: list[dict[str, Any]] = []

    with Engine(workers=workers) as engine:
        for i, (job, r, lost) in enumerate(engine.map_unordered(run_job, jobs, prefix="report"), 1):
            if lost is not None:     # the task's worker died too often (hrsg_sweep.engine)
                r = {"job": job, "doc": None, "trace": None,
                     "error": {"type": "TaskLost", "message": lost, "traceback": ""}}
            results.append(r)
            if progress is not None:
                j, d = r["job"], r["doc"]
                what = (f"IAE {_fmt(d['iae_c_s'])}, wall {_fmt(d['wall_s'], 3)} s" if d is not None
                        else f"FAILED: {r['error']['type']}: {r['error']['message']}")
                progress(f"[{i}/{len(jobs)}] {j.scenario} {j.controller} {j.formulation}: {what}")
    failed = [{"scenario": r["job"].scenario, "controller": r["job"].controller,
               "formulation": r["job"].formulation, **r["error"]}
              for r in results if r["error"] is not None]
    ok = [r for r in results if r["doc"] is not None]
    docs = {(r["doc"]["scenario"], r["doc"]["controller"], r["doc"]["formulation"]): r["doc"]
            for r in ok}
    traces = {(r["doc"]["controller"]): r["trace"] for r in ok if r["trace"] is not None}
    peers = compute_peers(names, workers, progress) if "smc" in controllers else None
    periods = None
    if "smc" in controllers:
        kinds = {n: fault_kind(n) for n in names}
        periods = compute_periods(period_scenarios(kinds, {n: facts[n]["duration_s"]
                                                           for n in names}), workers, progress)
    return {"docs": docs, "wall_s": time.perf_counter() - t0, "facts": facts, "failed": failed,
            "plots_for": plots_for if "smc" in traces else None, "traces": traces,
            "peers": peers, "periods": periods}


def write_report(res: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """Write results.md, results.json and (if the grid ran the default scenario's SMC)
    figures/ of a :func:`compute_report` result into ``out_dir``; returns the figure paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    docs, traces, plots_for = res["docs"], res["traces"], res["plots_for"]
    paths: list[Path] = []
    if plots_for is not None:
        from hrsg_bringup.plots import plot_paper_figures  # lazy: matplotlib

        sc = load_scenario(plots_for)
        paths = list(plot_paper_figures(traces["smc"], out / "figures", controller="smc",
                                        subtitle=f"scenario {plots_for}, formulation default",
                                        pid_trace=traces.get("pid"), warmup_s=sc.warmup_s,
                                        u_max_kg_s=load_model_config().valve.u_max_kg_s))
    scen = list(res["facts"])
    kinds = {sc: fault_kind(sc) for sc in scen}
    valve_fig = None
    if len({k[1] for k in docs}) > 1:        # a trade-off needs two controllers at least
        valve_fig = plot_tradeoff(docs, scen, out / "figures" / VALVE_FIGURE)
    ordered = [docs[k] for k in sorted(docs)]
    (out / "results.json").write_text(json.dumps(
        json_safe({"data": DATA_LABEL, "runs": ordered, "failed": res["failed"]}), indent=1,
        allow_nan=False) + "\n")
    (out / "results.md").write_text(render_markdown(
        docs, res["facts"], wall_s=res["wall_s"], figures=[str(p) for p in paths],
        default_scenario=plots_for or "", failed=res["failed"])
        + render_peers(docs, res.get("peers"), scen, kinds)
        + valve_section(docs, scen, kinds, VALVE_FIGURE if valve_fig is not None else None)
        + sample_period_section(res.get("periods"), kinds))
    return paths + ([valve_fig] if valve_fig is not None else [])
