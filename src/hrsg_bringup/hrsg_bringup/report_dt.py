"""``hrsg report`` section: phi_hat RMSE of SMC + PINN against the sample period (synthetic).

:func:`phi_rmse_by_period` runs the in-process closed loop (``smc``, formulation ``default``) on
one scenario at each sample period of :data:`PERIODS_S` (all within
:data:`hrsg_core.config.SAMPLE_PERIOD_RANGE_S`); :func:`sample_period_section` renders the
markdown table, or ``""`` when the report's grid does not include that scenario.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from hrsg_bringup.compare import format_metric
from hrsg_core.config import SAMPLE_PERIOD_RANGE_S
from hrsg_core.metrics import DATA_LABEL
from hrsg_harness.closed_loop import run_closed_loop
from hrsg_plant_sim.scenario import load_scenario

#: The scenario of the table (an abrupt fault: the estimator must converge, then hold).
SCENARIO = "abrupt_571"
#: Sample periods of the table, s.
PERIODS_S: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0, 10.0)
_KEYS = ("phi_rmse", "phi_converge_s", "iae_c_s", "max_abs_err_c")


def phi_rmse_by_period(scenario: str = SCENARIO,
                       periods_s: Sequence[float] = PERIODS_S) -> list[dict[str, Any]]:
    """One row per period: ``{"dt_s", "phi_rmse", "phi_converge_s", "iae_c_s",
    "max_abs_err_c"}`` of ``smc`` / ``default`` on ``scenario`` with ``dt_s`` overridden.
    Raises ConfigError for a period outside SAMPLE_PERIOD_RANGE_S."""
    rows = []
    for dt in periods_s:
        metrics = run_closed_loop(load_scenario(scenario, [f"dt_s={dt}"]), "smc").metrics
        rows.append({"dt_s": float(dt), **{k: metrics.get(k) for k in _KEYS}})
    return rows


def sample_period_section(scenarios: Mapping[str, Any] | Sequence[str]) -> str:
    """The markdown section (leading blank line), or "" if :data:`SCENARIO` is not among
    ``scenarios`` (the report grid's scenario names)."""
    if SCENARIO not in scenarios:
        return ""
    lo, hi = SAMPLE_PERIOD_RANGE_S
    out = ["", f"## Sample period: SMC + PINN on `{SCENARIO}` ({DATA_LABEL})", "",
           f"Formulation `default`, every period in the supported range [{lo}, {hi}] s "
           "(windows and filters are set in seconds; other periods are refused).", "",
           "| dt_s, s | phi_hat RMSE | phi converged after, s | IAE, degC*s | max error, degC |",
           "|---|---|---|---|---|"]
    for r in phi_rmse_by_period():
        out.append(f"| {r['dt_s']:g} | " + " | ".join(
            format_metric(k, r[k], none="—", digits=4) for k in _KEYS) + " |")
    out.append("")
    return "\n".join(out)
