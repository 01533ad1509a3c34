"""``hrsg report`` section: the controllers after faults at every sample period (synthetic).

:func:`compute_periods` runs the in-process closed loop (formulation ``default``) of each of
:data:`DT_CONTROLLERS` on every faulty scenario of the report (:func:`period_scenarios`) at
each sample period of :data:`PERIODS_S` (all within
:data:`hrsg_core.config.SAMPLE_PERIOD_RANGE_S`; the scenario's ``dt_s`` overridden), spread over
the Dask engine of ``hrsg sweep``. :func:`period_targets` judges, at every period: ``smc`` IAE
<= 0.8 x ``pi-ff`` on every faulty scenario and <= 2.5 x ``smc-oracle`` after an abrupt fault.
:func:`sample_period_section` renders one table per scenario and the target lines, or ``""``
when no scenario qualifies.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hrsg_bringup.compare import format_metric
from hrsg_bringup.report_peers import ratio, run_grid
from hrsg_core.config import SAMPLE_PERIOD_RANGE_S, check_sample_period
from hrsg_core.metrics import DATA_LABEL
from hrsg_core.names import (
    CONTROLLER_ORACLE,
    CONTROLLER_PI_FF,
    CONTROLLER_PI_FF_FTC,
    CONTROLLER_SMC,
)
from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.scenario import load_scenario

#: Sample periods of the tables, s.
PERIODS_S: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0, 10.0)
#: Controllers of the tables: the default, its fair peers and the oracle-phi SMC.
DT_CONTROLLERS: tuple[str, ...] = (CONTROLLER_SMC, CONTROLLER_PI_FF, CONTROLLER_PI_FF_FTC,
                                   CONTROLLER_ORACLE)
#: Scenarios longer than this are left out (at 0.5 s a 4-day run is 691 200 samples), s.
MAX_DURATION_S = 4.0 * 3600.0
#: Target ratios: smc IAE against pi-ff (every faulty scenario), against smc-oracle (abrupt).
PI_FF_LIMIT = 0.8
ORACLE_LIMIT_ABRUPT = 2.5
_KEYS = ("iae_c_s", "max_abs_err_c", "valve_travel_kg_s", "valve_reversals_per_h", "phi_rmse",
         "phi_converge_s")


@dataclass(frozen=True)
class PeriodJob:
    scenario: str
    controller: str
    dt_s: float


def run_period_job(job: PeriodJob) -> dict[str, Any]:
    """One run (in a worker): ``{"job", "row": {key: value of _KEYS}, "error"}``; on any
    exception ``row`` None and ``error`` ``{"type", "message"}``."""
    try:
        sc = load_scenario(job.scenario, [f"dt_s={job.dt_s}"])
        m = run_closed_loop(sc, job.controller, "default").metrics
        row = {k: m.get(k) for k in _KEYS}
    except Exception as exc:  # one failed run is reported, never stops the table
        return {"job": job, "row": None, "error": {"type": type(exc).__name__,
                                                   "message": str(exc)}}
    return {"job": job, "row": row, "error": None}


def period_scenarios(kinds: Mapping[str, str],
                     durations_s: Mapping[str, float]) -> list[str]:
    """The scenarios of the tables: a fault (``kinds[sc] != "none"``, see
    :func:`hrsg_bringup.report_peers.fault_kind`) and at most :data:`MAX_DURATION_S` long."""
    return [sc for sc, k in kinds.items()
            if k != "none" and float(durations_s[sc]) <= MAX_DURATION_S]


def compute_periods(scenarios: Sequence[str], workers: int,
                    progress: Callable[[str], None] | None = None,
                    periods_s: Sequence[float] = PERIODS_S,
                    controllers: Sequence[str] = DT_CONTROLLERS) -> dict[str, Any]:
    """Run the grid: ``{"rows": {(scenario, controller, dt_s): row}, "failed": [...]}``.
    Raises ConfigError for a period outside SAMPLE_PERIOD_RANGE_S before anything runs."""
    for dt in periods_s:
        check_sample_period(float(dt), "(report)")
    jobs = [PeriodJob(s, c, float(dt)) for s in scenarios for dt in periods_s
            for c in controllers]
    # longest runs (most samples) first so the workers finish together
    n = {s: load_scenario(s).duration_s for s in scenarios}
    jobs.sort(key=lambda j: -n[j.scenario] / j.dt_s)
    return run_grid(run_period_job, jobs, workers, "periods", progress)


def period_targets(rows: Mapping[tuple[str, str, float], Mapping[str, Any]],
                   kinds: Mapping[str, str]) -> list[tuple[str, str, str, str]]:
    """Rows ``(target, scenario, measured at each period, met / **not met**)``: met only when
    the ratio holds at every period that ran."""
    out: list[tuple[str, str, str, str]] = []
    periods = sorted({k[2] for k in rows})
    for sc, kind in kinds.items():
        checks = [(CONTROLLER_PI_FF, PI_FF_LIMIT)] if kind != "none" else []
        if kind == "abrupt":
            checks.append((CONTROLLER_ORACLE, ORACLE_LIMIT_ABRUPT))
        for peer, limit in checks:
            got = [(dt, ratio(rows[(sc, CONTROLLER_SMC, dt)]["iae_c_s"],
                               rows[(sc, peer, dt)]["iae_c_s"]))
                   for dt in periods
                   if (sc, CONTROLLER_SMC, dt) in rows and (sc, peer, dt) in rows]
            if not got:
                continue
            ok = all(r <= limit for _, r in got)
            out.append((f"smc IAE <= {limit:g} x {peer} at every dt", sc,
                        ", ".join(f"{dt:g} s: x{r:.2f}" for dt, r in got),
                        "met" if ok else "**not met**"))
    return out


def _f(v: Any, key: str, digits: int = 4) -> str:
    return format_metric(key, v, none="—", digits=digits)


def sample_period_section(periods: Mapping[str, Any] | None,
                          kinds: Mapping[str, str]) -> str:
    """The markdown section (leading blank line), or "" without rows."""
    rows = (periods or {}).get("rows") or {}
    if not rows:
        return ""
    lo, hi = SAMPLE_PERIOD_RANGE_S
    scen = [sc for sc in kinds if any(k[0] == sc for k in rows)]
    out = ["", f"## After faults, at every sample period ({DATA_LABEL})", "",
           f"Formulation `default`; every faulty scenario of at most {MAX_DURATION_S / 3600:g} h "
           f"at each period of the supported range [{lo}, {hi}] s (the scenario's dt_s "
           "overridden; windows and filters are set in seconds). `smc` is the default (SMC + "
           "the default estimator); ratios are smc's IAE over the peer's at the same period.", ""]
    for sc in scen:
        out += [f"### `{sc}` ({kinds[sc]} fault)", "",
                "| dt_s, s | controller | IAE, degC*s | max error, degC | travel, kg/s | "
                "reversals/h | phi_hat RMSE | phi converged after, s | smc IAE / this |",
                "|---|---|---|---|---|---|---|---|---|"]
        for dt in sorted({k[2] for k in rows if k[0] == sc}):
            smc = rows.get((sc, CONTROLLER_SMC, dt))
            for c in DT_CONTROLLERS:
                r = rows.get((sc, c, dt))
                if r is None:
                    continue
                rel = ("—" if c == CONTROLLER_SMC or smc is None
                       else f"x{ratio(smc['iae_c_s'], r['iae_c_s']):.2f}")
                est = c in (CONTROLLER_SMC, CONTROLLER_PI_FF_FTC)
                out.append(
                    f"| {dt:g} | {c} | {_f(r['iae_c_s'], 'iae_c_s')} | "
                    f"{_f(r['max_abs_err_c'], 'max_abs_err_c')} | "
                    f"{_f(r['valve_travel_kg_s'], 'valve_travel_kg_s')} | "
                    f"{_f(r['valve_reversals_per_h'], 'valve_reversals_per_h', 3)} | "
                    f"{_f(r['phi_rmse'] if est else None, 'phi_rmse')} | "
                    f"{_f(r['phi_converge_s'] if est else None, 'phi_converge_s')} | {rel} |")
        out.append("")
    checks = period_targets(rows, {sc: kinds[sc] for sc in scen})
    if checks:
        out += ["### Targets at every sample period", "",
                "| target | scenario | measured | status |", "|---|---|---|---|"]
        out += ["| " + " | ".join(c) + " |" for c in checks]
        out.append("")
    for f in (periods or {}).get("failed", []):
        out.append(f"Run failed: {f['scenario']} {f['controller']} dt {f['dt_s']:g} s: "
                   f"{f['type']}: {f['message']}\n")
    return "\n".join(out)
