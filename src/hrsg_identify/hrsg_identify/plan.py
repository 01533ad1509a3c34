"""The shortest spray-bump test that would determine what the record cannot (a test plan).

A bump: the spray valve in manual at its present output u0, ``u0 + amp`` for ``dur_s``, then
``u0`` for ``dur_s`` (x1 recovers), repeated ``count`` times at a steady load. Its information
is computed from eq. 2 at the record's operating point (median disturbances of the fit
stretches, d6 = 0) with the identified coefficients: the sensitivity of the bump response
(x1, and x2 when the record has the tag) to each coefficient, scaled by the record's noise
levels and divided by the record's residual inflation (HAC over white). The amplitude is the
largest that keeps the model's x1 excursion within the accepted band (``band_c``) and the
valve within 5..95 % of its range. The plan is the (dur_s, count) of :data:`DURATIONS_S` x
1..:data:`MAX_BUMPS` with the least test time for which the predicted total covariance
(record + bumps, held coefficients with their prior) gives every target a 95 % half-width
within :data:`PLAN_MARGIN` of the identification threshold. K1 is not a spray target (it
needs a load change).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hrsg_core.signals import Disturbances
from hrsg_identify.fit import PARAMS, params_with
from hrsg_identify.identifiability import IDENT_HALF_WIDTH, PRIOR_SD
from hrsg_plant_sim.model import ModelConfig, ModelParams, steady_x1_c, steady_x2_c
from hrsg_plant_sim.plant import integrate_interval

if TYPE_CHECKING:
    from hrsg_identify.identifiability import Residuals
    from hrsg_identify.record import Record

DEFAULT_BAND_C = 3.0
DURATIONS_S: tuple[float, ...] = (15.0, 30.0, 60.0, 120.0, 240.0)
MAX_BUMPS = 40
PLAN_MARGIN = 0.7
SPRAY_TARGETS = ("K2", "K3", "m_in_kg")
Z95 = 1.959963984540054


@dataclass
class BumpPlan:
    """A spray-bump test (or why none helps) for the coefficients not identified."""

    targets: list[str]
    feasible: bool
    amp_kg_s: float = 0.0
    dur_s: float = 0.0
    count: int = 0
    u0_kg_s: float = 0.0
    x1_excursion_c: float = 0.0
    band_c: float = DEFAULT_BAND_C
    predicted_half_width: dict[str, float] = field(default_factory=dict)
    operating_point: dict[str, float] = field(default_factory=dict)
    note: str = ""

    @property
    def total_s(self) -> float:
        return 2.0 * self.dur_s * self.count

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["total_s"] = self.total_s
        return d


def bump_response(p: ModelParams, d: Disturbances, u0: float, amp: float, dur: int,
                  substeps: int, dt_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """x1, x2 deviation from the steady state at (d, u0) over one bump (2 dur samples)."""
    x2 = steady_x2_c(p, u0, d)
    x1 = steady_x1_c(p, x2, d)
    x10, x20 = x1, x2
    n = 2 * dur
    o1, o2 = np.empty(n), np.empty(n)
    for k in range(n):
        u = u0 + amp if k < dur else u0
        x1, x2 = integrate_interval(p, x1, x2, u, d, d, dt_s, substeps)
        o1[k], o2[k] = x1 - x10, x2 - x20
    return o1, o2


def _bump_information(p: ModelParams, d: Disturbances, u0: float, amp: float, dur: int,
                      substeps: int, s1: float, s2: float | None) -> np.ndarray:
    """J_b^T J_b of one bump in the four factors (scaled outputs)."""
    ones = np.ones(len(PARAMS))
    r1, r2 = bump_response(p, d, u0, amp, dur, substeps)
    cols = []
    h = 1e-4
    for i in range(len(PARAMS)):
        f = ones.copy()
        f[i] += h
        q1, q2 = bump_response(params_with(p, PARAMS, f), d, u0, amp, dur, substeps)
        col = [(q1 - r1) / h / s1]
        if s2 is not None:
            col.append((q2 - r2) / h / s2)
        cols.append(np.concatenate(col))
    Jb = np.stack(cols, axis=1)
    return Jb.T @ Jb


def predicted_half_widths(F: np.ndarray, free: Sequence[str]) -> dict[str, float]:
    """95 % half-widths of ``free`` from information F (four factors), the rest held (prior)."""
    fi = [PARAMS.index(k) for k in free]
    xi = [i for i in range(len(PARAMS)) if i not in fi]
    Fff = F[np.ix_(fi, fi)]
    try:
        C = np.linalg.inv(Fff)
    except np.linalg.LinAlgError:
        return {k: math.inf for k in free}
    if xi:
        S = -C @ F[np.ix_(fi, xi)]
        C = C + S @ S.T * PRIOR_SD ** 2
    return {k: Z95 * math.sqrt(max(0.0, float(C[j, j]))) for j, k in enumerate(free)}


def make_plan(p: ModelParams, rec: Record, fit_ranges: Sequence[tuple[int, int]],
              base: ModelConfig, s1: float, s2: float | None, J: np.ndarray, res: Residuals,
              not_identified: Sequence[str], band_c: float, kappa: float = 1.0) -> BumpPlan:
    """The shortest bump test for the spray-excitable coefficients not identified."""
    targets = [k for k in not_identified if k in SPRAY_TARGETS]
    if not targets:
        note = ("K1 needs a load change (spray bumps do not excite it)"
                if "K1" in not_identified else "")
        return BumpPlan(targets=[], feasible=not note, band_c=band_c, note=note)
    med = {f"d{i}": float(np.median(np.concatenate([rec.d[f"d{i}"][a:b]
                                                     for a, b in fit_ranges])))
           for i in range(1, 8)}
    med["d6"] = 0.0
    d = Disturbances(*(med[f"d{i}"] for i in range(1, 8)))
    u0 = float(np.median(np.concatenate([rec.u_cmd_kg_s[a:b] for a, b in fit_ranges])))
    u_max = base.valve.u_max_kg_s
    lo_u, hi_u = 0.05 * u_max, 0.95 * u_max
    sign = 1.0 if hi_u - u0 >= u0 - lo_u else -1.0
    room = (hi_u - u0) if sign > 0 else (u0 - lo_u)
    rows = res.x1_rows if s2 is None else np.ones(res.r.size, dtype=bool)
    F_rec = (J[rows].T @ J[rows]) / kappa
    free = [k for k in PARAMS if k not in not_identified or k in targets]
    plan = BumpPlan(targets=targets, feasible=False, band_c=band_c, u0_kg_s=u0,
                    operating_point={"d1": med["d1"], "d2": med["d2"], "d4": med["d4"],
                                     "d7": med["d7"], "u0_kg_s": u0})
    if room <= 0.02 * u_max:
        plan.note = (f"the valve has no room for a bump at u0 = {u0:.2f} kg/s (5..95 % of "
                     f"{u_max:.1f} kg/s)")
        return plan
    best: tuple[float, BumpPlan] | None = None
    for dur_s in DURATIONS_S:
        dur = int(round(dur_s / rec.dt_s))
        unit1, _ = bump_response(p, d, u0, sign, dur, base.substeps, rec.dt_s)
        peak = float(np.max(np.abs(unit1)))
        amp = min(room, band_c / peak if peak > 0 else room)
        r1, _ = bump_response(p, d, u0, sign * amp, dur, base.substeps, rec.dt_s)
        Fb = _bump_information(p, d, u0, sign * amp, dur, base.substeps, s1, s2) / kappa
        for n in range(1, MAX_BUMPS + 1):
            hw = predicted_half_widths(F_rec + n * Fb, free)
            if all(hw[k] <= PLAN_MARGIN * IDENT_HALF_WIDTH for k in free):
                cost = 2.0 * dur_s * n
                if best is None or cost < best[0]:
                    best = (cost, BumpPlan(
                        targets=targets, feasible=True, amp_kg_s=sign * amp, dur_s=dur_s,
                        count=n, u0_kg_s=u0, x1_excursion_c=float(np.max(np.abs(r1))),
                        band_c=band_c, predicted_half_width=hw,
                        operating_point=plan.operating_point))
                break
    if best is None:
        plan.note = (f"no bump test of up to {MAX_BUMPS} bumps within +-{band_c:g} degC "
                     "determines " + ", ".join(targets)
                     + ("" if s2 is not None else "; an attemperator outlet temperature tag "
                        "(x2_c) would help most")
                     + ("; m_in needs faster inlet-temperature (d4) moves"
                        if "m_in_kg" in targets else ""))
        return plan
    return best[1]


def plan_lines(plan: BumpPlan, tag_u: str) -> list[str]:
    """Markdown lines of the plan for identify.md."""
    if not plan.targets and not plan.note:
        return []
    if not plan.feasible:
        return [f"No spray-bump test found: {plan.note}."]
    op = plan.operating_point
    sign = "+" if plan.amp_kg_s > 0 else "-"
    hw = ", ".join(f"`{k}` +-{100 * v:.1f} %" for k, v in plan.predicted_half_width.items())
    return [
        f"To determine {', '.join(f'`{k}`' for k in plan.targets)}: at a steady load near "
        f"the record's (fuel {op['d1']:.2f} kg/s, steam {op['d2']:.1f} kg/s), put {tag_u} in "
        f"manual at its present output (~{plan.u0_kg_s:.2f} kg/s) and make **{plan.count} "
        f"bumps of {sign}{abs(plan.amp_kg_s):.2f} kg/s for {plan.dur_s:.0f} s**, each followed "
        f"by {plan.dur_s:.0f} s back at that output ({plan.total_s:.0f} s in all). The model "
        f"puts x1's excursion at {plan.x1_excursion_c:.2f} degC (band +-{plan.band_c:g} degC).",
        "",
        f"Predicted 95 % half-widths with the bumps added to this record: {hw} (threshold "
        f"+-{100 * IDENT_HALF_WIDTH:.0f} %). Record it with the same tags and check it with "
        "`hrsg identify NEW.csv --tags ... --out NEWDIR --check-plan THISDIR/identify.json`.",
    ] + ([f"Not reachable by spray bumps: {plan.note}."] if plan.note else [])
