"""The paper's superheater/desuperheater model (eq. 1-2): the ONE home of the physics.

States: ``x1`` outlet steam temperature (measured, y = x1), ``x2`` attemperator (after-spray)
steam temperature (not measured). Input ``u`` >= 0: spray flow in kg/s. Fault ``phi`` in [0, 1]:
loss of effectiveness, effective input ``(1 - phi) u`` (plus any stuck-open leak, which the
multiplicative model does not describe and which the simulator adds on its own).

Eq. 2 of the paper::

    dx1/dt = K2 (K1 d1 + d7 (x2 - x1) - d3)
    dx2/dt = K3 [ (d2 + (1-phi) u)(d4 - x2) - (1-phi) u (d4 - d5) + m_in d6 ]

The second line equals the mixing balance ``K3 [d2 (d4 - x2) + u_eff (d5 - x2) + m_in d6]``
with ``u_eff = (1 - phi) u``; we evaluate that form. The functions are plain arithmetic, so they
accept floats, numpy arrays and torch tensors alike (the PINN's physics residual calls them).

Numbers live in ``config/plant.yaml`` (provenance there); :func:`load_model_config` reads it.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError
from hrsg_core.params import read_yaml_file
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, build, param, specs, validate
from hrsg_core.signals import DISTURBANCE_NAMES, Disturbances


@dataclass(frozen=True)
class ModelParams:
    """Lumped coefficients of eq. 2 (see config/plant.yaml for provenance).

    K1: H/Cp, K*(kg/s steam)/(kg/s fuel). K2: 1/(rho_s V_s), 1/kg. K3: 1/m_out, 1/kg.
    m_in_kg: the paper's m_in multiplying d6, kg.
    """

    K1: float = param("H/Cp, K*(kg/s steam)/(kg/s fuel)", 1e-6, 1e6)
    K2: float = param("1/(rho_s V_s), 1/kg", 1e-9, 1.0)
    K3: float = param("1/m_out, 1/kg", 1e-9, 1.0)
    m_in_kg: float = param("the paper's m_in multiplying d6, kg", 0.0, 1e6)

    def scaled(self, K1: float = 1.0, K2: float = 1.0, K3: float = 1.0) -> ModelParams:
        """Model mismatch: a copy with K1, K2, K3 multiplied by the given factors."""
        return replace(self, K1=self.K1 * K1, K2=self.K2 * K2, K3=self.K3 * K3)


@dataclass(frozen=True)
class ValveParams:
    """Spray valve: range 0..u_max_kg_s, rate limit, position-transmitter noise."""

    u_max_kg_s: float = param("valve range (spray-flow equivalent), kg/s", 0.01, 1e3)
    rate_limit_kg_s2: float = param("stroke rate limit, kg/s per s", 1e-6, 1e3)
    position_noise_kg_s: float = param("position-transmitter noise (std), kg/s", 0.0, 10.0)


@dataclass(frozen=True)
class LumpedParams:
    """Distributed superheater (``plant.model: lumped``, hrsg_plant_sim.lumped): how the
    steam-equivalent capacity 1/K2 splits into steam and tube wall, and the wall-to-steam heat
    transfer at the nominal point (config/plant.yaml ``lumped``, provenance there)."""

    steam_mass_kg: float = param("steam hold-up of the superheater, kg (the rest of 1/K2 is "
                                 "tube wall, steam-equivalent)", 1.0, 1e5)
    wall_to_steam_dt_c: float = param("wall-to-steam temperature difference at the nominal "
                                      "heat input, degC", 0.1, 200.0)
    flow_exponent: float = param("exponent of the steam flow in the wall-to-steam heat "
                                 "transfer coefficient", 0.0, 1.0)


@dataclass(frozen=True)
class ModelConfig:
    """Everything config/plant.yaml holds (``lumped``: None when the file has no such section)."""

    params: ModelParams
    nominal: Disturbances
    valve: ValveParams
    setpoint_c: float
    substeps: int
    source: str
    lumped: LumpedParams | None = None


def x1_rate_c_s(p: ModelParams, x1_c: Any, x2_c: Any, d: Disturbances) -> Any:
    """Paper eq. 2, first line: dx1/dt = K2 (K1 d1 + d7 (x2 - x1) - d3), degC/s."""
    return p.K2 * (p.K1 * d.d1 + d.d7 * (x2_c - x1_c) - d.d3)


def x2_rate_c_s(p: ModelParams, x2_c: Any, u_eff_kg_s: Any, d: Disturbances) -> Any:
    """Paper eq. 2, second line, with u_eff = (1 - phi) u (plus leak in the simulator), degC/s.

    K3 [(d2 + u_eff)(d4 - x2) - u_eff (d4 - d5) + m_in d6]
      = K3 [d2 (d4 - x2) + u_eff (d5 - x2) + m_in d6].
    """
    return p.K3 * (d.d2 * (d.d4 - x2_c) + u_eff_kg_s * (d.d5 - x2_c) + p.m_in_kg * d.d6)


def x2_from_x1_rate(p: ModelParams, x1_c: Any, x1_rate: Any, d: Disturbances) -> Any:
    """Invert eq. 2's first line for x2: x2 = x1 + (dx1/dt / K2 - K1 d1 + d3) / d7.

    This links the unmeasured x2 to the measured x1 and its derivative (used by the PINN to
    build a residual from measured signals, see docs/method-notes.md).
    """
    return x1_c + (x1_rate / p.K2 - p.K1 * d.d1 + d.d3) / d.d7


def effective_spray_kg_s(u_kg_s: Any, phi: Any, leak_kg_s: Any = 0.0) -> Any:
    """Spray that reaches the steam: (1 - phi) u from the multiplicative fault, plus a leak."""
    return (1.0 - phi) * u_kg_s + leak_kg_s


def valve_spray_kg_s(u_cmd_kg_s: float, phi: float, leak_frac: float, u_max_kg_s: float) -> float:
    """Spray through the faulty valve: (1 - phi) u (eq. 2) plus a stuck-open leak ``leak_frac``
    of the range (additive, outside the paper's model), the total capped at ``u_max_kg_s``."""
    return min(u_max_kg_s, (1.0 - phi) * u_cmd_kg_s + leak_frac * u_max_kg_s)


def steady_x2_c(p: ModelParams, u_eff_kg_s: float, d: Disturbances) -> float:
    """x2 at which dx2/dt = 0 for a given effective spray (mixing balance)."""
    return (d.d2 * d.d4 + u_eff_kg_s * d.d5 + p.m_in_kg * d.d6) / (d.d2 + u_eff_kg_s)


def steady_x1_c(p: ModelParams, x2_c: float, d: Disturbances) -> float:
    """x1 at which dx1/dt = 0 for a given x2."""
    return x2_c + (p.K1 * d.d1 - d.d3) / d.d7


def spray_for_setpoint_kg_s(p: ModelParams, x1_ref_c: Any, d: Disturbances) -> Any:
    """Effective spray that holds x1 at ``x1_ref_c`` in steady state (may be < 0: no spray can).

    From dx1/dt = 0: x2* = x1_ref - (K1 d1 - d3)/d7; from dx2/dt = 0:
    u_eff = (d2 (d4 - x2*) + m_in d6) / (x2* - d5).
    """
    x2_star = x1_ref_c - (p.K1 * d.d1 - d.d3) / d.d7
    return (d.d2 * (d.d4 - x2_star) + p.m_in_kg * d.d6) / (x2_star - d.d5)


#: Allowed range of each nominal disturbance in config/plant.yaml (units: signals.Disturbances).
_NOMINAL_RANGES: dict[str, tuple[float, float]] = {
    "d1": (0, 1e3), "d2": (0.1, 1e3), "d3": (-1e5, 1e5), "d4": (0, 700), "d5": (0, 400),
    "d6": (-10, 10), "d7": (0.1, 1e3)}

#: Every key of config/plant.yaml.
PLANT_FILE_SPECS: tuple[ParamSpec, ...] = (
    specs(ModelParams, "model.")
    + tuple(ParamSpec(f"nominal_disturbances.{k}", f"nominal {k}", float, *_NOMINAL_RANGES[k])
            for k in DISTURBANCE_NAMES)
    + specs(ValveParams, "valve.")
    + (ParamSpec("setpoint_c", "outlet temperature setpoint, degC", float, 0.0, 700.0),
       ParamSpec("integrator.substeps", "RK4 substeps per sample interval", int, 1, 1000)))

#: Keys of the optional ``lumped`` section of config/plant.yaml.
LUMPED_FILE_SPECS: tuple[ParamSpec, ...] = specs(LumpedParams, "lumped.")


def check_feasible(mc: ModelConfig, file: str | Path | None = None) -> None:
    """ConfigError (naming ``file`` and the key) unless the model can run at its nominal
    disturbances: the paper's assumption 3, ``K2 d7^2 < 1``, and a steady spray that holds
    ``setpoint_c`` inside the valve range ``[0, u_max]`` (else the run starts with the valve
    saturated and the outlet off the setpoint)."""
    src = file if file is not None else mc.source
    p, d, u_max = mc.params, mc.nominal, mc.valve.u_max_kg_s
    k2d7 = p.K2 * d.d7 ** 2
    if not k2d7 < 1.0:
        raise ConfigError(src, "model.K2", f"K2 d7^2 = {k2d7:.3g} at the nominal d7 = {d.d7:g}: "
                          "must be < 1 (the paper's assumption 3, on which the observer's "
                          "convergence rests)")
    u = float(spray_for_setpoint_kg_s(p, mc.setpoint_c, d))
    x2_star = mc.setpoint_c - (p.K1 * d.d1 - d.d3) / d.d7
    if not (x2_star > d.d5 and 0.0 <= u <= u_max):
        raise ConfigError(src, "model.K1", f"the setpoint {mc.setpoint_c:g} degC cannot be held "
                          f"at the nominal disturbances: it needs a steady spray of {u:.3g} "
                          f"kg/s (x2 = {x2_star:.1f} degC), the valve range is [0, {u_max:g}] "
                          "kg/s; check K1, K3, m_in_kg and the nominal disturbances")


def load_model_config(path: str | Path | None = None) -> ModelConfig:
    """Read and validate config/plant.yaml (or ``path``). Raises :class:`ConfigError`."""
    file = Path(path) if path is not None else config_path("plant.yaml")
    raw = read_yaml_file(file)
    if not isinstance(raw, Mapping):
        raise ConfigError(file, "(file)", "top level must be a mapping")
    v = validate(PLANT_FILE_SPECS, {k: x for k, x in raw.items() if k != "lumped"}, file, "")
    lumped = None
    if "lumped" in raw:
        lumped = build(LumpedParams, validate(LUMPED_FILE_SPECS, {"lumped": raw["lumped"]}, file,
                                              ""), "lumped.")
    nominal = Disturbances(**{k: v[f"nominal_disturbances.{k}"] for k in DISTURBANCE_NAMES})
    return ModelConfig(params=build(ModelParams, v, "model."), nominal=nominal,
                       valve=build(ValveParams, v, "valve."), setpoint_c=v["setpoint_c"],
                       substeps=v["integrator.substeps"], source=str(file), lumped=lumped)
