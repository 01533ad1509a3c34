"""The fault estimators behind one interface, selected by name (``pinn`` | ``rls`` | ``ekf``).

Every estimator has ``step(meas, est) -> FaultEstimate``, ``phi_hat``, ``n_updates``,
``state_dict()`` / ``load_state_dict()`` (:class:`FaultEstimator`), so the guard, the node, the
harness, the observer and the controller do not know which one runs:

* ``pinn`` — the online PINN (:mod:`hrsg_pinn.estimator`, paper eq. 4-6; the default);
* ``rls`` — recursive least squares with forgetting on the PINN's measured-signal residual
  (:class:`hrsg_pinn.rls.RlsFaultEstimator`);
* ``ekf`` — EKF on [x1, x2, phi] (:class:`hrsg_pinn.ekf.EkfFaultEstimator`).

The peers read the PINN config's ``default`` section for what they share with it (excitation
gate, SG window, phi_init, phi_floor, max_phi_rate_per_s, window_s, min_excited_s,
confidence_tau_s) and their own sections from :data:`PEER_FILE` (``hrsg_pinn`` ->
``ros__parameters`` -> ``rls.*``, ``ekf.*``; :class:`PeerConfig`; read by the core loader, as
config/plant.yaml is). They have one formulation each (``formulation`` applies to the PINN
only). Which one runs: ``estimator`` of the harness / the fault-estimator node's shell
parameter ``estimator`` (config/graph.yaml). Guards: :func:`guarded`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from hrsg_core.config import ConfigError
from hrsg_core.names import ESTIMATORS
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamTable, section
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate
from hrsg_pinn.config import NODE_NAME, PinnConfig, pinn_config
from hrsg_pinn.ekf import EkfFaultEstimator, EkfParams
from hrsg_pinn.estimator import make_estimator
from hrsg_pinn.guard import GuardConfig, GuardedEstimator
from hrsg_pinn.peer_guard import PeerGuardedEstimator
from hrsg_pinn.peers import PeerEstimator
from hrsg_pinn.rls import RlsFaultEstimator, RlsParams
from hrsg_plant_sim.model import ModelConfig, ModelParams

#: The peers' parameter file (under config/).
PEER_FILE = "estimators.yaml"
DEFAULT_ESTIMATOR = ESTIMATORS[0]


class FaultEstimator(Protocol):
    """What every estimator provides (module docstring)."""

    n_updates: int

    @property
    def phi_hat(self) -> float: ...

    def step(self, meas: Measurement, est: StateEstimate) -> FaultEstimate: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, d: Mapping[str, Any]) -> None: ...


@dataclass(frozen=True)
class PeerConfig(ParamTable, node=NODE_NAME):
    """The peers' sections of config/estimators.yaml."""

    rls: RlsParams = section()
    ekf: EkfParams = section()


def check_estimator(name: Any, file: str | Path = "(command line)",
                    key: str = "--estimator") -> str:
    """``name`` if it is an estimator, else ConfigError naming ``key`` and the allowed values."""
    if name not in ESTIMATORS:
        raise ConfigError(file, key, f"unknown estimator {name!r} (allowed: {list(ESTIMATORS)})")
    return str(name)


def peer_config_from_params(params: Mapping[str, Any],
                            file: str | Path = "config/estimators.yaml") -> PeerConfig:
    """Validated :class:`PeerConfig` from a ros__parameters mapping (nested or flat); also
    refuses ``rls.p_max < rls.p0`` (ConfigError naming the key)."""
    cfg = PeerConfig.from_params(params, file)
    if cfg.rls.p_max < cfg.rls.p0:
        raise ConfigError(file, f"{NODE_NAME}.rls.p_max",
                          f"{cfg.rls.p_max} must be >= rls.p0 = {cfg.rls.p0}")
    return cfg


def load_peer_config(path: str | Path | None = None) -> PeerConfig:
    """The peers' config from config/estimators.yaml (or ``path``)."""
    file = Path(path) if path is not None else config_path(PEER_FILE)
    return peer_config_from_params(load_ros_parameters(NODE_NAME, file), file)


def make_fault_estimator(name: str, model_cfg: ModelConfig,
                         params: PinnConfig | Mapping[str, Any] | None = None,
                         peers: PeerConfig | None = None, formulation: str | None = None,
                         model: ModelParams | None = None,
                         file: str | Path = "config/nodes.yaml") -> FaultEstimator:
    """Estimator ``name`` (ConfigError if unknown). ``params``: the checked :class:`PinnConfig`
    or the hrsg_pinn ros__parameters (default config/nodes.yaml); ``peers``: default
    :func:`load_peer_config`; ``formulation`` (PINN only) and ``model`` (the estimator's model
    coefficients, default the nominal) as for :func:`hrsg_pinn.estimator.make_estimator`."""
    check_estimator(name)
    if name == "pinn":
        return make_estimator(model_cfg, params, formulation, model, file)
    cfg = params if isinstance(params, PinnConfig) else pinn_config(params, file)
    pc = peers if peers is not None else load_peer_config()
    m = model if model is not None else model_cfg.params
    if name == "rls":
        return RlsFaultEstimator(cfg, pc.rls, m, model_cfg)
    return EkfFaultEstimator(cfg, pc.ekf, m)


def guarded(estimator: FaultEstimator, cfg: GuardConfig) -> GuardedEstimator:
    """The estimator behind its guard: :class:`GuardedEstimator` for the PINN, the covariance-
    aware :class:`PeerGuardedEstimator` for rls/ekf."""
    if isinstance(estimator, PeerEstimator):
        return PeerGuardedEstimator(estimator, cfg)
    return GuardedEstimator(estimator, cfg)
