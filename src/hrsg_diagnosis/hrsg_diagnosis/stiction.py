"""Valve stiction from routine closed-loop data: S and J by curve fitting of the pv-op relation.

Method: separable least squares of the two-parameter stiction model of Choudhury, Thornhill &
Shah (2005) between the controller output (op, the spray command) and the valve's response
(Jelali 2008): for every (S, J) of a grid (:class:`hrsg_plant_sim.instruments.StictionSJBatch`)
the response is fitted as ``a x_SJ + b`` by linear least squares; the pair with the least
squared error wins. The response is the valve position where it is mapped (valid), else the
effective spray the diagnosis inverts from x1 (through a fitted lag from :data:`X1_LAGS_S`).
All in % of the valve range.

Output over each window of ``window_s`` (evaluated every ``period_s``): S and J (%), whether
stiction is **seen** (``s_min_pct``, ``min_gain``, ``min_slips``), a confidence in [0, 1] and
the S standard deviation. Healthy valves (S = 0), noisy positions and slow loss of
effectiveness (``a`` < 1) leave the gain near 0 and raise nothing.

References, the three conditions, the confidence and the S interval: docs/method-notes.md,
"Valve and sensor diagnosis", ``hrsg_diagnosis/stiction.py``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hrsg_plant_sim.instruments import PositionerLag, StictionSJBatch

#: Positioner lags tried between the command and the stiction model (valve position path), s.
POSITIONER_LAGS_S: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 5.0)
#: First-order lags tried between the stiction model and the response when the response is
#: the effective spray inverted from x1 (thermowell, inversion filter), s.
X1_LAGS_S: tuple[float, ...] = (0.0, 10.0, 20.0, 40.0)
#: Skipped at the start of a window (the model's initial state is not known), s.
BURN_S = 60.0


@dataclass(frozen=True)
class StictionFinding:
    """One evaluation: S, J and their use (% of the valve range)."""

    seen: bool
    s_pct: float
    s_std_pct: float
    j_pct: float
    confidence: float
    gain: float               # 1 - SSE_SJ / SSE_linear
    slips: int                # slips after a reversal in the best model
    source: str               # "position" | "x1" (effective spray inverted from x1)
    t_s: float

    @staticmethod
    def none(t_s: float = math.nan) -> StictionFinding:
        return StictionFinding(False, math.nan, math.nan, math.nan, 0.0, 0.0, 0, "", t_s)


def grid(s_max_pct: float, step_pct: float) -> tuple[np.ndarray, np.ndarray]:
    """(S, J) pairs 0 <= J <= S + step, S in 0..s_max_pct, both on the ``step_pct`` grid."""
    ss = np.arange(0.0, s_max_pct + 1e-9, step_pct)
    pairs = [(s, j) for s in ss for j in np.arange(0.0, s + step_pct + 1e-9, step_pct)]
    arr = np.asarray(pairs)
    return arr[:, 0], arr[:, 1]


def _lag(x: np.ndarray, tau_s: float, dt_s: float) -> np.ndarray:
    """First-order lag of each row of ``x`` (starting at its first value)."""
    if tau_s <= 0.0:
        return x
    a = math.exp(-dt_s / tau_s)
    out = np.empty_like(x)
    y = x[:, 0].copy()
    for k in range(x.shape[1]):
        y = a * y + (1.0 - a) * x[:, k]
        out[:, k] = y
    return out


def _integrated_time(e: np.ndarray, max_lag: int = 300) -> float:
    e = e - e.mean()
    v = float(e @ e)
    if e.size < 10 or v <= 0.0:
        return 1.0
    tau = 1.0
    for k in range(1, min(max_lag, e.size - 1)):
        rho = float(e[:-k] @ e[k:]) / v
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return tau


def input_lag(u: np.ndarray, tau_s: float, dt_s: float) -> np.ndarray:
    """``u`` through the positioner's first-order lag (interval mean, as the simulator's
    :class:`hrsg_plant_sim.instruments.PositionerLag`)."""
    if tau_s <= 0.0:
        return u
    lag = PositionerLag(tau_s, dt_s, float(u[0]))
    return np.fromiter((lag.step(float(v)) for v in u), dtype=float, count=u.size)


@dataclass(frozen=True)
class Fit:
    """The best (S, J) of the grid and what the decision needs."""

    index: int
    sse: np.ndarray            # per grid pair, at the best lags
    slips: np.ndarray          # per grid pair: slips after a reversal
    linear_sse: float          # the best linear (S = J = 0) model over the lags
    n_eff: float               # residual samples over their integrated autocorrelation time


def noise_var(y: np.ndarray) -> float:
    """High-frequency noise variance of ``y``: (1.4826 MAD of first differences)^2 / 2."""
    d = np.diff(y)
    if d.size < 10:
        return 0.0
    mad = float(np.median(np.abs(d - np.median(d))))
    return (1.4826 * mad) ** 2 / 2.0


def fit(op_pct: np.ndarray, y_pct: np.ndarray, dt_s: float, s_grid: np.ndarray,
        j_grid: np.ndarray, in_lags_s: tuple[float, ...] = (0.0,),
        out_lags_s: tuple[float, ...] = (0.0,)) -> Fit:
    """Separable least squares over the grid and the lags (module docstring)."""
    n = op_pct.size
    burn = min(int(round(BURN_S / dt_s)), n // 4)
    yb = y_pct[burn:]
    ym = float(yb.mean())
    syy = float(np.sum((yb - ym) ** 2))
    best: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
    lin_sse = math.inf
    for tau_in in in_lags_s:
        u = input_lag(op_pct, tau_in, dt_s)
        model = StictionSJBatch(s_grid, j_grid, float(u[0]))
        x = np.empty((s_grid.size, n))
        slips = np.zeros(s_grid.size, dtype=int)
        for k in range(n):
            x[:, k] = model.step(float(u[k]))
            slips += model.reversal_slip
        for tau_out in out_lags_s:
            xl = _lag(x, tau_out, dt_s)[:, burn:]
            dx = xl - xl.mean(axis=1, keepdims=True)
            sxx = np.sum(dx * dx, axis=1)
            sxy = dx @ (yb - ym)
            a = np.where(sxx > 0.0, sxy / np.where(sxx > 0.0, sxx, 1.0), 0.0)
            sse = syy - a * sxy
            lin_sse = min(lin_sse, float(sse[0]))          # grid pair 0: S = J = 0
            i = int(np.argmin(sse))
            if best is None or sse[i] < best[0]:
                best = (float(sse[i]), sse, slips.copy(), xl[i])
    assert best is not None
    _, sse, slips, xb = best
    A = np.stack([xb, np.ones_like(xb)], axis=1)
    coef, *_ = np.linalg.lstsq(A, yb, rcond=None)
    resid = yb - A @ coef
    return Fit(int(np.argmin(sse)), sse, slips, lin_sse, yb.size / _integrated_time(resid))


class StictionEstimator:
    """Windowed S/J estimate from command and valve response (module docstring)."""

    def __init__(self, u_max_kg_s: float, window_s: float, period_s: float, s_max_pct: float,
                 step_pct: float, s_min_pct: float, min_gain: float, min_slips: int,
                 min_fraction: float) -> None:
        self.to_pct = 100.0 / float(u_max_kg_s)
        self.window_s = float(window_s)
        self.period_s = float(period_s)
        self.s_min_pct = float(s_min_pct)
        self.min_gain = float(min_gain)
        self.min_slips = int(min_slips)
        self.min_fraction = float(min_fraction)
        self.step_pct = float(step_pct)
        self.s_grid, self.j_grid = grid(s_max_pct, step_pct)
        self._pos: deque[tuple[float, float, float]] = deque()     # t, op %, position %
        self._eff: deque[tuple[float, float, float]] = deque()     # t, op %, u_eff %
        self._next_s = -math.inf
        self._dt_s = math.nan
        self.finding = StictionFinding.none()

    def reset(self) -> None:
        """Forget the windows (a gap: the model's state is lost)."""
        self._pos.clear()
        self._eff.clear()

    def push(self, t_s: float, dt_s: float, u_kg_s: float,
             pos_kg_s: float | None) -> StictionFinding:
        """One valid sample: command and valve position (None or non-finite where not valid);
        returns the newest finding (re-evaluated every ``period_s``)."""
        self._dt_s = dt_s
        if pos_kg_s is not None and math.isfinite(pos_kg_s) and math.isfinite(u_kg_s):
            self._pos.append((t_s, u_kg_s * self.to_pct, pos_kg_s * self.to_pct))
        else:
            self._pos.clear()            # the position path needs contiguous samples
        self._drop(t_s)
        if t_s >= self._next_s:
            self._next_s = t_s + self.period_s
            self.finding = self.evaluate(t_s)
        return self.finding

    def push_effective(self, t_s: float, u_kg_s: float, u_eff_kg_s: float) -> None:
        """One inverted point: the command and the effective spray at its time ``t_s``
        (a non-finite one is left out)."""
        if not (math.isfinite(u_kg_s) and math.isfinite(u_eff_kg_s)):
            return
        self._eff.append((t_s, u_kg_s * self.to_pct, u_eff_kg_s * self.to_pct))

    def _drop(self, t_s: float) -> None:
        for win in (self._pos, self._eff):
            while win and win[0][0] <= t_s - self.window_s:
                win.popleft()

    def _full(self, win: deque[tuple[float, float, float]]) -> bool:
        return (len(win) >= max(10.0, self.min_fraction * self.window_s / self._dt_s)
                and win[-1][0] - win[0][0] >= self.min_fraction * self.window_s - 1e-9)

    def evaluate(self, t_s: float) -> StictionFinding:
        """Fit the window now: the position window if full, else the u_eff window."""
        in_lags: tuple[float, ...]
        out_lags: tuple[float, ...]
        if self._full(self._pos):
            arr, source = np.asarray(self._pos), "position"
            in_lags, out_lags = POSITIONER_LAGS_S, (0.0,)
        elif self._full(self._eff):
            arr, source = np.asarray(self._eff), "x1"
            in_lags, out_lags = (0.0,), X1_LAGS_S
        else:
            return StictionFinding.none(t_s)
        op, y = arr[:, 1], arr[:, 2]
        if float(np.ptp(op)) < self.step_pct:     # a command that did not move shows no band
            return StictionFinding.none(t_s)
        if self._linear_at_noise(op, y):
            return StictionFinding.none(t_s)
        f = fit(op, y, self._dt_s, self.s_grid, self.j_grid, in_lags, out_lags)
        i = f.index
        s, j = float(self.s_grid[i]), float(self.j_grid[i])
        gain = 1.0 - float(f.sse[i]) / f.linear_sse if f.linear_sse > 0.0 else 0.0
        n_slip = int(f.slips[i])
        inside_grid = s <= float(self.s_grid.max()) - self.step_pct   # an edge S: stuck, not
        seen = (s >= self.s_min_pct and inside_grid and gain >= self.min_gain     # stick-slip
                and n_slip >= self.min_slips)
        limit = float(f.sse[i]) * (1.0 + 3.84 / max(f.n_eff, 1.0))
        inside = self.s_grid[f.sse <= limit]
        width = float(inside.max() - inside.min()) if inside.size else math.nan
        s_std = max(width / 3.92, self.step_pct / math.sqrt(12.0))   # not below the grid's
        conf = 0.0
        if seen:
            conf = min(1.0, 0.5 * min(gain / self.min_gain, n_slip / self.min_slips))
        return StictionFinding(seen, s, s_std, j, conf, gain, n_slip, source, t_s)

    def _linear_at_noise(self, op: np.ndarray, y: np.ndarray) -> bool:
        """True if the linear model (y = a op + b, no lag) already leaves only the response's
        high-frequency noise, so no model can remove ``min_gain`` of its error: no fit."""
        a, b = np.polyfit(op, y, 1)
        sse = float(np.sum((y - a * op - b) ** 2))
        return sse * (1.0 - self.min_gain) <= y.size * noise_var(y)
