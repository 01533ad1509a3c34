"""The default PINN's measured-signal residual as rows, for estimators that fit phi to it.

Per sample (``push``): the Savitzky-Golay window of the last ``sg_window_s`` of samples gives,
``sg_delay_s`` before the newest sample (hrsg_pinn.estimator's module docstring, ``default``),
``x2_m`` and ``dx2_m/dt`` from the measured x1 through the x1 line of eq. 2 inverted — or, where
the newest ``x2_sg_window_s`` of samples all have a measured x2 (an attemperator-outlet
transmitter, ``Measurement.x2_c``), from the SG fit of that measurement itself over them,
``x2_sg_delay_s`` before the newest (value and first derivative: no second derivative of a
noisy x1, so a shorter window) — and the scaled residual of the x2 line of eq. 2 for an
effective spray ``(1 - phi) u_c``::

    r(phi) = a + phi b          (dimensionless; scale K3 u_max max(|d4 - d5|, 1) at nominal d)

``a`` is the residual at phi = 0, ``b`` its slope in phi; both are constants of the row, so phi
enters linearly (least squares on ``a = -b phi``). The excitation gate is the PINN's: the row is
``excited`` if every command in its SG window is at least ``u_gate_kg_s`` and their span at most
``u_span_max_kg_s``. A gap in time, a new dt_s or a non-finite input restarts the window.
Parameters: the ``default`` section of the hrsg_pinn config (:class:`hrsg_pinn.config.
DefaultPinnParams`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_core.signals import Disturbances, Measurement, StateEstimate
from hrsg_pinn.buffers import RowRing
from hrsg_pinn.config import PinnConfig, SamplePlan, sample_plan
from hrsg_pinn.cusum import Cusum
from hrsg_pinn.savgol import savgol_coefficients
from hrsg_plant_sim.model import ModelConfig, ModelParams, x2_from_x1_rate, x2_rate_c_s

#: Columns of a raw row (:func:`raw_row`): t, dt, x1, u, d1..d7, x2_hat, x2 measured (NaN: none).
RAW_WIDTH = 13


def raw_row(meas: Measurement, est: StateEstimate) -> tuple[float, ...] | None:
    """The raw row of sample k (:data:`RAW_WIDTH` columns); None if an input other than the
    measured x2 is not finite or dt_s <= 0 (the caller restarts its window)."""
    row = (meas.t_s, meas.dt_s, meas.x1_c, meas.u_cmd_kg_s, *meas.d.as_tuple(), est.x2_hat_c)
    if not all(math.isfinite(float(v)) for v in row) or meas.dt_s <= 0.0:
        return None
    return (*row, float(meas.x2_c))


def residual_scale(model: ModelParams, model_cfg: ModelConfig) -> float:
    """The residual's scale ``K3 u_max max(|d4 - d5|, 1)`` at the nominal disturbances, degC/s."""
    n = model_cfg.nominal
    return model.K3 * model_cfg.valve.u_max_kg_s * max(abs(n.d4 - n.d5), 1.0)


@dataclass(frozen=True)
class SgFits:
    """The Savitzky-Golay weights of one sample period: value, first and second derivative at
    the evaluation sample ``delay`` samples before the newest, over the whole window (x1) and
    over its newest ``x2_n`` samples (the measured x2, evaluated ``x2_delay`` before the
    newest); ``x2_lag_s``: the transmitter lag undone on the x2 fit."""

    c: tuple[np.ndarray, np.ndarray, np.ndarray]
    delay: int
    x2_c: tuple[np.ndarray, np.ndarray, np.ndarray]
    x2_n: int
    x2_delay: int
    x2_lag_s: float

    def uses_x2(self, raw: np.ndarray) -> bool:
        """The row of window ``raw`` is fitted on the measured x2 (its newest ``x2_n``
        samples all have one)."""
        return bool(np.isfinite(raw[-self.x2_n:, 12]).all())

    def delay_of(self, raw: np.ndarray) -> int:
        """Samples from the newest of ``raw`` to its row's evaluation sample."""
        return self.x2_delay if self.uses_x2(raw) else self.delay


def sg_fits(cfg: PinnConfig, plan: SamplePlan) -> SgFits:
    """The :class:`SgFits` of ``plan`` (``cfg.default``'s orders and transmitter lag)."""
    dp, dt = cfg.default, plan.dt_s
    off = (plan.sg_window - 1) // 2 - plan.sg_delay
    off2 = (plan.x2_sg_window - 1) // 2 - plan.x2_sg_delay
    c0, c1, c2 = (savgol_coefficients(plan.sg_window, dp.sg_order, m, dt, off) for m in (0, 1, 2))
    k0, k1, k2 = (savgol_coefficients(plan.x2_sg_window, dp.x2_sg_order, m, dt, off2)
                  for m in (0, 1, 2))
    return SgFits((c0, c1, c2), plan.sg_delay, (k0, k1, k2), plan.x2_sg_window,
                  plan.x2_sg_delay, dp.x2_lag_s)


def measured_row(raw: np.ndarray, fits: SgFits,
                 model: ModelParams) -> tuple[tuple[float, ...], float, float]:
    """Training row of the SG window ``raw`` (:func:`raw_row` rows, oldest first), and the
    min command and command span (kg/s) of the window the row was fitted on.

    Row: (t_c, x1_s, x2_hat_c, x2_m, dx2_m/dt, u_c, d2, d4, d5, d6) at the evaluation sample c.
    Where the newest ``fits.x2_n`` samples all have a measured x2, x2_m and dx2_m/dt are its
    SG fit over them (a first-order transmitter lag undone: x2 = y2 + tau y2', x2' = y2' +
    tau y2''), c ``fits.x2_delay`` before the newest; else from x1 over the whole window, c
    ``fits.delay`` before the newest (module docstring)."""
    x1 = raw[:, 2]
    if fits.uses_x2(raw):
        x2_meas = raw[-fits.x2_n:, 12]
        k0, k1, k2 = fits.x2_c
        h = len(raw) - 1 - fits.x2_delay                 # the evaluation sample
        x1s = float(k0 @ x1[-fits.x2_n:])
        x2m, x2dot = float(k0 @ x2_meas), float(k1 @ x2_meas)
        if fits.x2_lag_s > 0.0:
            x2m, x2dot = x2m + fits.x2_lag_s * x2dot, x2dot + fits.x2_lag_s * float(k2 @ x2_meas)
        u_win = raw[len(raw) - fits.x2_n + 1:, 3]        # the commands held on the intervals
        dc = Disturbances(*raw[h, 4:11].tolist())
    else:
        c0, c1, c2 = fits.c
        h = len(raw) - 1 - fits.delay
        x1s, x1d, x1dd = float(c0 @ x1), float(c1 @ x1), float(c2 @ x1)
        q = raw[:, 7] - model.K1 * raw[:, 4]             # d3 - K1 d1
        d7s, d7d = float(c0 @ raw[:, 10]), float(c1 @ raw[:, 10])
        qs, qd = float(c0 @ q), float(c1 @ q)
        dc = Disturbances(*raw[h, 4:11].tolist())
        x2m = float(x2_from_x1_rate(model, x1s, x1d, dc))
        x2dot = x1d + (x1dd / model.K2 + qd) / d7s - (x1d / model.K2 + qs) * d7d / d7s ** 2
        u_win = raw[1:, 3]
    u_c = 0.5 * (float(raw[h, 3]) + float(raw[h + 1, 3]))
    u_min = float(u_win.min())
    row = (float(raw[h, 0]), x1s, float(raw[h, 11]), x2m, x2dot, u_c,
           dc.d2, dc.d4, dc.d5, dc.d6)
    return row, u_min, float(u_win.max()) - u_min


def row_coefficients(model: ModelParams, scale: float, row: tuple[float, ...]) -> tuple[float,
                                                                                      float]:
    """(a, b) of a :func:`measured_row` row: scaled residual ``a + phi b``."""
    _, _, _, x2m, x2dot, u, d2, d4, d5, d6 = row
    d = Disturbances(d1=0.0, d2=d2, d3=0.0, d4=d4, d5=d5, d6=d6, d7=1.0)
    base = x2_rate_c_s(model, x2m, 0.0, d)
    spray = x2_rate_c_s(model, x2m, u, d) - base
    return (x2dot - base - spray) / scale, spray / scale


@dataclass(frozen=True)
class ResidualRow:
    """One residual row: evaluation time ``t_s``, coefficients ``a``, ``b`` (r = a + phi b),
    the SG window's min command and span (kg/s), and whether the gate lets it train."""

    t_s: float
    a: float
    b: float
    u_min_kg_s: float
    u_span_kg_s: float
    excited: bool


class MeasuredResidual:
    """The SG window over a sample stream and the residual row of each sample (module doc)."""

    def __init__(self, cfg: PinnConfig, model: ModelParams, model_cfg: ModelConfig) -> None:
        self.cfg = cfg
        self.model = model
        self.scale = residual_scale(model, model_cfg)
        self.plan: SamplePlan | None = None
        self._raw = RowRing(1, RAW_WIDTH)
        self._fits: SgFits | None = None
        self._last: tuple[float, float] | None = None     # (t, dt) of the newest raw row

    def clear(self) -> None:
        """Restart the SG window (after a hole in the data)."""
        self._raw.clear()
        self._last = None

    def _use_period(self, dt_s: float) -> SamplePlan:
        plan = self.plan
        if plan is None or plan.dt_s != dt_s:
            plan = sample_plan(self.cfg, dt_s)
            self._fits = sg_fits(self.cfg, plan)
            self._raw = RowRing(plan.sg_window, RAW_WIDTH)
            self._last = None
            self.plan = plan
        return plan

    def push(self, meas: Measurement, est: StateEstimate) -> ResidualRow | None:
        """Add sample k; its row once the SG window is full (None before, or when the row is
        not finite). Raises ValueError on a non-finite input or dt_s <= 0 (window restarted)."""
        raw = raw_row(meas, est)
        if raw is None:
            self.clear()
            raise ValueError(f"non-finite input or dt_s <= 0 at sample {meas.sample_index}")
        plan = self._use_period(float(meas.dt_s))
        if self._last is not None and (self._last[1] != meas.dt_s or not math.isclose(
                meas.t_s - self._last[0], meas.dt_s, rel_tol=1e-6, abs_tol=1e-9)):
            self._raw.clear()                 # a gap, a jump in time: restart
        self._raw.append(raw)
        self._last = (meas.t_s, meas.dt_s)
        if self._raw.n < plan.sg_window:
            return None
        assert self._fits is not None
        row, u_min, u_span = measured_row(self._raw.view(), self._fits, self.model)
        if not all(math.isfinite(v) for v in row):
            return None
        a, b = row_coefficients(self.model, self.scale, row)
        dp = self.cfg.default
        return ResidualRow(row[0], a, b, u_min, u_span,
                           u_min >= dp.u_gate_kg_s and u_span <= dp.u_span_max_kg_s)

    def state_dict(self) -> dict[str, object]:
        """The buffered raw rows (lists of floats) and the newest (t, dt)."""
        return {"raw": self._raw.view().tolist(), "last": self._last}

    def load_state_dict(self, d: dict[str, object]) -> None:
        """Inverse of :meth:`state_dict`."""
        rows = d["raw"]
        assert isinstance(rows, list)
        self.plan = None
        if rows:
            self._use_period(float(rows[-1][1]))
        for r in rows:
            self._raw.append(tuple(r))
        last = d["last"]
        self._last = None if last is None else (float(last[0]), float(last[1]))  # type: ignore[index]


#: Time unit of the change detector's CUSUM weight (its threshold is in std x this), s.
CUSUM_UNIT_S = 1.0


class ChangeDetector:
    """Two-sided CUSUM on a residual normalised by its running mean square (change detection).

    ``update(r, dt_s)``: for the first ``var_tau_s`` of residuals var is their mean square and
    nothing is judged; after that ``z = r / sqrt(var)`` goes to a :class:`hrsg_pinn.cusum.Cusum`
    (drift, threshold) with weight ``dt_s / 1 s``; on a change True is returned (the caller
    re-opens its window); otherwise ``var += alpha (r^2 - var)``,
    ``alpha = 1 - exp(-dt_s / var_tau_s)``. ``threshold`` 0: off (always False, no state).
    Units: r and var in the residual's units; drift in standard deviations, threshold in
    standard deviations x seconds (the rows are correlated over the filter window, so evidence
    accumulates per second, not per row: the same threshold holds at every sample period).
    """

    def __init__(self, threshold: float, drift: float, var_tau_s: float) -> None:
        self.threshold, self.var_tau_s = threshold, var_tau_s
        self.cusum = Cusum(threshold, drift)
        self.var: float | None = None
        self.seen_s = 0.0               # residual time seen so far (the warm-up), s

    def update(self, r: float, dt_s: float) -> bool:
        """Feed one residual; True when a change is detected (class docstring)."""
        if self.threshold <= 0.0 or not math.isfinite(r):
            return False
        if self.seen_s < self.var_tau_s:
            n = self.seen_s / dt_s
            self.var = (r * r + n * (self.var or 0.0)) / (n + 1.0)
            self.seen_s += dt_s
            return False
        assert self.var is not None
        z = r / math.sqrt(self.var) if self.var > 0.0 else 0.0
        if self.cusum.step(z, dt_s / CUSUM_UNIT_S):
            return True
        self.var += (1.0 - math.exp(-dt_s / self.var_tau_s)) * (r * r - self.var)
        return False

    @property
    def n_changes(self) -> int:
        """Changes declared so far."""
        return self.cusum.n_changes

    def state_dict(self) -> dict[str, float | int | None]:
        c = self.cusum
        return {"g_pos": c.g_pos, "g_neg": c.g_neg, "var": self.var,
                "seen_s": self.seen_s, "n_changes": c.n_changes}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict`; missing keys (an older checkpoint): a fresh state."""
        c = self.cusum
        c.g_pos, c.g_neg = float(d.get("g_pos", 0.0)), float(d.get("g_neg", 0.0))
        var = d.get("var")
        self.var = None if var is None else float(var)
        self.seen_s = float(d.get("seen_s", 0.0))
        c.n_changes = int(d.get("n_changes", 0))
