"""The divergence guard of the rls and ekf estimators: :class:`hrsg_pinn.guard.GuardedEstimator`
plus covariance checks (no ROS).

Every judgement of the PINN's guard applies (exception, non-finite phi_hat or loss, phi_hat
out of band, phi_hat rate; the weight checks see no network weights and pass). A result is also
bad when the estimator's covariance (``estimator.covariance()``) has a non-finite entry
(``covariance-non-finite``) or a negative diagonal entry or a trace above
``estimator.covariance_bound()`` (``covariance-diverged``). Restore, the confidence-0 rule and
checkpoints are the PINN guard's (module docstring of :mod:`hrsg_pinn.guard`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hrsg_core.signals import FaultEstimate, Measurement
from hrsg_pinn.guard import GuardConfig, GuardedEstimator

PEER_REASONS: tuple[str, ...] = ("covariance-non-finite", "covariance-diverged")


class PeerGuardedEstimator(GuardedEstimator):
    """:class:`GuardedEstimator` with the covariance checks (module docstring)."""

    def __init__(self, estimator: Any, cfg: GuardConfig) -> None:
        super().__init__(estimator, cfg)
        for reason in PEER_REASONS:
            self.counters[reason] = 0

    def _judge(self, fe: FaultEstimate, meas: Measurement) -> tuple[str, float]:
        reason, norm = super()._judge(fe, meas)
        if reason:
            return reason, norm
        cov = np.asarray(self.estimator.covariance(), dtype=np.float64)  # type: ignore[attr-defined]
        if not np.all(np.isfinite(cov)):
            return "covariance-non-finite", norm
        bound = float(self.estimator.covariance_bound())  # type: ignore[attr-defined]
        if np.any(np.diag(cov) < 0.0) or float(np.trace(cov)) > bound:
            return "covariance-diverged", norm
        return "", norm
