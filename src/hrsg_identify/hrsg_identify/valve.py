"""What a record's valve signals say: the fault phi they imply, healthy stretches, rate, range.

With a valve position tag, ``phi = 1 - position / command`` (eq. 2's multiplicative fault,
both in kg/s) on 60-s moving means where the command is above 5 % of the range; a stretch is
unhealthy where |phi| exceeds :data:`PHI_HEALTHY` or the valve passes flow while commanded
closed, widened by :data:`GUARD_S` on each side. Without a position tag every sample counts as
healthy (phi = 0 assumed, and said so).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation, uniform_filter1d

from hrsg_identify.record import Record, first_run

PHI_HEALTHY = 0.05
MEAN_WINDOW_S = 60.0
GUARD_S = 120.0
#: Samples at (within 2 % of) the largest command rate needed to call it a rate limit.
RATE_LIMIT_MIN_SAMPLES = 3


@dataclass
class ValveFindings:
    """phi implied per sample (NaN: not computable), the healthy mask and a summary."""

    has_position: bool
    phi: np.ndarray
    healthy: np.ndarray
    summary: str
    rate_limit_kg_s2: float | None     # shown by the data, else None
    max_rate_kg_s2: float
    command_range_kg_s: tuple[float, float]
    position_range_kg_s: tuple[float, float] | None


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    ok = np.isfinite(x)
    num = uniform_filter1d(np.where(ok, x, 0.0), n, mode="nearest")
    den = uniform_filter1d(ok.astype(float), n, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0.5, num / den, np.nan)


def valve_findings(rec: Record, u_max_kg_s: float) -> ValveFindings:
    """Analyse command and position (see the module docstring)."""
    cmd = rec.u_cmd_kg_s
    pos = rec.valve_pos_kg_s
    n_win = max(1, int(round(MEAN_WINDOW_S / rec.dt_s)))
    has_pos = bool(np.isfinite(pos).mean() > 0.5)
    phi = np.full(rec.n, np.nan)
    healthy = np.ones(rec.n, dtype=bool)
    cmd_ok = np.isfinite(cmd)
    c_rng = (float(np.min(cmd[cmd_ok])), float(np.max(cmd[cmd_ok]))) if cmd_ok.any() else (0.0, 0.0)
    p_rng = None
    if has_pos:
        pm, cm = _moving_mean(pos, n_win), _moving_mean(cmd, n_win)
        open_ = cm > 0.05 * u_max_kg_s
        with np.errstate(invalid="ignore", divide="ignore"):
            phi = np.where(open_, 1.0 - pm / cm, np.nan)
            leak = ~open_ & (pm > cm + 0.05 * u_max_kg_s)
            bad = (np.abs(phi) > PHI_HEALTHY) | leak
        guard = int(round(GUARD_S / rec.dt_s))
        bad = binary_dilation(bad, iterations=guard) if bad.any() and guard > 0 else bad
        healthy = ~bad
        pf = pos[np.isfinite(pos)]
        p_rng = (float(pf.min()), float(pf.max()))
        fin = phi[np.isfinite(phi)]
        parts = [f"valve position {rec.tag('valve_pos_kg_s')} present: implied phi = 1 - "
                 f"position/command, 60-s means: median {np.median(fin):+.3f}, "
                 f"max {np.max(fin):+.3f}" if fin.size else
                 f"valve position {rec.tag('valve_pos_kg_s')} present, command never open"]
        n_bad = int((~healthy).sum())
        if n_bad:
            run = first_run(~healthy)
            assert run is not None
            parts.append(f"{n_bad} samples with |phi| > {PHI_HEALTHY} (plus {GUARD_S:.0f} s "
                         f"guard) left out of the fit, first {rec.stretch(*run)}")
        else:
            parts.append(f"valve healthy (|phi| <= {PHI_HEALTHY}) over the whole record")
        summary = "; ".join(parts)
    else:
        summary = ("no valve position tag: the fit assumes a healthy valve (phi = 0, spray = "
                   "command) over the whole record")
    rate = np.abs(np.diff(cmd)) / rec.dt_s
    rate = rate[np.isfinite(rate)]
    max_rate = float(rate.max()) if rate.size else 0.0
    at_max = int((rate >= 0.98 * max_rate).sum()) if max_rate > 0 else 0
    rate_limit = max_rate if (max_rate > 0 and at_max >= RATE_LIMIT_MIN_SAMPLES) else None
    return ValveFindings(has_position=has_pos, phi=phi, healthy=healthy, summary=summary,
                         rate_limit_kg_s2=rate_limit, max_rate_kg_s2=max_rate,
                         command_range_kg_s=c_rng, position_range_kg_s=p_rng)
