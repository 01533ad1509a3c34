"""ROS-free input validation in front of the guarded PINN, shared by the PINN node and the
in-process harness.

Per sample: ``validator.check(meas, now_s)``; a duplicate or out-of-order sample is dropped
(None, nothing published); any other rejection publishes ``STATUS_INVALID_INPUT`` with the
guard's last good ``phi_hat`` (confidence 0, learning off) and does not step the learner;
an accepted sample goes to :meth:`hrsg_pinn.guard.GuardedEstimator.step` (divergence detection,
restore, periodic checkpoint). On healthy data this is the bare estimator's output.
"""
from __future__ import annotations

import math

from hrsg_core.signals import STATUS_INVALID_INPUT, FaultEstimate, Measurement, StateEstimate
from hrsg_core.validation import MeasurementValidator, Reason, ValidationConfig
from hrsg_pinn.guard import GuardedEstimator

DROP_REASONS: frozenset[Reason] = frozenset({Reason.DUPLICATE, Reason.OUT_OF_ORDER})


class ValidatedEstimator:
    """MeasurementValidator + GuardedEstimator (module docstring)."""

    def __init__(self, guard: GuardedEstimator, validation: ValidationConfig) -> None:
        self.guard = guard
        self.validator = MeasurementValidator(validation)

    @property
    def phi_hat(self) -> float:
        """The guard's last good phi_hat (the initial one before any sample)."""
        return self.guard.phi_hat

    def step(self, meas: Measurement, est: StateEstimate, now_s: float) -> FaultEstimate | None:
        """Fault estimate of sample ``meas.sample_index``; None when the sample is dropped.

        ``now_s``: the caller's clock, s (sim time in lockstep).
        """
        verdict = self.validator.check(meas, now_s)
        if verdict.ok:
            return self.guard.step(meas, est)
        if verdict.reason in DROP_REASONS:
            return None
        index = meas.sample_index if isinstance(meas.sample_index, int) else -1
        return FaultEstimate(sample_index=index, phi_hat=self.guard.phi_hat, confidence=0.0,
                             learning_active=False, loss=math.nan, excitation_kg_s=0.0,
                             status=STATUS_INVALID_INPUT)
