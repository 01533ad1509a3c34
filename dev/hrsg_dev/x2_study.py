"""What an attemperator-outlet (x2) transmitter buys: runs with x2 estimated beside x2 measured.

``python -m hrsg_dev.x2_study [--out FILE.md] [--cases TEXT] [--controllers smc,pi-ff-ftc]``
runs every case of :data:`CASES` in the in-process closed loop (shipped config) three times:
without an x2 transmitter (the observer estimates x2 from x1), with an ideal one
(``sensor.x2_measured=true``, noise 0.1 degC) and with a lagging one (``sensor.x2_lag_s=10``),
and prints / writes a markdown table: phi RMSE and convergence, x2 RMSE of the observer, IAE over
the whole run and over the 600 s after the fault's onset, and valve reversals per hour. Every
number is measured here on SYNTHETIC data.
"""
from __future__ import annotations

import argparse
import copy
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_core.metrics import DATA_LABEL
from hrsg_dev.valve_study import Case

#: The transmitter variants: name, scenario overrides, the PINN's ``default.x2_lag_s`` (the
#: transmitter time constant the site states; the residual undoes it).
VARIANTS: tuple[tuple[str, tuple[str, ...], float], ...] = (
    ("x2 estimated", (), 0.0),
    ("x2 measured", ("sensor.x2_measured=true",), 0.0),
    ("x2 measured, TT lag 10 s, lag not stated", ("sensor.x2_measured=true",
                                                  "sensor.x2_lag_s=10"), 0.0),
    ("x2 measured, TT lag 10 s, stated", ("sensor.x2_measured=true", "sensor.x2_lag_s=10"),
     10.0),
)
#: Seconds after the fault's onset over which ``iae_after_fault_c_s`` integrates.
AFTER_FAULT_S = 600.0
#: Columns of the table: key, heading.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("phi_rmse", "phi RMSE"), ("phi_converge_s", "phi conv., s"),
    ("x2_rmse_c", "x2 RMSE, degC"), ("iae_c_s", "IAE, degC*s"),
    ("iae_after_fault_c_s", f"IAE {AFTER_FAULT_S:.0f} s after the fault"),
    ("valve_reversals_per_h", "reversals/h"),
)


CASES: tuple[Case, ...] = (
    Case("abrupt 0 -> 0.571", "abrupt_571"),
    Case("1 h degradation", "pareh_sar_valve_degradation_1h"),
    Case("load and inlet steps, phi 0.4", "load_inlet_steps_phi04"),
    Case("model mismatch 2 %", "mismatch_2pct"),
    Case("realistic plant, abrupt (lumped, lag, stiction)", "realistic_abrupt_s2_tw20_n6"),
    Case("realistic plant, degradation (S 4 %, TW 30 s, 8 cells)",
         "realistic_degradation_s4_tw30_n8"),
    Case("realistic plant, healthy (S 4 %, TW 30 s, 8 cells)", "realistic_healthy_s4_tw30_n8"),
    Case("healthy", "healthy"),
)
CONTROLLERS: tuple[str, ...] = ("smc", "pi-ff-ftc")


def fault_onset_s(t_s: np.ndarray, phi: np.ndarray) -> float | None:
    """First time the true phi leaves its initial value by more than 0.01 (None: never)."""
    moved = np.flatnonzero(np.abs(phi - phi[0]) > 0.01)
    return float(t_s[moved[0]]) if moved.size else None


def run_case(case: Case, variant: Sequence[str], controller: str,
             x2_lag_s: float = 0.0) -> dict[str, Any]:
    """Metrics of one case, transmitter variant (scenario overrides, the PINN's stated
    transmitter lag) and controller, plus ``iae_after_fault_c_s``."""
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_harness.run_inputs import load_node_params
    from hrsg_plant_sim.scenario import load_scenario

    params: dict[str, Any] = copy.deepcopy(load_node_params())
    params["hrsg_pinn"]["default"]["x2_lag_s"] = x2_lag_s
    result = ClosedLoop(load_scenario(case.scenario, [*case.sets, *variant]), controller,
                        node_params=params).run()
    m = dict(result.metrics)
    tr = result.trace
    t, phi = np.asarray(tr["t_s"]), np.asarray(tr["phi"])
    onset = fault_onset_s(t, phi)
    m["iae_after_fault_c_s"] = None
    if onset is not None:
        err = np.abs(np.asarray(tr["x1_c"]) - np.asarray(tr["x1_ref_c"]))
        sel = (t >= onset) & (t < onset + AFTER_FAULT_S)
        m["iae_after_fault_c_s"] = float(np.sum(err[sel]) * float(np.median(np.diff(t))))
    return m


def _cell(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def render(rows: Sequence[tuple[Case, str, str, Mapping[str, Any]]]) -> str:
    """The markdown table of ``rows`` (case, controller, variant, metrics)."""
    out = [f"# What an x2 transmitter buys — {DATA_LABEL}", "",
           "`python -m hrsg_dev.x2_study`; in-process closed loop, formulation `default`, "
           "shipped config/nodes.yaml. x2 estimated: the observer's eq. 3 from x1 alone; x2 "
           "measured: scenario `sensor.x2_measured: true` (noise 0.1 degC), the observer "
           "injects e2 and the PINN's residual is the SG fit of the measured x2; TT lag 10 s: "
           "`sensor.x2_lag_s: 10` as well, the lag stated to the PINN "
           "(`hrsg_pinn.default.x2_lag_s: 10`) or not. `x2 RMSE`: the observer's x2_hat "
           "against the true x2. phi conv.: metrics.json `phi_converge_s`.", "",
           "| case | controller | transmitter | " + " | ".join(h for _, h in COLUMNS) + " |",
           "|---|---|---|" + "---|" * len(COLUMNS)]
    for case, ctrl, variant, m in rows:
        out.append(f"| {case.name} | {ctrl} | {variant} | "
                   + " | ".join(_cell(m.get(k)) for k, _ in COLUMNS) + " |")
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="x2_study", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    ap.add_argument("--cases", default="", help="only cases whose name contains this text")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS),
                    help="comma-separated controllers (default smc,pi-ff-ftc)")
    args = ap.parse_args(argv)
    rows = []
    for case in CASES:
        if args.cases not in case.name:
            continue
        for ctrl in args.controllers.split(","):
            for variant, sets, lag in VARIANTS:
                m = run_case(case, sets, ctrl, lag)
                rows.append((case, ctrl, variant, m))
                print(f"{case.name} | {ctrl} | {variant} | " + " | ".join(
                    f"{h} {_cell(m.get(k))}" for k, h in COLUMNS), flush=True)
    text = render(rows)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
