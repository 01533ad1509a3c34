"""Two-parameter valve fault estimate: loss of effectiveness ``phi`` and additive leak.

Model (linear in both parameters): ``u_eff = (1 - phi) u + leak`` (kg/s), with ``u_eff`` the
effective spray implied by the measured outlet temperature
(:class:`hrsg_diagnosis.residual.SprayInversion`) and ``u`` the command. Each parameter is
learned in the regime that shows it (leak with the valve closed or low, ``u <= u_low_kg_s``;
phi while spraying) by its own :class:`hrsg_pinn.rls.RecursiveLeastSquares` (forgetting
``exp(-dt / forgetting_tau_s)``, trace cap ``p_max``, values normalised by ``u_max``); the
spraying residual is also read as an additive ``excess`` (kg/s). Points with a command span
above ``u_span_max_kg_s`` are not learned.

Output per parameter: the value, a standard deviation and a confidence
``1 / (1 + (std / tol)^2)``. A two-sided :class:`hrsg_pinn.cusum.Cusum` (``change_drift``,
``change_threshold``) on the standardised error re-opens the covariance on a change.

Why one regression per regime, the excess, the variance estimate and the change detection in
full: docs/method-notes.md, "Valve and sensor diagnosis", ``hrsg_diagnosis/estimate.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrsg_diagnosis.config import EstimateParams
from hrsg_diagnosis.residual import SprayPoint
from hrsg_pinn.cusum import Cusum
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
    excess_kg_s: float = 0.0        # additive spray above (1 - phi) u + leak while spraying
    excess_std_kg_s: float = math.inf


#: Standardised errors beyond this count as this in the noise variance (a change must not
#: inflate the noise scale it is measured against).
_CLIP_SIGMAS = 3.0


class _Scalar:
    """One parameter: its RLS and the running variance of its prediction error."""

    def __init__(self, cfg: EstimateParams) -> None:
        self.cfg = cfg
        self.rls = RecursiveLeastSquares(1, 1.0, cfg.p0, p_max=cfg.p_max)
        self.s2: float | None = None
        self.change = Cusum(cfg.change_threshold, cfg.change_drift)
        self.n_updates = 0

    def update(self, h: float, y: float, dt_s: float) -> float:
        """Learn ``y = h theta``; the prediction error before the update (module docstring:
        normalised error variance, change detection)."""
        c = self.cfg
        lam = math.exp(-dt_s / c.forgetting_tau_s)
        v = 1.0 + h * h * float(self.rls.P[0, 0]) / lam
        err = self.rls.update((h,), y, forgetting=lam).error
        e2 = err * err / v
        self.n_updates += 1
        if self.s2 is not None and self.s2 > 0.0:
            e2 = min(e2, _CLIP_SIGMAS ** 2 * self.s2)
            if self.change.step(err / math.sqrt(self.s2 * v)):
                self.rls.P = np.full((1, 1), c.p_max)
        alpha = max(dt_s / c.noise_tau_s, 1.0 / self.n_updates)
        self.s2 = e2 if self.s2 is None else self.s2 + min(1.0, alpha) * (e2 - self.s2)
        return err

    @property
    def n_changes(self) -> int:
        """Changes declared so far."""
        return self.change.n_changes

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
        self._excess = _Scalar(self.cfg)
        self._excess_on = False

    def update(self, point: SprayPoint, dt_s: float) -> ParamEstimate:
        """Learn from ``point`` in its regime if the command was steady; the estimate."""
        c, um = self.cfg, self.u_max_kg_s
        u = point.u_kg_s
        if point.u_span_kg_s > c.u_span_max_kg_s:
            self._phi.age(dt_s)
            self._leak.age(dt_s)
            self._excess.age(dt_s)
            return self.current(False)
        if u <= c.u_low_kg_s:
            phi = min(1.0, max(0.0, self._phi.value()))
            err = self._leak.update(1.0, (point.u_eff_kg_s - (1.0 - phi) * u) / um, dt_s)
            self._phi.age(dt_s)
            self._excess.age(dt_s)
            self._excess_on = False
        else:
            y = (point.u_eff_kg_s - u - self._leak.value() * um) / um
            err = self._phi.update(-u / um, y, dt_s)
            n_changes = self._excess.n_changes
            self._excess.update(1.0, y, dt_s)
            self._excess_on = self._excess_on or self._excess.n_changes > n_changes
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
            error_kg_s=error_kg_s,
            excess_kg_s=self._excess.value() * um if self._excess_on else 0.0,
            excess_std_kg_s=self._excess.std() * um if self._excess_on else math.inf)


def shrunk(value: float, std: float) -> float:
    """``value * value^2 / (value^2 + std^2)``: the multiple of an estimate of standard
    deviation ``std`` with the least expected squared error (the estimate itself standing in
    for the unknown true value); 0 for a non-finite value or std, or a zero value."""
    v2 = value * value
    if not (math.isfinite(v2) and math.isfinite(std)) or v2 == 0.0:
        return 0.0
    return value * v2 / (v2 + std * std)


def _confidence(std: float, tol: float) -> float:
    """1 / (1 + (std / tol)^2); 0 for an infinite or NaN std."""
    if not math.isfinite(std):
        return 0.0
    return 1.0 / (1.0 + (std / tol) ** 2)
