"""Side-by-side summary of runs: ``python -m hrsg_bringup.compare DIR [DIR ...]``.

Reads each run directory's metrics.json (written by ``hrsg sim`` or ``hrsg run``) and prints a
markdown table, one column per run.
"""
from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROWS: tuple[tuple[str, str], ...] = (
    ("iae_c_s", "IAE, degC*s"),
    ("ise_c2_s", "ISE, degC^2*s"),
    ("max_abs_err_c", "max abs(x1 - ref), degC"),
    ("frac_within_1c", "fraction within +-1 degC"),
    ("overshoot_c", "overshoot, degC"),
    ("spray_kg", "spray water, kg"),
    ("valve_travel_kg_s", "valve travel, kg/s"),
    ("phi_rmse", "phi_hat RMSE"),
    ("phi_converge_s", "phi_hat convergence, s"),
    ("x2_rmse_c", "x2_hat RMSE, degC"),
    ("rtf", "real-time factor"),
)


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def summary_table(run_dirs: Sequence[Path]) -> str:
    """Markdown table of the runs' metrics (missing metrics shown as '-')."""
    metrics = [json.loads((Path(d) / "metrics.json").read_text()) for d in run_dirs]
    head = ["metric"] + [f"{m.get('controller', '?')} ({Path(d).name})" for m, d in zip(metrics, run_dirs)]
    lines = [f"Scenario: {metrics[0].get('scenario', '?')} — {metrics[0].get('data', 'synthetic')}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, label in ROWS:
        lines.append("| " + " | ".join([label] + [_fmt(m.get(key)) for m in metrics]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m hrsg_bringup.compare RUN_DIR [RUN_DIR ...]", file=sys.stderr)
        return 2
    try:
        print(summary_table([Path(a) for a in args]))
    except (OSError, json.JSONDecodeError) as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
