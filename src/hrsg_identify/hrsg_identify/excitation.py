"""Which coefficients a record can determine, and why not (excitation of eq. 2's terms).

Each coefficient needs its term of eq. 2 to move over the fit stretches (thresholds below):

* K1 (heat input K1 d1): a load change, d1 spanning >= :data:`MIN_LOAD_SPAN` of its median
  (p5..p95); at one load, K1 d1 cannot be told apart from the metal term d3 or an x1 offset.
* K2 (superheater capacity): a transient of x1 driven by a spray, load or inlet move.
* K3 (attemperator capacity): a fast spray move (>= :data:`MIN_SPRAY_STEP_SHARE` of the valve
  range within :data:`STEP_WINDOW_S`, e.g. a step test), or a measured x2 with spray moves;
  seen through x1 alone, the ~10 s attemperator lag hides behind the ~80 s superheater lag.
* m_in (inlet-rate term m_in d6): d4 moving at >= :data:`MIN_D4_RATE_C_S` (30-s slope).

A coefficient without its excitation is not identifiable from the record (a structural
verdict: the model cannot tell it from the terms named). Whether the excited ones are
determined is decided from the Fisher information (:mod:`hrsg_identify.identifiability`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrsg_identify.record import Record

MIN_LOAD_SPAN = 0.03
MIN_SPRAY_MOVE_SHARE = 0.03
MIN_SPRAY_STEP_SHARE = 0.1
STEP_WINDOW_S = 10.0
MOVE_WINDOW_S = 120.0
MIN_D4_RATE_C_S = 0.02
MIN_D4_MOVE_C = 1.0


@dataclass
class Excitation:
    """Measured excitation of the fit stretches and the verdict per coefficient."""

    load_span: float              # (p95 - p5) / median of d1
    spray_move_kg_s: float        # largest change of the command within MOVE_WINDOW_S
    spray_step_kg_s: float        # largest change within STEP_WINDOW_S
    d4_rate_c_s: float            # largest |30-s slope| of d4
    d4_move_c: float              # p95 - p5 of d4
    has_x2: bool
    excited: dict[str, bool]
    reasons: dict[str, str]       # why a coefficient is not excited

    @property
    def any_excited(self) -> bool:
        return any(self.excited.values())


def _max_change(x: np.ndarray, n: int) -> float:
    if x.size <= n:
        return float(np.ptp(x)) if x.size else 0.0
    return float(np.max(np.abs(x[n:] - x[:-n])))


def _max_slope(x: np.ndarray, n: int, dt_s: float) -> float:
    if x.size <= n:
        return 0.0
    return float(np.max(np.abs(x[n:] - x[:-n]))) / (n * dt_s)


def excitation(rec: Record, stretches: list[tuple[int, int]], u_max_kg_s: float) -> Excitation:
    """Measure the excitation over ``stretches`` ([i0, i1) sample ranges) and judge it."""
    dt = rec.dt_s
    d1 = np.concatenate([rec.d["d1"][a:b] for a, b in stretches])
    d4 = np.concatenate([rec.d["d4"][a:b] for a, b in stretches])
    p5, p50, p95 = np.percentile(d1, [5, 50, 95])
    load_span = float((p95 - p5) / p50) if p50 > 0 else 0.0
    n_move, n_step, n_slope = (max(1, int(round(s / dt)))
                               for s in (MOVE_WINDOW_S, STEP_WINDOW_S, 30.0))
    move = max(_max_change(rec.u_cmd_kg_s[a:b], n_move) for a, b in stretches)
    step = max(_max_change(rec.u_cmd_kg_s[a:b], n_step) for a, b in stretches)
    d4_rate = max(_max_slope(rec.d["d4"][a:b], n_slope, dt) for a, b in stretches)
    q5, q95 = np.percentile(d4, [5, 95])
    d4_move = float(q95 - q5)
    has_x2 = rec.x2_c is not None
    t1, t4, tu = rec.tag("d1"), rec.tag("d4"), rec.tag("u_cmd_kg_s")
    need_move, need_step = MIN_SPRAY_MOVE_SHARE * u_max_kg_s, MIN_SPRAY_STEP_SHARE * u_max_kg_s
    load = load_span >= MIN_LOAD_SPAN
    spray = move >= need_move
    inlet = d4_move >= MIN_D4_MOVE_C
    excited = {
        "K1": load,
        "K2": load or spray or inlet,
        "K3": step >= need_step or (has_x2 and spray),
        "m_in_kg": d4_rate >= MIN_D4_RATE_C_S,
    }
    reasons = {
        "K1": f"no load change: {t1} spans {100 * load_span:.1f} % of its median (need "
              f">= {100 * MIN_LOAD_SPAN:.0f} %); at one load K1 d1 cannot be told apart from "
              "the metal term d3 or an x1 offset",
        "K2": f"no transient: spray command {tu} moves at most {move:.2f} kg/s in "
              f"{MOVE_WINDOW_S:.0f} s (need {need_move:.2f}), {t1} spans {100 * load_span:.1f} %, "
              f"{t4} {d4_move:.2f} degC",
        "K3": f"no spray step: {tu} moves at most {step:.2f} kg/s in {STEP_WINDOW_S:.0f} s "
              f"(need {need_step:.2f})" + ("" if has_x2 else
              " and no attemperator outlet temperature tag (x2_c): through x1 alone the "
              "~10 s attemperator lag hides behind the ~80 s superheater lag"),
        "m_in_kg": f"{t4} never moves faster than {d4_rate:.3f} degC/s (30-s slope; need "
                   f">= {MIN_D4_RATE_C_S}); m_in multiplies dd4/dt",
    }
    return Excitation(load_span=load_span, spray_move_kg_s=move, spray_step_kg_s=step,
                      d4_rate_c_s=d4_rate, d4_move_c=d4_move, has_x2=has_x2, excited=excited,
                      reasons={k: v for k, v in reasons.items() if not excited[k]})
