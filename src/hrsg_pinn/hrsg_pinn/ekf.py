"""Extended Kalman filter on the augmented state [x1, x2, phi] (``estimator: ekf``; no ROS).

Process (eq. 2 of :mod:`hrsg_plant_sim.model`, the one home of the physics), phi a random walk::

    x1' = x1_rate(x1, x2, d)          x2' = x2_rate(x2, (1 - phi) u, d)          phi' = w_phi

Measurement: the measured x1 with variance ``ekf.r_x1_c2``; ``ekf.substeps`` Euler steps per
dt_s, Joseph-form update. The prediction and the Jacobian: docs/method-notes.md, "Fair peers",
``hrsg_pinn/ekf.py``.

Output contract (as the PINN's):

* **Excitation gate**: phi is corrected only while every command over the last
  ``default.sg_window_s`` is at least ``default.u_gate_kg_s`` and their span at most
  ``default.u_span_max_kg_s`` (phi is unobservable without spray); otherwise the phi row of the
  gain is zeroed (x1, x2 still tracked), phi_hat held, status HOLD, and phi's variance grows by
  ``q_phi dt`` up to ``ekf.p0_phi``.
* **Bounds**: phi_hat within ``[default.phi_floor, ekf.phi_max]``, moving at most
  ``default.max_phi_rate_per_s * dt_s`` per sample.
* **Confidence** ``max(0, 1 - sqrt(P_phi / p0_phi))``: 0 at the start, near 1 once phi is well
  determined, falling as P_phi grows while unexcited. ``loss``: normalised innovation squared.
* Non-finite input or dt_s <= 0: status INVALID_INPUT, state untouched. The first sample
  initialises x1 = measured x1, x2 = the steady x2 eq. 2 implies for it, phi = phi_init.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_core import signals as sig
from hrsg_core.schema import param
from hrsg_core.signals import Disturbances, FaultEstimate, Measurement, StateEstimate
from hrsg_pinn.config import PinnConfig
from hrsg_pinn.peers import PeerEstimator
from hrsg_plant_sim.model import ModelParams, x1_rate_c_s, x2_from_x1_rate, x2_rate_c_s

_POS = 1e-12      # smallest accepted variance: "positive"


@dataclass(frozen=True)
class EkfParams:
    """The ``ekf`` section of the fault estimator's peer parameters (config/estimators.yaml)."""

    q_x1_c2_s: float = param("process noise of x1, degC^2 per s (> 0)", _POS, 1e6)
    q_x2_c2_s: float = param("process noise of x2, degC^2 per s (> 0)", _POS, 1e6)
    q_phi_1_s: float = param("random-walk intensity of phi, 1/s (> 0)", _POS, 1.0)
    r_x1_c2: float = param("variance of the measured x1, degC^2 (> 0)", _POS, 1e6)
    p0_x2_c2: float = param("initial variance of x2, degC^2 (> 0)", _POS, 1e6)
    p0_phi: float = param("initial (and largest) variance of phi (> 0)", _POS, 1.0)
    p_max_trace: float = param("divergence guard: largest plausible trace of the covariance",
                               _POS, 1e9)
    phi_max: float = param("upper bound of phi_hat, dimensionless", 0.01, 0.9999)
    substeps: int = param("explicit Euler steps of the prediction per sample", 1, 1000)


class EkfFaultEstimator(PeerEstimator):
    """Augmented-state EKF estimating phi (module docstring)."""

    def __init__(self, cfg: PinnConfig, ekf: EkfParams, model: ModelParams) -> None:
        super().__init__(cfg, ekf.phi_max)
        self.params, self.model = ekf, model
        self.x = np.array([math.nan, math.nan, cfg.default.phi_init])
        self.P = np.diag([ekf.r_x1_c2, ekf.p0_x2_c2, ekf.p0_phi])
        self.Q = np.diag([ekf.q_x1_c2_s, ekf.q_x2_c2_s, ekf.q_phi_1_s])
        self._prev: tuple[float, Disturbances] | None = None     # (t, d) of the last sample
        self._u_hist: deque[tuple[float, float]] = deque()        # (t, u) over the gate window
        self._dt = math.nan

    def covariance(self) -> np.ndarray:
        """The filter's covariance of [x1, x2, phi]."""
        return self.P

    def covariance_bound(self) -> float:
        """Largest plausible trace of the covariance (``ekf.p_max_trace``)."""
        return self.params.p_max_trace

    def _jacobian(self, x: np.ndarray, u: float, d: Disturbances) -> tuple[np.ndarray,
                                                                          np.ndarray]:
        """(f(x), A = df/dx) of the augmented process at ``x`` under command ``u``."""
        p = self.model
        x1, x2, phi = float(x[0]), float(x[1]), float(x[2])
        ue = (1.0 - phi) * u
        f1 = x1_rate_c_s(p, x1, x2, d)
        f2 = x2_rate_c_s(p, x2, ue, d)
        A = np.zeros((3, 3))
        A[0, 0] = x1_rate_c_s(p, x1 + 1.0, x2, d) - f1
        A[0, 1] = x1_rate_c_s(p, x1, x2 + 1.0, d) - f1
        A[1, 1] = x2_rate_c_s(p, x2 + 1.0, ue, d) - f2
        A[1, 2] = -u * (x2_rate_c_s(p, x2, ue + 1.0, d) - f2)
        return np.array([f1, f2, 0.0]), A

    def _predict(self, elapsed_s: float, dt_s: float, u: float, d: Disturbances) -> None:
        n = self.params.substeps * max(1, math.ceil(elapsed_s / dt_s - 1e-9))
        h = elapsed_s / n
        eye = np.eye(3)
        for _ in range(n):
            f, A = self._jacobian(self.x, u, d)
            F = eye + h * A
            self.x = self.x + h * f
            self.P = F @ self.P @ F.T + self.Q * h
        p0 = self.params.p0_phi
        if self.P[2, 2] > p0:                  # cap phi's variance (row/column scaled: PSD kept)
            s = math.sqrt(p0 / self.P[2, 2])
            self.P[2, :] *= s
            self.P[:, 2] *= s

    def _excited(self, t_s: float, u: float) -> bool:
        dp = self.cfg.default
        hist = self._u_hist
        hist.append((t_s, u))
        while hist and hist[0][0] <= t_s - dp.sg_window_s:
            hist.popleft()
        us = [v for _, v in hist]
        full = t_s - hist[0][0] >= dp.sg_window_s - 1.5 * self._dt
        return full and min(us) >= dp.u_gate_kg_s and max(us) - min(us) <= dp.u_span_max_kg_s

    def _out(self, meas: Measurement, active: bool, loss: float, excitation: float,
             status: int) -> FaultEstimate:
        var = float(self.P[2, 2])
        conf = max(0.0, 1.0 - math.sqrt(max(0.0, var) / self.params.p0_phi))
        return FaultEstimate(sample_index=meas.sample_index, phi_hat=self._phi_hat,
                             confidence=conf, learning_active=active, loss=loss,
                             excitation_kg_s=excitation, status=status)

    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate:
        """Predict from the previous sample, correct with the measured x1; phi_hat_k.

        ``est`` (the SMO's) is not used: the filter estimates x2 itself."""
        vals = (meas.t_s, meas.dt_s, meas.x1_c, meas.u_cmd_kg_s, *meas.d.as_tuple())
        if not all(math.isfinite(float(v)) for v in vals) or meas.dt_s <= 0.0:
            self.n_rejected += 1
            return self._out(meas, False, math.nan, 0.0, sig.STATUS_INVALID_INPUT)
        self._dt = float(meas.dt_s)
        u = float(meas.u_cmd_kg_s)
        if self._prev is None or meas.t_s <= self._prev[0]:
            self.x[0] = meas.x1_c
            self.x[1] = float(x2_from_x1_rate(self.model, meas.x1_c, 0.0, meas.d))
            self._prev = (meas.t_s, meas.d)
            self._u_hist.clear()
            self._excited(meas.t_s, u)
            return self._out(meas, False, math.nan, u, sig.STATUS_HOLD)
        self._predict(meas.t_s - self._prev[0], self._dt, u, self._prev[1])
        self._prev = (meas.t_s, meas.d)
        excited = self._excited(meas.t_s, u)
        ekf = self.params
        S = float(self.P[0, 0]) + ekf.r_x1_c2
        K = self.P[:, 0] / S
        if not excited:
            K[2] = 0.0
        innov = meas.x1_c - float(self.x[0])
        self.x = self.x + K * innov
        A = np.eye(3)
        A[:, 0] -= K
        self.P = A @ self.P @ A.T + ekf.r_x1_c2 * np.outer(K, K)
        self.P = 0.5 * (self.P + self.P.T)
        u_min = min(v for _, v in self._u_hist)
        if not excited:
            self.x[2] = self._phi_hat
            return self._out(meas, False, math.nan, u_min, sig.STATUS_HOLD)
        phi = self._bounded(float(self.x[2]), self._dt)
        self.x[2] = phi
        self._phi_hat = phi
        self.n_updates += 1
        return self._out(meas, True, innov * innov / S, u_min, sig.STATUS_OK)

    def state_dict(self) -> dict[str, Any]:
        """Everything :meth:`load_state_dict` needs, as plain floats and lists."""
        prev = None if self._prev is None else [self._prev[0], list(self._prev[1].as_tuple())]
        return {"x": self.x.tolist(), "P": self.P.tolist(), "prev": prev,
                "u_hist": [list(r) for r in self._u_hist], "dt": self._dt, **self._counters()}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (ValueError if the shapes do not fit)."""
        x, P = np.array(d["x"], dtype=np.float64), np.array(d["P"], dtype=np.float64)
        if x.shape != (3,) or P.shape != (3, 3):
            raise ValueError("EKF state must be 3 values and a 3 x 3 covariance")
        self.x, self.P = x, P
        self._load_counters(d)
        prev = d["prev"]
        self._prev = None if prev is None else (float(prev[0]), Disturbances(*prev[1]))
        self._u_hist = deque((float(t), float(u)) for t, u in d["u_hist"])
        self._dt = float(d["dt"])
