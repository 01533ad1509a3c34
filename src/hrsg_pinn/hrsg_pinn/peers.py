"""What the rls and ekf fault estimators share (no ROS): phi_hat, counters, and the PINN's
bounds on a phi step.

:meth:`PeerEstimator._bounded` takes a new phi estimate to ``[default.phi_floor, phi_max]`` and
moves phi_hat by at most ``default.max_phi_rate_per_s * dt_s`` (counted in ``n_clipped``), the
same bounds the default PINN's trust region applies.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hrsg_pinn.config import PinnConfig


class PeerEstimator:
    """Base of :class:`hrsg_pinn.rls.RlsFaultEstimator` and :class:`hrsg_pinn.ekf.
    EkfFaultEstimator` (module docstring); ``phi_max``: the estimator's upper bound."""

    def __init__(self, cfg: PinnConfig, phi_max: float) -> None:
        self.cfg = cfg
        self.phi_max = phi_max
        self._phi_hat = float(cfg.default.phi_init)
        self.n_updates = 0
        self.n_rejected = 0
        self.n_clipped = 0

    @property
    def phi_hat(self) -> float:
        """The current estimate, dimensionless."""
        return self._phi_hat

    def _bounded(self, phi: float, dt_s: float) -> float:
        """``phi`` within the bounds and the largest step from phi_hat (module docstring)."""
        dp = self.cfg.default
        phi = min(self.phi_max, max(dp.phi_floor, phi))
        step = dp.max_phi_rate_per_s * dt_s
        if abs(phi - self._phi_hat) > step:
            phi = self._phi_hat + math.copysign(step, phi - self._phi_hat)
            self.n_clipped += 1
        return phi

    def _counters(self) -> dict[str, Any]:
        return {"phi_hat": self._phi_hat, "n_updates": self.n_updates,
                "n_rejected": self.n_rejected, "n_clipped": self.n_clipped}

    def _load_counters(self, d: Mapping[str, Any]) -> None:
        self._phi_hat = float(d["phi_hat"])
        self.n_updates, self.n_rejected = int(d["n_updates"]), int(d["n_rejected"])
        self.n_clipped = int(d["n_clipped"])
