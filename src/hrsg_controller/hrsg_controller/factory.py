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
from hrsg_controller.pi_ff import PI_FF_SPECS, make_pi_ff, pi_ff_config_from_params
from hrsg_controller.pid import PID_SPECS, make_pi, make_pid, pid_configs_from_params
from hrsg_controller.smc import SMC_SPECS, VARIANTS, OneSidedSmc, smc_configs_from_params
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
from hrsg_core.schema import ParamSpec, build, param, specs, validate
from hrsg_plant_sim.model import ModelConfig, ModelParams

NODE_NAME = "hrsg_controller"
CONTROLLER_NAMES = CONTROLLERS


@dataclass(frozen=True)
class ControllerSettings:
    """The validated top-level keys of the section."""

    formulation: str = param("SMC law: paper = eq. 7 as printed, default = with integral "
                             "(equivalent-control) term, SMO-filtered x1 and valve-friendly "
                             "shaping",
                             choices=FORMULATIONS)
    apply_rate_limit: bool = param("limit the command to the valve's stroke rate "
                                   "(config/plant.yaml valve.rate_limit_kg_s2)")


TOP_SPECS: tuple[ParamSpec, ...] = specs(ControllerSettings)

#: Every parameter of the ``hrsg_controller`` section (for the node's declarations).
PARAMETER_SPECS: tuple[ParamSpec, ...] = TOP_SPECS + SMC_SPECS + PID_SPECS + PI_FF_SPECS


def validate_controller_params(params: Mapping[str, Any],
                               file: str | Path = "config/nodes.yaml") -> dict[str, Any]:
    """Check the whole section (unknown / missing / out-of-range keys raise ConfigError)."""
    return validate(PARAMETER_SPECS, params, file, NODE_NAME)


def load_controller_params(path: str | Path | None = None) -> dict[str, Any]:
    """The validated, flat ``hrsg_controller`` parameters of config/nodes.yaml (or ``path``)."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    return validate_controller_params(load_ros_parameters(NODE_NAME, file), file)


def make_controller(name: str, formulation: str, params: Mapping[str, Any] | None,
                    model_cfg: ModelConfig, model: ModelParams | None = None,
                    file: str | Path = "config/nodes.yaml") -> Controller:
    """A controller by ``name`` and ``formulation``.

    ``params``: the hrsg_controller ros__parameters (nested as in the YAML, or flat dotted;
    ``None`` reads config/nodes.yaml); the whole section is validated. ``model``: the model
    coefficients the SMC's lead term uses (default ``model_cfg.params``).
    """
    if name not in CONTROLLER_NAMES:
        raise ConfigError(file, "controller", f"unknown controller {name!r} "
                          f"(allowed: {list(CONTROLLER_NAMES)})")
    if formulation not in FORMULATIONS:
        raise ConfigError(file, f"{NODE_NAME}.formulation", f"unknown formulation "
                          f"{formulation!r} (allowed: {list(FORMULATIONS)})")
    if params is None:
        flat = load_controller_params()
    else:
        flat = validate_controller_params(params, file)
    rate = bool(flat["apply_rate_limit"])
    if name in VARIANTS:
        paper, default = smc_configs_from_params(flat, file, NODE_NAME)
        if name == CONTROLLER_ORACLE:         # the true phi: nothing to hold back
            default = dataclasses.replace(default, phi_band=0.0)
        return OneSidedSmc(name, formulation, paper, default,
                           model if model is not None else model_cfg.params,
                           ValveOutput(model_cfg.valve, rate))
    pid_cfg, pi_cfg = pid_configs_from_params(flat, file, NODE_NAME)
    if name == CONTROLLER_PID:
        return make_pid(pid_cfg, model_cfg, rate)
    if name in (CONTROLLER_PI_FF, CONTROLLER_PI_FF_FTC):
        return make_pi_ff(name, pi_cfg, pi_ff_config_from_params(flat, file, NODE_NAME),
                          model_cfg, rate, model)
    return make_pi(pi_cfg, model_cfg, rate)


def settings(params: Mapping[str, Any],
             file: str | Path = "config/nodes.yaml") -> ControllerSettings:
    """The top-level choices of the section (validated). The controller's NAME is not a key of
    this section: it is chosen per run (``make_controller(name, ...)``, graph.yaml)."""
    return build(ControllerSettings, validate_controller_params(params, file))


__all__ = ["make_controller", "load_controller_params", "validate_controller_params",
           "settings", "PARAMETER_SPECS", "CONTROLLER_NAMES", "ControllerSettings"]
