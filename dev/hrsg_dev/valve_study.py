"""Valve duty of the controllers on seeded synthetic scenarios, with and without a sticky valve.

``python -m hrsg_dev.valve_study [--out FILE.md] [--cases TEXT] [--set KEY=VALUE ...]``
runs every case of :data:`CASES` in the in-process closed loop (shipped config/nodes.yaml unless
``--set hrsg_controller.<key>=<value>`` overrides a controller parameter) and prints / writes a
markdown table: IAE, max error, reversals per hour, full strokes per hour, time at the rate
limit and Hägglund's oscillation index of x1 (hrsg_core.metrics) per case and controller.
Every number is measured here on SYNTHETIC data.

Stiction: the simulator's own valve mechanics, through the scenario keys
``actuator.stiction_s_pct`` / ``actuator.stiction_j_pct`` (the two-parameter S/J model of
Choudhury, Thornhill and Shah, hrsg_plant_sim.instruments.StictionSJ); a case names them in its
scenario overrides (:func:`stiction_sets`).
"""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_core.metrics import DATA_LABEL

#: Columns of the table: metric key, heading.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("iae_c_s", "IAE, degC*s"), ("max_abs_err_c", "max err, degC"),
    ("valve_reversals_per_h", "reversals/h"), ("valve_strokes_per_h", "strokes/h"),
    ("frac_at_rate_limit", "at rate limit, %"), ("x1_osc_index", "osc. index"),
)


@dataclass(frozen=True)
class Case:
    """A scenario with scenario overrides (``key=value``, as ``hrsg sim --set``)."""

    name: str
    scenario: str
    sets: tuple[str, ...] = ()


def stiction_sets(s_pct: float, j_pct: float) -> tuple[str, ...]:
    """The scenario overrides of an S/J stiction, % of the valve range."""
    return (f"actuator.stiction_s_pct={s_pct}", f"actuator.stiction_j_pct={j_pct}")


#: The 90-min healthy run of issue 27: `healthy` with the 1 h degradation's drift.
LONG_DRIFT: tuple[str, ...] = ("duration_s=5400", "disturbances.drift.d1_rel=0.005",
                               "disturbances.drift.d4_c=1.0")


CASES: tuple[Case, ...] = (
    Case("healthy", "healthy"),
    Case("healthy, noise 0.2 degC", "healthy", ("noise.x1_c=0.2",)),
    Case("healthy 90 min, drift as the 1 h degradation", "healthy", LONG_DRIFT),
    Case("drifting_x1 (as shipped: load step, drift)", "drifting_x1"),
    Case("healthy_24h", "healthy_24h"),
    Case("healthy, stiction S 1 % J 0.5 %", "healthy", stiction_sets(1.0, 0.5)),
    Case("healthy 90 min, stiction S 1 % J 0.5 %", "healthy",
         LONG_DRIFT + stiction_sets(1.0, 0.5)),
    Case("1 h degradation", "pareh_sar_valve_degradation_1h"),
    Case("1 h degradation, stiction S 1 % J 0.5 %", "pareh_sar_valve_degradation_1h",
         stiction_sets(1.0, 0.5)),
    Case("abrupt 0 -> 0.571", "abrupt_571"),
    Case("load_inlet_steps_phi04", "load_inlet_steps_phi04"),
    Case("mismatch_2pct", "mismatch_2pct"),
    Case("leak_15_shutdown", "leak_15_shutdown"),
    Case("stuck_valve", "stuck_valve"),
    Case("realistic_healthy_s1_tw10_n4", "realistic_healthy_s1_tw10_n4"),
    Case("realistic_healthy_s4_tw30_n8", "realistic_healthy_s4_tw30_n8"),
    Case("realistic_abrupt_s2_tw20_n6", "realistic_abrupt_s2_tw20_n6"),
    Case("realistic_degradation_s2_tw20_n6", "realistic_degradation_s2_tw20_n6"),
    Case("realistic_degradation_s4_tw30_n8", "realistic_degradation_s4_tw30_n8"),
)
CONTROLLERS: tuple[str, ...] = ("smc", "pi-ff")


def _controller_params(sets: Sequence[str]) -> dict[str, dict[str, Any]]:
    from hrsg_core.schema import flatten
    from hrsg_harness.run_inputs import load_node_params

    params: dict[str, dict[str, Any]] = {k: dict(v) for k, v in load_node_params().items()}
    ctrl = dict(flatten(params["hrsg_controller"]))
    for item in sets:
        key, sep, value = item.partition("=")
        node, _, name = key.partition(".")
        if not sep or node != "hrsg_controller" or name not in ctrl:
            raise SystemExit(f"valve_study: error: --set {item!r}: expected "
                             "hrsg_controller.<parameter>=<value> with a parameter of "
                             "config/nodes.yaml")
        old = ctrl[name]
        ctrl[name] = value.lower() == "true" if isinstance(old, bool) else type(old)(value)
    params["hrsg_controller"] = ctrl
    return params


def run_case(case: Case, controller: str,
             params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Metrics of one case and controller (formulation default)."""
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario

    loop = ClosedLoop(load_scenario(case.scenario, list(case.sets)), controller,
                      node_params=params)
    return loop.run().metrics


def _cell(key: str, v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if key == "frac_at_rate_limit":
        return f"{100 * v:.2f}"
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def render(rows: Sequence[tuple[Case, str, Mapping[str, Any]]], sets: Sequence[str]) -> str:
    out = [f"# Valve duty — {DATA_LABEL}", "",
           "`python -m hrsg_dev.valve_study`; in-process closed loop, formulation "
           "`default`, config/nodes.yaml" + (f" with {', '.join(sets)}" if sets else "") + ". "
           "Reversal: a command turn by more than 0.1 % of the range; strokes: travel / range; "
           "osc. index: Hägglund's detector on x1 (> 10: oscillating).", "",
           "| case | controller | " + " | ".join(h for _, h in COLUMNS) + " |",
           "|---|---|" + "---|" * len(COLUMNS)]
    for case, ctrl, m in rows:
        out.append(f"| {case.name} | {ctrl} | "
                   + " | ".join(_cell(k, m.get(k)) for k, _ in COLUMNS) + " |")
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="valve_study", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    ap.add_argument("--cases", default="", help="only cases whose name contains this text")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS),
                    help="comma-separated controllers (default smc,pi-ff)")
    ap.add_argument("--set", action="append", default=[], metavar="NODE.KEY=VALUE",
                    help="override a parameter of config/nodes.yaml (repeatable)")
    args = ap.parse_args(argv)
    params = _controller_params(args.set)
    rows = []
    for case in CASES:
        if args.cases not in case.name:
            continue
        for ctrl in args.controllers.split(","):
            m = run_case(case, ctrl, params)
            rows.append((case, ctrl, m))
            print(f"{case.name} | {ctrl} | " + " | ".join(
                f"{h} {_cell(k, m.get(k))}" for k, h in COLUMNS), flush=True)
    text = render(rows, args.set)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
