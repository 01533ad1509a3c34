"""Parameters of the online PINN (the ``hrsg_pinn`` section of config/nodes.yaml).

Every window and filter length is given in seconds; :func:`sample_plan` turns them into sample
counts for a sample period ``dt_s`` in :data:`hrsg_core.config.SAMPLE_PERIOD_RANGE_S`, so the
estimator behaves the same at every period in that range (at dt_s = 1 s the counts are the
seconds). :meth:`PinnConfig.from_params` refuses settings that give an unusable filter at any
period of the range (ConfigError naming the file and key).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrsg_core.config import SAMPLE_PERIOD_RANGE_S, ConfigError
from hrsg_core.names import FORMULATIONS
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, from_params, param, section, specs

NODE_NAME = "hrsg_pinn"


@dataclass(frozen=True)
class PaperPinnParams:
    """Eq. 4-6 as printed (``paper``)."""

    lr: float = param("gradient-descent learning rate eta of eq. 6", 0.0, 10.0)
    lam_reg: float = param("weight decay lambda_reg on ||W||^2 (eq. 5)", 0.0, 10.0)
    window_s: float = param("sliding window of recent samples (mini-batch), s", 0.5, 1e4)
    steps_per_sample: int = param("gradient steps per sample", 1, 100)


@dataclass(frozen=True)
class DefaultPinnParams:
    """The default formulation (``default``, hrsg_pinn.estimator's module docstring)."""

    lr: float = param("Adam learning rate", 0.0, 10.0)
    weight_lr_ratio: float = param("learning rate of the weights (all but the output bias) "
                                   "relative to lr: small keeps the net bias-dominated", 0.0, 1.0)
    steps_per_s: float = param("Adam steps per second of excited data (per excited sample: "
                               "round(steps_per_s dt_s), at least 1), 1/s", 0.01, 100.0)
    adam_beta1: float = param("Adam first-moment decay", 0.0, 0.9999)
    adam_beta2: float = param("Adam second-moment decay", 0.0, 0.999999)
    lam_reg: float = param("regularisation weight on ||W - W0||^2 (toward the initial weights)",
                           0.0, 10.0)
    lam_reg_bias: float = param("regularisation weight on the output bias's distance from its "
                                "initial value logit(phi_init) (the scalar part of the "
                                "estimate)", 0.0, 10.0)
    window_s: float = param("training window: excited samples younger than this, s", 1.0, 1e5)
    window_tau_s: float = param("recency weighting of the training window: sample weight "
                                "exp(-(t_newest - t_i)/window_tau_s) (0 = equal weights), s",
                                0.0, 1e5)
    min_excited_s: float = param("excited data needed before the first update, s (as many "
                                 "samples as fit in it, at least 1)", 0.0, 1e4)
    sg_window_s: float = param("Savitzky-Golay window for x1, x1', x1'', s (an odd number of "
                               "samples: 2 round(sg_window_s / (2 dt)) + 1)", 2.0, 1e4)
    sg_order: int = param("Savitzky-Golay polynomial order (>= 2 for x1'')", 2, 6)
    sg_delay_s: float = param("time between the newest sample and the point where the "
                              "Savitzky-Golay fit is evaluated (the training sample's delay; "
                              "sg_window_s / 2 = window centre), s (rounded to whole samples)",
                              0.5, 5e3)
    x2_sg_window_s: float = param("Savitzky-Golay window of the measured x2, where the plant has "
                                  "one, s (odd samples, at least x2_sg_order + 2, at most the "
                                  "sg_window_s ones)", 2.0, 1e4)
    x2_sg_order: int = param("Savitzky-Golay polynomial order of the measured x2's fit", 1, 6)
    x2_sg_delay_s: float = param("time between the newest sample and the point where the "
                                 "measured x2's fit is evaluated, s (rounded to whole samples, "
                                 "at most the x2 window's centre)", 0.5, 5e3)
    x2_lag_s: float = param("time constant of the plant's x2 transmitter (its thermowell), s: "
                            "the residual undoes it, x2 = y2 + tau y2' (0 = none; used only "
                            "where x2 is measured)", 0.0, 120.0)
    u_gate_kg_s: float = param("excitation gate: minimum spray command over the SG window, kg/s",
                               0.0, 1e3)
    u_span_max_kg_s: float = param("excitation gate: largest max-min spray command over the SG "
                                   "window, kg/s", 0.0, 1e3)
    phi_init: float = param("initial phi_hat (output bias logit(phi_init)), 0..1", 1e-4, 0.9999)
    phi_floor: float = param("lower bound of the output bias, as the phi_hat it would give alone "
                             "(logit(phi_floor)): keeps the sigmoid out of saturation near 0 so "
                             "a new fault is learned without first climbing back (0 = no "
                             "bound)", 0.0, 0.5)
    init_weight_std: float = param("std of the initial hidden/output weights (bias-dominated "
                                   "start)", 0.0, 10.0)
    max_phi_rate_per_s: float = param("divergence guard: largest phi_hat change per second of "
                                      "data (per sample: this times dt_s), 1/s", 1e-4, 1.0)
    confidence_tau_s: float = param("confidence decay time after the last excited sample, s",
                                    1.0, 1e6)
    change_threshold: float = param("change detection (hrsg_pinn.residual.ChangeDetector): "
                                    "CUSUM threshold on the newest row's normalised residual, "
                                    "each row weighted by dt_s / 1 s, standard deviations x "
                                    "seconds (0 = off)", 0.0, 1e4)
    change_drift: float = param("change detection: CUSUM drift, standard deviations",
                                0.0, 100.0)
    change_var_tau_s: float = param("change detection: time constant of the residual's running "
                                    "mean square, s", 1.0, 1e5)
    change_keep_s: float = param("on a detected change, training rows older than this before "
                                 "the newest row are dropped (the window re-opens), s",
                                 0.0, 1e5)


@dataclass(frozen=True)
class SamplePlan:
    """The second-valued settings as sample counts for one sample period ``dt_s``."""

    dt_s: float
    paper_window: int        # paper: training rows kept
    sg_window: int           # default: Savitzky-Golay window (odd)
    sg_delay: int            # default: samples from the newest to the evaluation point
    x2_sg_window: int        # default: the measured x2's SG window (odd, <= sg_window)
    x2_sg_delay: int         # default: its samples from the newest to the evaluation point
    min_samples: int         # default: excited rows needed before the first update
    steps: int               # default: Adam steps per excited sample
    max_phi_step: float      # default: largest phi_hat change per sample


def sample_plan(cfg: PinnConfig, dt_s: float) -> SamplePlan:
    """Sample counts of ``cfg``'s windows at sample period ``dt_s`` (s, > 0)."""
    dp = cfg.default
    n_sg = 2 * round(dp.sg_window_s / (2.0 * dt_s)) + 1
    delay = min(max(1, round(dp.sg_delay_s / dt_s)), (n_sg - 1) // 2)
    n_x2 = max(2 * round(dp.x2_sg_window_s / (2.0 * dt_s)) + 1, (dp.x2_sg_order + 2) | 1)
    n_x2 = min(n_x2, n_sg)
    delay_x2 = min(max(1, round(dp.x2_sg_delay_s / dt_s)), (n_x2 - 1) // 2)
    return SamplePlan(dt_s=dt_s, paper_window=max(1, round(cfg.paper.window_s / dt_s)),
                      sg_window=n_sg, sg_delay=delay, x2_sg_window=n_x2, x2_sg_delay=delay_x2,
                      min_samples=max(1, math.ceil(dp.min_excited_s / dt_s - 1e-9)),
                      steps=max(1, round(dp.steps_per_s * dt_s)),
                      max_phi_step=dp.max_phi_rate_per_s * dt_s)


@dataclass(frozen=True)
class PinnConfig:
    """PINN parameters (see :data:`PARAMETER_SPECS`)."""

    formulation: str = param("paper = eq. 4-6 as printed; default = measured-signal residual, "
                             "excitation gate, anchored regularisation", choices=FORMULATIONS)
    seed: int = param("torch seed of the weight initialisation", 0, 2 ** 31 - 1)
    hidden: int = param("hidden tanh units of the MLP", 1, 256)
    feature_scale_c: float = param("temperature scale of the normalised x1, x2 inputs, degC",
                                   0.1, 1000.0)
    paper: PaperPinnParams = section()
    default: DefaultPinnParams = section()

    @classmethod
    def from_params(cls, params: Mapping[str, Any], file: str | Path = "config/nodes.yaml",
                    overrides: Mapping[str, Any] | None = None,
                    overrides_file: str | Path = "") -> PinnConfig:
        """Validated config from a ``hrsg_pinn`` ros__parameters mapping (nested or flat;
        ``overrides``: flat names on top, as for :func:`hrsg_core.schema.validate`).

        Besides each key's range: at the longest period of SAMPLE_PERIOD_RANGE_S the SG window
        must hold more than ``sg_order + 1`` samples, and ``sg_delay_s`` must not pass the
        window's centre; the measured x2's window must fit in the x1 window and its fit hold
        more than ``x2_sg_order + 1`` samples, its delay not pass its centre."""
        cfg = from_params(cls, params, file, NODE_NAME, "", overrides, overrides_file)
        dp = cfg.default
        dt_max = SAMPLE_PERIOD_RANGE_S[1]
        n_min = sample_plan(cfg, dt_max).sg_window
        if n_min <= dp.sg_order + 1:
            raise ConfigError(file, f"{NODE_NAME}.default.sg_window_s",
                              f"{dp.sg_window_s} s gives {n_min} samples at dt_s = {dt_max} s: "
                              f"must give more than default.sg_order + 1 = {dp.sg_order + 1}")
        for delay, window in (("sg_delay_s", "sg_window_s"), ("x2_sg_delay_s", "x2_sg_window_s")):
            d_s, w_s = getattr(dp, delay), getattr(dp, window)
            if d_s > w_s / 2.0:
                raise ConfigError(file, f"{NODE_NAME}.default.{delay}",
                                  f"{d_s} s must be at most default.{window} / 2 = "
                                  f"{w_s / 2.0} s (the centre)")
        if dp.x2_sg_window_s > dp.sg_window_s:
            raise ConfigError(file, f"{NODE_NAME}.default.x2_sg_window_s",
                              f"{dp.x2_sg_window_s} s must be at most default.sg_window_s = "
                              f"{dp.sg_window_s} s (one window of samples holds both)")
        if dp.x2_sg_order + 1 >= n_min:
            raise ConfigError(file, f"{NODE_NAME}.default.x2_sg_order",
                              f"{dp.x2_sg_order} needs more than {dp.x2_sg_order + 1} samples, "
                              f"the SG window has {n_min} at dt_s = {dt_max} s")
        return cfg

    def with_formulation(self, formulation: str) -> PinnConfig:
        """The same config with another formulation (ConfigError if unknown)."""
        if formulation not in FORMULATIONS:
            raise ConfigError("(argument)", f"{NODE_NAME}.formulation",
                              f"must be one of {list(FORMULATIONS)}, got {formulation!r}")
        return replace(self, formulation=formulation)


#: Parameters of the ``hrsg_pinn`` section of config/nodes.yaml (values live there only).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(PinnConfig)


def load_pinn_config(path: str | Path | None = None) -> PinnConfig:
    """The PINN config from config/nodes.yaml (or ``path``)."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    return PinnConfig.from_params(load_ros_parameters(NODE_NAME, file), file)


def pinn_config(params: Mapping[str, Any] | None,
                file: str | Path = "config/nodes.yaml") -> PinnConfig:
    """The hrsg_pinn ros__parameters (None: config/nodes.yaml) checked once and built
    (:meth:`PinnConfig.from_params`)."""
    return PinnConfig.from_params(params, file) if params is not None else load_pinn_config()
