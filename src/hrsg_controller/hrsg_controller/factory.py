"""Build any spray controller by name from the ``hrsg_controller`` section of config/nodes.yaml.

Names: ``smc`` (eq. 7 with the PINN's phi_hat), ``smc-oracle`` (the harness passes the true
phi), ``smc-nofault`` (phi_hat forced to 0), ``pid`` (the paper's PID, section 5), ``pi`` (the
SIMC-tuned PI), ``pi-ff`` / ``pi-ff-ftc`` (that PI plus the model feedforward, without / with
fault compensation: hrsg_controller.pi_ff). ``formulation`` (``paper`` | ``default``) selects
eq. 7 as printed or our default SMC law (hrsg_controller.smc); the baselines have one law each
and ignore it. ``smc-oracle`` is built with ``phi_band`` = 0: its phi is the truth, with no
estimate jitter to hold back.

Every controller has ``step(meas, est, phi_hat, x1_ref_c) -> ValveCommand`` and
``reset(u_init_kg_s=0.0)`` (hrsg_controller.base.Controller).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_controller.base import Controller, ValveOutput
from hrsg_controller.pi_ff import PiFfConfig, make_pi_ff
from hrsg_controller.pid import PiConfig, PidConfig, make_pi, make_pid
from hrsg_controller.smc import VARIANTS, OneSidedSmc, SmcParams
from hrsg_core.config import ConfigError
from hrsg_core.names import (
    CONTROLLER_ORACLE,
    CONTROLLER_PI_FF,
    CONTROLLER_PI_FF_FTC,
    CONTROLLER_PID,
    CONTROLLERS,
    FORMULATIONS,
)
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, from_params, param, section, specs, validate
from hrsg_plant_sim.model import ModelConfig, ModelParams

NODE_NAME = "hrsg_controller"
CONTROLLER_NAMES = CONTROLLERS


@dataclass(frozen=True)
class ControllerConfig:
    """The ``hrsg_controller`` section of config/nodes.yaml, checked once
    (:func:`controller_config`): the top-level choices and every controller's sub-mapping."""

    formulation: str = param("SMC law: paper = eq. 7 as printed, default = with integral "
                             "(equivalent-control) term, SMO-filtered x1 and valve-friendly "
                             "shaping",
                             choices=FORMULATIONS)
    apply_rate_limit: bool = param("limit the command to the valve's stroke rate "
                                   "(config/plant.yaml valve.rate_limit_kg_s2)")
    smc: SmcParams = section()
    pid: PidConfig = section()
    pi: PiConfig = section()
    pi_ff: PiFfConfig = section()


#: Every parameter of the ``hrsg_controller`` section (for the node's declarations).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(ControllerConfig)


def controller_config(params: Mapping[str, Any] | None,
                      file: str | Path = "config/nodes.yaml") -> ControllerConfig:
    """The section (nested as in the YAML, or flat dotted; None: read config/nodes.yaml)
    checked against :data:`PARAMETER_SPECS` and built; unknown / missing / out-of-range keys
    raise ConfigError naming ``file`` and ``hrsg_controller.<key>``."""
    if params is None:
        file = config_path("nodes.yaml")
        params = load_ros_parameters(NODE_NAME, file)
    return from_params(ControllerConfig, params, file, NODE_NAME)


def load_controller_params(path: str | Path | None = None) -> dict[str, Any]:
    """The checked, flat ``hrsg_controller`` parameters of config/nodes.yaml (or ``path``): a
    mapping to vary before :func:`controller_config`."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    return validate(PARAMETER_SPECS, load_ros_parameters(NODE_NAME, file), file, NODE_NAME)


def make_controller(name: str, formulation: str,
                    params: ControllerConfig | Mapping[str, Any] | None,
                    model_cfg: ModelConfig, model: ModelParams | None = None,
                    file: str | Path = "config/nodes.yaml") -> Controller:
    """A controller by ``name`` and ``formulation``.

    ``params``: the checked :class:`ControllerConfig`, or the hrsg_controller ros__parameters
    that :func:`controller_config` checks (``None`` reads config/nodes.yaml). ``model``: the
    model coefficients the SMC's lead term uses (default ``model_cfg.params``).
    """
    if name not in CONTROLLER_NAMES:
        raise ConfigError(file, "controller", f"unknown controller {name!r} "
                          f"(allowed: {list(CONTROLLER_NAMES)})")
    if formulation not in FORMULATIONS:
        raise ConfigError(file, f"{NODE_NAME}.formulation", f"unknown formulation "
                          f"{formulation!r} (allowed: {list(FORMULATIONS)})")
    cfg = params if isinstance(params, ControllerConfig) else controller_config(params, file)
    rate = cfg.apply_rate_limit
    if name in VARIANTS:
        default = cfg.smc.default
        if name == CONTROLLER_ORACLE:         # the true phi: nothing to hold back
            default = dataclasses.replace(default, phi_band=0.0)
        return OneSidedSmc(name, formulation, cfg.smc.paper, default,
                           model if model is not None else model_cfg.params,
                           ValveOutput(model_cfg.valve, rate))
    if name == CONTROLLER_PID:
        return make_pid(cfg.pid, model_cfg, rate)
    if name in (CONTROLLER_PI_FF, CONTROLLER_PI_FF_FTC):
        return make_pi_ff(name, cfg.pi, cfg.pi_ff, model_cfg, rate, model)
    return make_pi(cfg.pi, model_cfg, rate)


__all__ = ["make_controller", "controller_config", "load_controller_params", "PARAMETER_SPECS",
           "CONTROLLER_NAMES", "ControllerConfig"]
