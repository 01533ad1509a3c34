"""In-process closed loop over the ROS-free cores, in the order of docs/CONTRACTS.md.

At sample k (t_k = k dt_s)::

    meas_k, truth_k = plant.measure()
    est_k   = smo.step(meas_k, phi_hat_{k-1})             # PINN's phi_hat of the previous sample
    fault_k = pinn.step(meas_k, est_k)
    cmd_k   = controller.step(meas_k, est_k, fault_for_controller_k, x1_ref(t_k))
    plant.apply(cmd_k.u_kg_s)

The cores are wrapped in the same safety layer as the node shells (config/safety.yaml), the
observer starts from a guess (the same call the observer node makes), ``smc-oracle`` gets the
true phi, ``x1_ref`` is the measured setpoint else the scenario's, the observer and the PINN use
the NOMINAL model. torch runs single-threaded unless ``torch_threads=None`` or
``HRSG_TORCH_THREADS``; results do not depend on it. The trace is collected into preallocated
arrays (:class:`~hrsg_core.trace.TraceBuilder`), or, with ``trace_csv``, streamed to that file
with the metrics computed online (:class:`~hrsg_core.metrics.MetricsAccumulator`) and a bounded
decimated copy (:class:`~hrsg_core.trace.DecimatedTrace`): memory independent of the duration.

The loop's conventions in full: docs/method-notes.md, "Closed-loop harness and preflight",
``hrsg_harness/closed_loop.py``.
"""
from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_controller.authority import x1_diagnosed_faulty
from hrsg_controller.factory import make_controller
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.metrics import MetricsAccumulator, compute_metrics
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.signals import (
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
    ValveHealth,
    setpoint_in_force,
)
from hrsg_core.trace import (
    DecimatedTrace,
    Trace,
    TraceBuilder,
    TraceStream,
    append_trace_rows,
)
from hrsg_core.validation import ObserverSafetyConfig, ValidationConfig
from hrsg_harness.run_inputs import NODE_SECTIONS, NodeConfigs, node_configs
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import Scenario

#: Controller names accepted by :func:`run_closed_loop` (hrsg_controller.factory).
CONTROLLERS: tuple[str, ...] = names.CONTROLLERS
#: Formulations: ``paper`` = equations as printed, ``default`` = what we run.
FORMULATIONS: tuple[str, ...] = names.FORMULATIONS

ORACLE = names.CONTROLLER_ORACLE


def limit_torch_threads(n: int | None = 1) -> int | None:
    """Set torch's intra-op threads to ``$HRSG_TORCH_THREADS`` or ``n`` (None: leave as is).

    Returns the thread count in effect (None if torch was left alone).
    """
    env = os.environ.get("HRSG_TORCH_THREADS")
    if env:
        try:
            n = max(1, int(env))
        except ValueError:
            raise ConfigError("$HRSG_TORCH_THREADS", "HRSG_TORCH_THREADS",
                              f"must be a positive integer, got {env!r}") from None
    if n is None:
        return None
    import torch  # lazy: torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def load_safety_params(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """``{node: ros__parameters}`` of config/safety.yaml (or ``path``) for the three cores."""
    file = Path(path) if path is not None else config_path("safety.yaml")
    return {node: load_ros_parameters(node, file) for node in NODE_SECTIONS}


@dataclass
class RunResult:
    """One closed-loop run: the trace, its metrics (:func:`compute_metrics`) and wall time.

    ``wall_s`` covers building the cores, the loop and the trace (not the metrics).
    ``timings_ns`` (only with ``timed=True``): per-sample wall time of each component, ns.
    ``trace_step``: 1 when ``trace`` holds every sample; k when the run was streamed to
    ``trace_csv`` and ``trace`` holds every k-th sample (for plots only).
    """

    trace: Trace
    metrics: dict[str, Any]
    wall_s: float
    scenario: Scenario | None = None
    controller: str = ""
    formulation: str = ""
    timings_ns: dict[str, np.ndarray] | None = field(default=None, repr=False)
    trace_step: int = 1
    trace_csv: Path | None = None


class ClosedLoop:
    """A prepared run: every configuration checked and every core built except the observer.

    Building validates the scenario against the model (:class:`Plant`), the node parameters
    (observer, PINN, controller) and the controller name/formulation, raising
    :class:`ConfigError` (file, key, allowed range) before anything runs. :meth:`run` runs once.
    ``node_params``: ``{node: ros__parameters}`` (checked here by :func:`node_configs`) or the
    :class:`NodeConfigs` already checked; ``node_params_file`` only names the source of
    ``node_params`` in error messages (and is read when ``node_params`` is None).
    ``torch_threads``: see :func:`limit_torch_threads`.
    """

    def __init__(self, scenario: Scenario, controller: str, formulation: str = "default", *,
                 model_cfg: ModelConfig | None = None,
                 node_params: Mapping[str, Mapping[str, Any]] | NodeConfigs | None = None,
                 node_params_file: str | Path | None = None,
                 safety_params: Mapping[str, Mapping[str, Any]] | None = None,
                 safety_params_file: str | Path | None = None,
                 torch_threads: int | None = 1, estimator: str = "pinn") -> None:
        limit_torch_threads(torch_threads)
        from hrsg_controller.safety import (  # lazy: startup
            ControllerSafetyConfig,
            SafeController,
            SafetyConfig,
        )
        from hrsg_observer.guarded import GuardedObserver  # lazy: startup
        from hrsg_pinn.estimators import guarded, make_fault_estimator  # lazy: torch
        from hrsg_pinn.guard import GuardConfig  # lazy: torch
        from hrsg_pinn.validated import ValidatedEstimator  # lazy: torch

        if node_params_file is not None:
            params_file: Path | str = Path(node_params_file)
        elif node_params is not None:
            params_file = "(node_params argument)"   # error messages must not blame nodes.yaml
        else:
            params_file = config_path("nodes.yaml")
        if controller not in CONTROLLERS:
            raise ConfigError("(command line)", "controller",
                              f"{controller!r} is not one of {list(CONTROLLERS)}")
        if formulation not in FORMULATIONS:
            raise ConfigError("(command line)", "formulation",
                              f"{formulation!r} is not one of {list(FORMULATIONS)}")
        self.scenario = scenario
        self.controller_name = controller
        self.formulation = formulation
        self.model_cfg = model_cfg if model_cfg is not None else load_model_config()
        # Checked once, up front (or already, by hrsg_harness.run_inputs.resolve_run_inputs).
        cfgs = (node_params if isinstance(node_params, NodeConfigs)
                else node_configs(node_params, params_file))
        self.configs = cfgs
        self.plant = Plant(scenario, self.model_cfg)
        s_file: Path | str = (Path(safety_params_file) if safety_params_file is not None else
                              "(safety_params argument)" if safety_params is not None
                              else config_path("safety.yaml"))
        sp = dict(safety_params) if safety_params is not None else load_safety_params(s_file)
        for node in NODE_SECTIONS:
            if node not in sp:
                raise ConfigError(s_file, node, "node section missing")
        self.safety_params = sp
        u_max = self.model_cfg.valve.u_max_kg_s

        def validation(node: str) -> ValidationConfig:
            return ValidationConfig.from_params(sp[node], u_max, s_file, node)

        self.observer = GuardedObserver(
            self.model_cfg, cfgs.observer, validation("hrsg_observer"),
            ObserverSafetyConfig.from_params(sp["hrsg_observer"], s_file), file=params_file)
        guard_cfg = GuardConfig.from_params(sp["hrsg_pinn"], s_file)
        if guard_cfg.checkpoint_path:   # the harness never writes checkpoint files
            guard_cfg = replace(guard_cfg, checkpoint_path="")
        self.pinn = ValidatedEstimator(
            guarded(make_fault_estimator(estimator, self.model_cfg,
                                         replace(cfgs.pinn, formulation=formulation),
                                         file=params_file), guard_cfg),
            validation("hrsg_pinn"))
        ctrl_cfg = cfgs.controller
        mc = self.model_cfg
        self.ctrl = SafeController(
            make_controller(controller, formulation, ctrl_cfg, mc, file=params_file),
            ControllerSafetyConfig(validation=validation("hrsg_controller"),
                                   safety=SafetyConfig.from_params(sp["hrsg_controller"], s_file)),
            u_max, mc.valve.rate_limit_kg_s2,
            lambda: make_controller("pi", formulation, ctrl_cfg, mc, file=params_file))
        self._used = False

    def run(self, *, timed: bool = False,
            on_sample: Callable[[Measurement, Truth, StateEstimate, FaultEstimate, ValveCommand],
                                None] | None = None, trace_csv: str | Path | None = None,
            progress: Callable[[int], None] | None = None,
            plot_rows: int = 20000,
            diagnosis: Callable[[Measurement, float], ValveHealth] | None = None,
            sensor_fault_action: bool = False) -> RunResult:
        """Run the scenario to the end; ``timed`` also records per-component step times.

        ``on_sample(meas, truth, est, fault, cmd)`` is called once per sample, after the plant
        applied the command (make_bags keeps every signal this way). ``trace_csv``: stream the
        trace to this file (module docstring); the result's trace is then every k-th sample, at
        most ``plot_rows`` rows. ``progress(samples_done)`` is called after every block of
        :data:`PROGRESS_BLOCK` samples. ``diagnosis(meas_k, x1_ref_k)`` (beyond the paper, e.g.
        :meth:`hrsg_diagnosis.diagnoser.Diagnoser.step`) returns sample k's valve health: its
        ``observer_leak_kg_s`` goes to the observer at sample k+1, and with
        ``sensor_fault_action`` a diagnosed outlet-transmitter fault
        (:func:`hrsg_controller.authority.x1_diagnosed_faulty`) makes the controller treat
        meas_{k+1} as unusable. None: the paper's loop bit for bit.
        """
        if self._used:
            raise RuntimeError("a ClosedLoop runs once; prepare a new one")
        self._used = True
        t_start = time.perf_counter()
        plant, pinn, ctrl, observer = self.plant, self.pinn, self.ctrl, self.observer
        n = self.scenario.n_samples
        stream = (_Stream(n, Path(trace_csv), self.scenario, plot_rows, self.model_cfg)
                  if trace_csv is not None else None)
        builder: TraceBuilder | TraceStream = (stream.trace if stream is not None
                                               else TraceBuilder(n))
        ref = plant.setpoint_at               # x1 reference at sample k, degC
        oracle = self.controller_name == ORACLE
        clock = time.perf_counter_ns if timed else _no_clock   # one loop body for both
        if timed:
            tim = {name: np.zeros(n, dtype=np.int64)
                   for name in ("plant", "smo", "pinn", "controller", "trace")}
            t_plant, t_smo, t_pinn, t_ctrl, t_trace = (
                tim[c] for c in ("plant", "smo", "pinn", "controller", "trace"))

        phi_prev = pinn.phi_hat
        leak_prev = 0.0
        x1_bad = False                        # the diagnosis distrusts x1 (sample k-1's verdict)
        measure, apply, smo_step, pinn_step, ctrl_step = (
            plant.measure, plant.apply, observer.step, pinn.step, ctrl.step)
        add = builder.add
        for k in range(n):
            c0 = clock()
            meas, truth = measure()
            c1 = clock()
            est = smo_step(meas, phi_prev, meas.t_s, leak_prev)
            c2 = clock()
            if est is None:
                raise _dropped(k, "observer")
            fault = pinn_step(meas, est, meas.t_s)
            c3 = clock()
            if fault is None:
                raise _dropped(k, "PINN")
            f_ctrl = replace(fault, phi_hat=truth.phi, confidence=1.0) if oracle else fault
            sp = setpoint_in_force(meas, ref(k))
            cmd = ctrl_step(meas, est, f_ctrl, sp, meas.t_s, x1_bad)
            c4 = clock()
            apply(cmd.u_kg_s)
            c5 = clock()
            add(meas, truth, est, fault, cmd)
            c6 = clock()
            if timed:
                t_plant[k] = (c1 - c0) + (c5 - c4)
                t_smo[k] = c2 - c1
                t_pinn[k] = c3 - c2
                t_ctrl[k] = c4 - c3
                t_trace[k] = c6 - c5
            if progress is not None and (k + 1) % PROGRESS_BLOCK == 0:
                progress(k + 1)
            if on_sample is not None:
                on_sample(meas, truth, est, fault, cmd)
            phi_prev = fault.phi_hat
            if diagnosis is not None:
                health = diagnosis(meas, sp)
                leak_prev = health.observer_leak_kg_s
                x1_bad = sensor_fault_action and x1_diagnosed_faulty(health)
        # The last row's interval [t_{n-1}, t_n): the plant's effective spray after the last apply.
        if stream is not None:
            stream.trace.finish(plant.u_eff_kg_s)
            stream.close()
            trace = stream.plot.build()
            wall = time.perf_counter() - t_start
            metrics = stream.metrics.result(wall_s=wall)
        else:
            assert isinstance(builder, TraceBuilder)
            builder.record_final_u_eff(plant.u_eff_kg_s)
            trace = builder.build()
            wall = time.perf_counter() - t_start
            metrics = compute_metrics(trace, self.scenario, wall_s=wall,
                                      valve=self.model_cfg.valve)
        return RunResult(trace=trace, metrics=metrics, wall_s=wall, scenario=self.scenario,
                         controller=self.controller_name, formulation=self.formulation,
                         timings_ns=tim if timed else None,
                         trace_step=stream.plot.step if stream is not None else 1,
                         trace_csv=stream.path if stream is not None else None)


def _no_clock() -> int:
    """The untimed run's clock: no reading."""
    return 0


def _dropped(k: int, core: str) -> RuntimeError:
    """The error for a sample a core dropped (the loop feeds each index once, in order)."""
    return RuntimeError(f"the {core} dropped sample {k} of the closed loop (duplicate or "
                        "out-of-order index): the harness feeds each sample once, in order")


#: Samples between two ``progress`` calls of :meth:`ClosedLoop.run`.
PROGRESS_BLOCK = 4096


class _Stream:
    """The sinks of a streamed run: trace.csv, online metrics, the decimated plot copy."""

    def __init__(self, n: int, path: Path, scenario: Scenario, plot_rows: int,
                 model_cfg: ModelConfig) -> None:
        self.path = path
        self.metrics = MetricsAccumulator(scenario, valve=model_cfg.valve)
        self.plot = DecimatedTrace(n, plot_rows)
        self._fh = path.open("w", newline="")
        self._header = True
        self.trace = TraceStream(n, [self._write, self.metrics.update, self.plot],
                                 block=PROGRESS_BLOCK)

    def _write(self, chunk: Trace) -> None:
        append_trace_rows(chunk, self._fh, header=self._header)
        self._header = False

    def close(self) -> None:
        self._fh.close()


def run_closed_loop(scenario: Scenario, controller: str, formulation: str = "default", *,
                    model_cfg: ModelConfig | None = None,
                    node_params: Mapping[str, Mapping[str, Any]] | None = None,
                    timed: bool = False, torch_threads: int | None = 1,
                    estimator: str = "pinn") -> RunResult:
    """Run ``scenario`` with ``controller`` (one of :data:`CONTROLLERS`) in-process.

    ``formulation`` (paper|default) selects the PINN's and the controller's formulation.
    ``model_cfg`` defaults to config/plant.yaml, ``node_params`` (``{node: ros__parameters}``
    for hrsg_observer, hrsg_pinn, hrsg_controller) to config/nodes.yaml. Raises
    :class:`ConfigError` for an invalid configuration before anything runs. ``timed`` records
    per-component step times; ``torch_threads`` see :func:`limit_torch_threads`.
    """
    loop = ClosedLoop(scenario, controller, formulation, model_cfg=model_cfg,
                      node_params=node_params, torch_threads=torch_threads, estimator=estimator)
    return loop.run(timed=timed)


def percentiles_us(samples_ns: np.ndarray,
                   qs: tuple[float, ...] = (50.0, 99.0)) -> dict[str, float]:
    """``{"p50_us": .., "p99_us": .., "mean_us": .., "n": ..}`` of a per-sample timing array."""
    if samples_ns.size == 0:
        return {**{f"p{q:g}_us": math.nan for q in qs}, "mean_us": math.nan, "n": 0}
    us = samples_ns.astype(np.float64) / 1e3
    out = {f"p{q:g}_us": float(np.percentile(us, q)) for q in qs}
    out["mean_us"] = float(us.mean())
    out["n"] = int(us.size)
    return out
