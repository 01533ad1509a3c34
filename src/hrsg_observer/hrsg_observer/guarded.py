"""ROS-free safety wrapper of the SMO, shared by the observer node and the in-process harness.

Per sample (docs/method-notes.md, Safety layer)::

    verdict = validator.check(meas, now_s)
    duplicate / out-of-order  -> dropped: nothing is published (returns None)
    other rejection           -> the SMO is not stepped; the held estimate (last x_hat) is
                                 returned with valid=False (e1 = NaN: no innovation exists)
    ok                        -> est = smo.step(meas, phi_hat_prev); monitor.check(est);
                                 after reinit_after_samples diverged estimates the SMO is
                                 re-initialised from this measurement (x1_hat = y, x2_hat =
                                 steady x2 for y, as at start-up) and the monitor acknowledges.

The SMO itself is built at the first accepted measurement (:func:`make_observer`); on healthy
data the wrapper changes nothing (tests/ros/test_graph_lockstep.py compares the graph with the
harness bit for bit).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hrsg_core.signals import Measurement, StateEstimate
from hrsg_core.validation import (
    MeasurementValidator,
    ObserverSafetyConfig,
    Reason,
    StateEstimateMonitor,
    ValidationConfig,
)
from hrsg_observer.smo import SlidingModeObserver, SmoConfig, make_observer
from hrsg_plant_sim.model import ModelConfig

#: Rejections after which nothing is published (the sample was already processed or is older).
DROP_REASONS: frozenset[Reason] = frozenset({Reason.DUPLICATE, Reason.OUT_OF_ORDER})


class GuardedObserver:
    """Validator + SMO + divergence monitor (module docstring)."""

    def __init__(self, model_cfg: ModelConfig, smo_params: SmoConfig | Mapping[str, Any],
                 validation: ValidationConfig, safety: ObserverSafetyConfig,
                 file: str | Path = "(parameters)") -> None:
        self.model_cfg = model_cfg
        self.smo_params = smo_params
        self.file = file
        self.validator = MeasurementValidator(validation)
        self.monitor = StateEstimateMonitor(safety)
        self.smo: SlidingModeObserver | None = None
        self._held: StateEstimate | None = None

    def step(self, meas: Measurement, phi_hat_prev: float, now_s: float,
             leak_hat_kg_s: float = 0.0) -> StateEstimate | None:
        """Estimate of sample ``meas.sample_index``; None when the sample is dropped.

        ``now_s``: the caller's clock, s (sim time in lockstep, the node clock in realtime).
        ``leak_hat_kg_s``: the diagnosis's leak of sample k-1 (SlidingModeObserver.step).
        """
        verdict = self.validator.check(meas, now_s)
        if not verdict.ok:
            if verdict.reason in DROP_REASONS:
                return None
            return self._held_estimate(meas.sample_index if isinstance(meas.sample_index, int)
                                       else -1, phi_hat_prev)
        if self.smo is None:
            self.smo = make_observer(self.model_cfg, meas, self.smo_params, file=self.file)
        est = self.smo.step(meas, phi_hat_prev, leak_hat_kg_s)
        self.monitor.check(est)
        if self.monitor.should_reinit:
            fresh = make_observer(self.model_cfg, meas, self.smo_params, file=self.file)
            self.smo.reset(fresh.x1_hat_c, fresh.x2_hat_c)
            self.monitor.acknowledge_reinit()
        self._held = est
        return est

    def _held_estimate(self, index: int, phi_hat_prev: float) -> StateEstimate:
        """The last estimate, re-stamped for ``index``, flagged invalid (NaN before any)."""
        h = self._held
        phi = float(phi_hat_prev) if math.isfinite(phi_hat_prev) else math.nan
        if h is None:
            return StateEstimate(index, math.nan, math.nan, math.nan, phi, valid=False)
        return StateEstimate(index, h.x1_hat_c, h.x2_hat_c, math.nan, h.phi_hat_used, valid=False)
