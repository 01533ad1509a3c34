"""The reference replay: the cores called directly, sample by sample, no ROS.

Per replay sample k: ``est_k = smo.step(meas_k, phi_hat_{k-1})`` (phi_hat_{k-1} the replayed
PINN's, else the recorded one; at k = 0 the PINN's initial estimate, else the recorded
``state_estimate[0].phi_hat_used``); ``fault_k = pinn.step(meas_k, est_k)``;
``rec_k = controller.step(meas_k, est_k, fault_k, x1_ref_k)`` with ``shadow = True``. A node not
chosen is replaced by its recorded signal (:func:`hrsg_replay.plan.plan_feeds`).
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from hrsg_controller.factory import make_controller
from hrsg_core.paths import config_path
from hrsg_core.signals import FaultEstimate, StateEstimate, ValveCommand
from hrsg_observer.smo import SmoConfig, make_observer
from hrsg_pinn.estimators import make_fault_estimator
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_replay.plan import (
    CONTROLLER,
    OBSERVER,
    PINN,
    Feeds,
    ReplayConfig,
    ReplayError,
    SetpointPlan,
    load_replay_params,
    plan_feeds,
    plan_setpoint,
)
from hrsg_replay.sources import RecordedSource, ReplaySample

T = TypeVar("T")


@dataclass
class ReplayResult:
    """One replay: inputs, per-sample outputs (replayed or fed from the recording), timing."""

    source: RecordedSource
    cfg: ReplayConfig
    feeds: Feeds
    setpoint: SetpointPlan
    samples: list[ReplaySample]
    states: list[StateEstimate | None]
    faults: list[FaultEstimate | None]
    recommendations: list[ValveCommand | None] | None
    reference_c: list[float]
    wall_s: float
    runner: str
    model_cfg: ModelConfig
    timings_ns: dict[str, np.ndarray] | None = None
    graph: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return len(self.samples)

    def produced(self, node: str) -> bool:
        return node in self.cfg.nodes

    @property
    def simulated_s(self) -> float:
        """Length of the replayed stretch in recording time, s."""
        if not self.samples:
            return 0.0
        return self.samples[-1].meas.t_s - self.samples[0].meas.t_s + self.samples[-1].meas.dt_s

    @property
    def rtf(self) -> float | None:
        """Recording seconds replayed per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else None


def _needed(value: T | None, what: str, index: int) -> T:
    """``value``, which :func:`~hrsg_replay.plan.plan_feeds` made sure the recording has."""
    if value is None:
        raise ReplayError(f"replay sample {index}: no {what} (replayed or recorded) to feed on")
    return value


def replay_inprocess(source: RecordedSource, cfg: ReplayConfig, *,
                     model_cfg: ModelConfig | None = None,
                     node_params: Mapping[str, Mapping[str, Any]] | None = None,
                     timed: bool = False) -> ReplayResult:
    """The replay of ``source`` with ``cfg`` (module docstring); ``timed``: per-sample step times
    in ``timings_ns``. Raises ReplayError / ConfigError before the first sample."""

    mc = model_cfg if model_cfg is not None else load_model_config()
    params = dict(node_params) if node_params is not None else load_replay_params(cfg)
    pfile: str | Path = (cfg.params_file if cfg.params_file is not None
                         else config_path("nodes.yaml"))
    feeds = plan_feeds(source, cfg.nodes)
    setpoint = plan_setpoint(source, cfg, mc)
    samples = source.all_samples()
    n = len(samples)
    ref = setpoint.in_force(samples)
    chosen = set(cfg.nodes)
    smo_cfg = SmoConfig.from_params(params["hrsg_observer"], pfile)   # checked once, up front
    pinn = (make_fault_estimator(cfg.estimator, mc, params["hrsg_pinn"],
                                 formulation=cfg.formulation, file=pfile)
            if PINN in chosen else None)
    ctrl = (make_controller(cfg.controller, cfg.formulation, params["hrsg_controller"], mc,
                            file=pfile) if CONTROLLER in chosen else None)
    prior = pinn.phi_hat if pinn is not None else feeds.initial_phi_hat
    states: list[StateEstimate | None] = []
    faults: list[FaultEstimate | None] = []
    recs: list[ValveCommand | None] | None = [] if ctrl is not None else None
    clock = time.perf_counter_ns
    tim = ({c: np.zeros(n, dtype=np.int64) for c in ("smo", "pinn", "controller")}
           if timed else None)
    smo = None
    t0 = time.perf_counter()
    for i, s in enumerate(samples):
        meas = s.meas
        c0 = clock()
        if OBSERVER in chosen:
            if smo is None:
                smo = make_observer(mc, meas, smo_cfg, file=pfile)
            prev = faults[i - 1] if i > 0 else None
            phi_prev = _needed(prior if prev is None else prev.phi_hat, "phi_hat_{k-1}", i)
            est: StateEstimate | None = smo.step(meas, float(phi_prev))
        else:
            est = s.state
        c1 = clock()
        fault = pinn.step(meas, _needed(est, "state estimate", i)) if pinn is not None \
            else s.fault
        c2 = clock()
        if ctrl is not None and recs is not None:
            cmd = ctrl.step(meas, _needed(est, "state estimate", i),
                            _needed(fault, "fault estimate", i), ref[i])
            recs.append(replace(cmd, shadow=True))
        c3 = clock()
        states.append(est)
        faults.append(fault)
        if tim is not None:
            tim["smo"][i], tim["pinn"][i], tim["controller"][i] = c1 - c0, c2 - c1, c3 - c2
    wall = time.perf_counter() - t0
    return ReplayResult(source=source, cfg=cfg, feeds=feeds, setpoint=setpoint,
                        samples=samples, states=states, faults=faults, recommendations=recs,
                        reference_c=ref, wall_s=wall, runner="in-process", model_cfg=mc,
                        timings_ns=tim)
