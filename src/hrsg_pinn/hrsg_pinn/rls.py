"""Recursive least squares with exponential forgetting (generic, n parameters, no ROS, no torch).

Model: ``target_k = regressor_k . theta + noise``. :class:`RecursiveLeastSquares` minimises
``sum_i forgetting^(k-i) (target_i - regressor_i . theta)^2`` recursively (forgetting in (0, 1];
1 = no forgetting), with the Joseph-form covariance update, its trace capped at ``n * p_max``,
``reset`` re-opening it to ``p0 I`` and optional box bounds on ``theta``.
Shared by the phi estimator :class:`RlsFaultEstimator` below (one parameter) and the valve
diagnosis (``[phi, leak]``: effective spray ``(1 - phi) u + leak`` is linear in both).

:class:`RlsFaultEstimator` (``estimator: rls``) fits phi to the default PINN's measured-signal
residual (:mod:`hrsg_pinn.residual`) with the PINN's excitation gate (otherwise phi_hat is held,
status HOLD), bounds ``[default.phi_floor, rls.phi_max]``, rate limit and confidence; forgetting
``exp(-dt_s / rls.memory_s)`` per update; ``loss``: the squared a-priori residual of the row
(dimensionless).

The update equations, why the Joseph form and the safeguards: docs/method-notes.md, "Fair
peers", ``hrsg_pinn/rls.py``.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_core.schema import param
from hrsg_core.signals import (
    STATUS_HOLD,
    STATUS_INVALID_INPUT,
    STATUS_OK,
    FaultEstimate,
    Measurement,
    StateEstimate,
)
from hrsg_pinn.config import PinnConfig
from hrsg_pinn.peers import PeerEstimator
from hrsg_pinn.residual import MeasuredResidual
from hrsg_plant_sim.model import ModelConfig, ModelParams


@dataclass(frozen=True)
class RlsResult:
    """After one update: ``estimate`` (n,), ``covariance`` (n, n) (copies), prediction
    ``error`` of the target before the update (target units)."""

    estimate: np.ndarray
    covariance: np.ndarray
    error: float


class RecursiveLeastSquares:
    """n-parameter RLS with forgetting (module docstring).

    ``n`` >= 1 parameters; ``forgetting`` in (0, 1]; ``p0`` > 0: initial covariance ``p0 I``;
    ``theta0``: initial estimate (default zeros); ``p_max`` (>= p0, default inf): cap of
    ``trace(P) / n``; ``lower``/``upper``: per-parameter bounds (None: unbounded). Raises
    ValueError for any setting outside these ranges.
    """

    def __init__(self, n: int, forgetting: float, p0: float,
                 theta0: Sequence[float] | None = None, p_max: float = math.inf,
                 lower: Sequence[float] | None = None,
                 upper: Sequence[float] | None = None) -> None:
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be an int >= 1, got {n!r}")
        if not (0.0 < forgetting <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        if not (math.isfinite(p0) and p0 > 0.0):
            raise ValueError(f"p0 must be a finite number > 0, got {p0!r}")
        if not p_max >= p0:
            raise ValueError(f"p_max must be >= p0 = {p0}, got {p_max!r}")
        self.n, self.forgetting, self.p0, self.p_max = n, float(forgetting), float(p0), p_max
        self.lower = self._vector(lower, -math.inf, "lower")
        self.upper = self._vector(upper, math.inf, "upper")
        if np.any(self.lower > self.upper):
            raise ValueError(f"lower {self.lower.tolist()} exceeds upper {self.upper.tolist()}")
        self.theta0 = self._vector(theta0, 0.0, "theta0")
        if not np.all(np.isfinite(self.theta0)):
            raise ValueError(f"theta0 must be finite, got {self.theta0.tolist()}")
        self.theta = np.clip(self.theta0, self.lower, self.upper)
        self.P = self.p0 * np.eye(n)
        self.n_updates = 0

    def _vector(self, v: Sequence[float] | None, fill: float, what: str) -> np.ndarray:
        if v is None:
            return np.full(self.n, fill)
        out = np.asarray(v, dtype=np.float64).reshape(-1)
        if out.shape != (self.n,):
            raise ValueError(f"{what} must have {self.n} entries, got {len(out)}")
        return out

    @property
    def estimate(self) -> np.ndarray:
        """The current estimate (a copy)."""
        return self.theta.copy()

    @property
    def covariance(self) -> np.ndarray:
        """The current covariance P (a copy)."""
        return self.P.copy()

    def reset(self, theta: Sequence[float] | None = None) -> None:
        """Re-open the covariance to ``p0 I``; the estimate is kept (or set to ``theta``)."""
        if theta is not None:
            self.theta = np.clip(self._vector(theta, 0.0, "theta"), self.lower, self.upper)
        self.P = self.p0 * np.eye(self.n)

    def update(self, regressor: Sequence[float] | np.ndarray, target: float,
               forgetting: float | None = None) -> RlsResult:
        """One RLS step (module docstring); ``forgetting`` overrides the factor for this step.

        Raises ValueError (state unchanged) if the regressor has the wrong length, or the
        regressor, target or resulting estimate/covariance is not finite."""
        h = np.asarray(regressor, dtype=np.float64).reshape(-1)
        if h.shape != (self.n,):
            raise ValueError(f"regressor must have {self.n} entries, got {h.size}")
        y = float(target)
        lam = self.forgetting if forgetting is None else float(forgetting)
        if not (np.all(np.isfinite(h)) and math.isfinite(y) and 0.0 < lam <= 1.0):
            raise ValueError(f"non-finite regressor/target or forgetting outside (0, 1]: "
                             f"h={h.tolist()}, y={y!r}, lam={lam!r}")
        e = y - float(h @ self.theta)
        Ph = self.P @ h
        k = Ph / (lam + float(h @ Ph))
        theta = np.clip(self.theta + k * e, self.lower, self.upper)
        A = np.eye(self.n) - np.outer(k, h)
        P = (A @ self.P @ A.T + lam * np.outer(k, k)) / lam
        P = 0.5 * (P + P.T)
        cap = self.n * self.p_max
        tr = float(np.trace(P))
        if tr > cap:
            P *= cap / tr
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(P))):
            raise ValueError("RLS update produced a non-finite estimate or covariance")
        self.theta, self.P = theta, P
        self.n_updates += 1
        return RlsResult(theta.copy(), P.copy(), e)

    def state_dict(self) -> dict[str, Any]:
        """Estimate, covariance and update count (fresh copies)."""
        return {"theta": self.theta.copy(), "P": self.P.copy(), "n_updates": self.n_updates}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (ValueError if the sizes do not match)."""
        theta = np.asarray(d["theta"], dtype=np.float64).reshape(-1)
        P = np.asarray(d["P"], dtype=np.float64)
        if theta.shape != (self.n,) or P.shape != (self.n, self.n):
            raise ValueError(f"state of size {theta.size} does not fit an RLS of size {self.n}")
        self.theta, self.P = theta.copy(), P.copy()
        self.n_updates = int(d["n_updates"])


@dataclass(frozen=True)
class RlsParams:
    """The ``rls`` section of the fault estimator's peer parameters (config/estimators.yaml)."""

    memory_s: float = param("forgetting time constant: factor exp(-dt_s / memory_s) per update, "
                            "s", 1.0, 1e6)
    p0: float = param("initial variance of phi_hat, also after a restart, dimensionless^2 "
                      "(> 0)", 1e-12, 1e6)
    p_max: float = param("cap of the variance of phi_hat (>= p0), dimensionless^2", 1e-12, 1e6)
    phi_max: float = param("upper bound of phi_hat, dimensionless", 0.01, 0.9999)


class RlsFaultEstimator(PeerEstimator):
    """phi by recursive least squares on the measured-signal residual (module docstring)."""

    def __init__(self, cfg: PinnConfig, rls: RlsParams, model: ModelParams,
                 model_cfg: ModelConfig) -> None:
        if rls.p_max < rls.p0:
            raise ValueError(f"rls.p_max {rls.p_max} must be >= rls.p0 {rls.p0}")
        super().__init__(cfg, rls.phi_max)
        self.params = rls
        self.residual = MeasuredResidual(cfg, model, model_cfg)
        dp = cfg.default
        self.rls = RecursiveLeastSquares(1, 1.0, rls.p0, [dp.phi_init], rls.p_max,
                                         [dp.phi_floor], [rls.phi_max])
        self._window: deque[float] = deque()      # evaluation times of the excited rows
        self._t_last_excited: float | None = None
        self._fill = 0.0

    def covariance(self) -> np.ndarray:
        """The RLS covariance (1 x 1), and its bound for the guard: :meth:`covariance_bound`."""
        return self.rls.P

    def covariance_bound(self) -> float:
        """Largest trace the covariance may have: the RLS cap (plus rounding)."""
        return self.params.p_max * (1.0 + 1e-9)

    def _out(self, meas: Measurement, active: bool, loss: float, excitation: float,
             status: int) -> FaultEstimate:
        conf = 0.0
        if self._t_last_excited is not None:
            conf = self._fill * math.exp(-max(0.0, meas.t_s - self._t_last_excited)
                                         / self.cfg.default.confidence_tau_s)
        return FaultEstimate(sample_index=meas.sample_index, phi_hat=self._phi_hat,
                             confidence=float(conf), learning_active=active, loss=loss,
                             excitation_kg_s=excitation, status=status)

    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate:
        """Buffer sample k; one RLS update if its row is excited; phi_hat_k."""
        try:
            row = self.residual.push(meas, est)
        except ValueError:
            self.n_rejected += 1
            return self._out(meas, False, math.nan, 0.0, STATUS_INVALID_INPUT)
        if row is None:
            return self._out(meas, False, math.nan, 0.0, STATUS_HOLD)
        if not row.excited:
            return self._out(meas, False, math.nan, row.u_min_kg_s, STATUS_HOLD)
        dp, dt = self.cfg.default, float(meas.dt_s)
        window = self._window
        window.append(row.t_s)
        while window and window[0] < row.t_s - dp.window_s:
            window.popleft()
        self._t_last_excited = meas.t_s
        self._fill = min(1.0, len(window) * dt / dp.window_s)
        plan = self.residual.plan
        if plan is None or len(window) < plan.min_samples:
            return self._out(meas, False, math.nan, row.u_min_kg_s, STATUS_HOLD)
        res = self.rls.update([-row.b], row.a, math.exp(-dt / self.params.memory_s))
        phi = self._bounded(float(res.estimate[0]), dt)
        self.rls.theta[0] = phi
        self._phi_hat = phi
        self.n_updates += 1
        return self._out(meas, True, res.error * res.error, row.u_min_kg_s, STATUS_OK)

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`load_state_dict` needs, as plain floats and lists."""
        rls = self.rls.state_dict()
        return {"theta": rls["theta"].tolist(), "P": rls["P"].tolist(),
                "rls_updates": rls["n_updates"], "window": list(self._window),
                "t_last_excited": self._t_last_excited, "fill": self._fill,
                "residual": self.residual.state_dict(), **self._counters()}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict`."""
        self.rls.load_state_dict({"theta": d["theta"], "P": d["P"],
                                  "n_updates": d["rls_updates"]})
        self._load_counters(d)
        self._window = deque(float(t) for t in d["window"])
        t = d["t_last_excited"]
        self._t_last_excited = None if t is None else float(t)
        self._fill = float(d["fill"])
        self.residual.load_state_dict(dict(d["residual"]))
