"""Two-parameter valve fault estimate: loss of effectiveness ``phi`` and additive leak.

Model (linear in both parameters): ``u_eff = (1 - phi) u + leak``, with ``u_eff`` the
effective spray implied by the measured outlet temperature
(:class:`hrsg_diagnosis.residual.SprayInversion`) and ``u`` the command. In closed loop the
controller holds ``u_eff`` near the spray the outlet needs, so a slowly growing phi moves ``u``
with ``u_eff`` fixed: one regression over both parameters would read that as a valve that does
not follow its command. Each parameter is therefore learned in the regime that shows it, by
its own :class:`hrsg_pinn.rls.RecursiveLeastSquares` (one parameter each, forgetting
``exp(-dt / forgetting_tau_s)``, trace cap ``p_max``; values normalised by ``u_max``)::

    valve closed or low (u <= u_low_kg_s): (u_eff - (1 - phi) u) / u_max = leak / u_max
    valve spraying      (u >  u_low_kg_s): (u_eff - u - leak) / u_max   = -phi u / u_max

Standard deviations are ``sqrt(P s2)`` with ``s2`` a running variance of that RLS's prediction
error; confidence ``1 / (1 + (std / tol)^2)``: the parameter not seen in the current regime
loses confidence as its covariance grows. Points with a command span above
``u_span_max_kg_s`` (valve stroking) are not learned.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrsg_diagnosis.config import EstimateParams
from hrsg_diagnosis.residual import SprayPoint
from hrsg_pinn.rls import RecursiveLeastSquares


@dataclass(frozen=True)
class ParamEstimate:
    """[phi, leak] now: values, standard deviations, confidences (0..1), and whether this
    sample updated them. phi dimensionless, leak in kg/s."""

    phi: float
    phi_std: float
    phi_confidence: float
    leak_kg_s: float
    leak_std_kg_s: float
    leak_confidence: float
    updated: bool
    error_kg_s: float = math.nan    # prediction error of u_eff before the update, kg/s


class _Scalar:
    """One parameter: its RLS and the running variance of its prediction error."""

    def __init__(self, cfg: EstimateParams) -> None:
        self.cfg = cfg
        self.rls = RecursiveLeastSquares(1, 1.0, cfg.p0, p_max=cfg.p_max)
        self.s2: float | None = None

    def update(self, h: float, y: float, dt_s: float) -> float:
        """Learn ``y = h theta``; the prediction error before the update."""
        lam = math.exp(-dt_s / self.cfg.forgetting_tau_s)
        err = self.rls.update((h,), y, forgetting=lam).error
        alpha = min(1.0, dt_s / self.cfg.noise_tau_s)
        self.s2 = err * err if self.s2 is None else self.s2 + alpha * (err * err - self.s2)
        return err

    def age(self, dt_s: float) -> None:
        """A sample in the other regime: the covariance grows as under forgetting (capped)."""
        lam = math.exp(-dt_s / self.cfg.forgetting_tau_s)
        self.rls.P = np.minimum(self.rls.P / lam, self.cfg.p_max)

    def value(self) -> float:
        return float(self.rls.theta[0])

    def std(self) -> float:
        s2 = self.s2 if self.s2 is not None else math.inf
        return math.sqrt(max(float(self.rls.P[0, 0]), 0.0) * s2)


class TwoParamEstimator:
    """[phi, leak] by regime (module docstring)."""

    def __init__(self, cfg: EstimateParams, u_max_kg_s: float) -> None:
        self.cfg = cfg
        self.u_max_kg_s = float(u_max_kg_s)
        self.reset()

    def reset(self) -> None:
        """Back to the prior (phi = leak = 0, covariance p0)."""
        self._phi = _Scalar(self.cfg)
        self._leak = _Scalar(self.cfg)

    def update(self, point: SprayPoint, dt_s: float) -> ParamEstimate:
        """Learn from ``point`` in its regime if the command was steady; the estimate."""
        c, um = self.cfg, self.u_max_kg_s
        u = point.u_kg_s
        if point.u_span_kg_s > c.u_span_max_kg_s:
            self._phi.age(dt_s)
            self._leak.age(dt_s)
            return self.current(False)
        if u <= c.u_low_kg_s:
            phi = min(1.0, max(0.0, self._phi.value()))
            err = self._leak.update(1.0, (point.u_eff_kg_s - (1.0 - phi) * u) / um, dt_s)
            self._phi.age(dt_s)
        else:
            err = self._phi.update(-u / um, (point.u_eff_kg_s - u - self._leak.value() * um) / um,
                                   dt_s)
            self._leak.age(dt_s)
        return self.current(True, err * um)

    def current(self, updated: bool = False, error_kg_s: float = math.nan) -> ParamEstimate:
        """The estimate without learning (held)."""
        c, um = self.cfg, self.u_max_kg_s
        phi_std, leak_std = self._phi.std(), self._leak.std() * um
        return ParamEstimate(
            phi=self._phi.value(), phi_std=phi_std,
            phi_confidence=_confidence(phi_std, c.phi_tol),
            leak_kg_s=self._leak.value() * um, leak_std_kg_s=leak_std,
            leak_confidence=_confidence(leak_std, c.leak_tol_kg_s), updated=updated,
            error_kg_s=error_kg_s)


def _confidence(std: float, tol: float) -> float:
    """1 / (1 + (std / tol)^2); 0 for an infinite or NaN std."""
    if not math.isfinite(std):
        return 0.0
    return 1.0 / (1.0 + (std / tol) ** 2)
