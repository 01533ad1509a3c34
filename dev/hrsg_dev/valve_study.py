"""Valve duty of the controllers on seeded synthetic scenarios, with and without a sticky valve.

``python -m hrsg_dev.valve_study [--out FILE.md] [--cases TEXT] [--set KEY=VALUE ...]``
runs every case of :data:`CASES` in the in-process closed loop (shipped config/nodes.yaml unless
``--set hrsg_controller.<key>=<value>`` overrides a controller parameter) and prints / writes a
markdown table: IAE, max error, reversals per hour, full strokes per hour, time at the rate
limit and Hägglund's oscillation index of x1 (hrsg_core.metrics) per case and controller.
Every number is measured here on SYNTHETIC data.

Stiction (until the simulator has its own actuator model): :class:`SJStiction` is the
two-parameter data-driven model of Choudhury, Thornhill and Shah ("Modelling valve stiction",
Control Engineering Practice 13 (2005) 641-658), S = deadband + stickband and J = slip jump, in
% of the valve range, between the command the plant's valve stage lets through (clamp, stroke
rate) and the valve's own position; :func:`install_stiction` puts it into a
:class:`hrsg_plant_sim.plant.Plant` for a study run (the measurement keeps reporting the
command, as a DCS output does; the position transmitter reports the stuck position).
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


class SJStiction:
    """Choudhury-Thornhill-Shah stiction model on a command in kg/s (module docstring).

    ``step(x)`` returns the valve position for the command x. The valve sticks whenever the
    command stops or reverses; it slips when the command has moved more than S (after a
    reversal) or J (on in the same direction) from where it stuck, to ``x - d (S - J) / 2``
    (d the direction of motion), so every slip is a jump of J; while moving it follows x at
    that offset.
    """

    def __init__(self, s_pct: float, j_pct: float, u_max_kg_s: float) -> None:
        if not (0.0 <= j_pct <= s_pct <= 100.0) and not (s_pct == 0.0 and j_pct >= 0.0):
            raise ValueError(f"stiction needs 0 <= J <= S <= 100 %, got S = {s_pct}, J = {j_pct}")
        self.s = s_pct / 100.0 * u_max_kg_s
        self.j = j_pct / 100.0 * u_max_kg_s
        self.y: float | None = None
        self._x_prev = 0.0
        self._x_stuck = 0.0
        self._stuck = True
        self._dir = 0

    def step(self, x: float) -> float:
        if self.y is None:
            self.y, self._x_prev, self._x_stuck = x, x, x
            return x
        off = (self.s - self.j) / 2.0
        dx = x - self._x_prev
        d = 1 if dx > 0.0 else (-1 if dx < 0.0 else 0)
        if not self._stuck and d != self._dir:
            self._stuck, self._x_stuck = True, self._x_prev    # stopped or reversed: sticks
        if self._stuck:
            moved = x - self._x_stuck
            md = 1 if moved > 0.0 else (-1 if moved < 0.0 else 0)
            band = self.j if (md == self._dir and self._dir != 0) else self.s
            if md != 0 and abs(moved) > band:
                self._stuck, self._dir = False, md
                self.y = x - md * off
        else:
            self.y = x - self._dir * off
        self._x_prev = x
        return self.y


def install_stiction(plant: Any, s_pct: float, j_pct: float) -> SJStiction:
    """Put an :class:`SJStiction` between ``plant``'s valve stage and its valve (study runs
    only: it wraps ``plant.apply`` and uses the plant's command state)."""
    model = SJStiction(s_pct, j_pct, plant.valve.u_max_kg_s)
    inner = plant.apply
    valve, dt = plant.valve, plant.dt_s

    def apply(u_cmd_kg_s: float) -> None:
        u = float(u_cmd_kg_s)
        step = valve.rate_limit_kg_s2 * dt
        u_c = min(max(u, 0.0), valve.u_max_kg_s)
        u_c = min(max(u_c, plant._u_cmd - step), plant._u_cmd + step)
        pos = min(max(model.step(u_c), 0.0), valve.u_max_kg_s)
        plant._u_cmd = pos            # the plant's own stage passes the position unchanged
        inner(pos)
        plant._u_cmd, plant._u_requested = u_c, u

    plant.apply = apply
    return model


@dataclass(frozen=True)
class Case:
    """A scenario with scenario overrides and an optional stiction (S, J) in % of range."""

    name: str
    scenario: str
    sets: tuple[str, ...] = ()
    stiction: tuple[float, float] | None = None


CASES: tuple[Case, ...] = (
    Case("healthy", "healthy"),
    Case("healthy, noise 0.2 degC", "healthy", ("noise.x1_c=0.2",)),
    Case("healthy 90 min, drift as the 1 h degradation", "healthy",
         ("duration_s=5400", "disturbances.drift.d1_rel=0.005", "disturbances.drift.d4_c=1.0")),
    Case("drifting_x1 (as shipped: load step, drift)", "drifting_x1"),
    Case("healthy_24h", "healthy_24h"),
    Case("healthy, stiction S 1 % J 0.5 %", "healthy", (), (1.0, 0.5)),
    Case("healthy 90 min, stiction S 1 % J 0.5 %", "healthy",
         ("duration_s=5400", "disturbances.drift.d1_rel=0.005", "disturbances.drift.d4_c=1.0"),
         (1.0, 0.5)),
    Case("1 h degradation", "pareh_sar_valve_degradation_1h"),
    Case("1 h degradation, stiction S 1 % J 0.5 %", "pareh_sar_valve_degradation_1h", (),
         (1.0, 0.5)),
    Case("abrupt 0 -> 0.571", "abrupt_571"),
    Case("load_inlet_steps_phi04", "load_inlet_steps_phi04"),
    Case("mismatch_2pct", "mismatch_2pct"),
    Case("leak_15_shutdown", "leak_15_shutdown"),
    Case("stuck_valve", "stuck_valve"),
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
    if case.stiction is not None:
        install_stiction(loop.plant, *case.stiction)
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
