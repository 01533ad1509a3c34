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

from hrsg_core.config import ConfigError, finite_float, read_yaml_file
from hrsg_core.paths import config_path
from hrsg_core.signals import DISTURBANCE_NAMES, Disturbances


@dataclass(frozen=True)
class ModelParams:
    """Lumped coefficients of eq. 2 (see config/plant.yaml for provenance).

    K1: H/Cp, K*(kg/s steam)/(kg/s fuel). K2: 1/(rho_s V_s), 1/kg. K3: 1/m_out, 1/kg.
    m_in_kg: the paper's m_in multiplying d6, kg.
    """

    K1: float
    K2: float
    K3: float
    m_in_kg: float

    def scaled(self, K1: float = 1.0, K2: float = 1.0, K3: float = 1.0) -> ModelParams:
        """Model mismatch: a copy with K1, K2, K3 multiplied by the given factors."""
        return replace(self, K1=self.K1 * K1, K2=self.K2 * K2, K3=self.K3 * K3)




@dataclass(frozen=True)
class ValveParams:
    """Spray valve: range 0..u_max_kg_s, rate limit, position-transmitter noise."""

    u_max_kg_s: float
    rate_limit_kg_s2: float
    position_noise_kg_s: float


@dataclass(frozen=True)
class ModelConfig:
    """Everything config/plant.yaml holds."""

    params: ModelParams
    nominal: Disturbances
    valve: ValveParams
    setpoint_c: float
    substeps: int
    source: str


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


def spray_for_setpoint_kg_s(p: ModelParams, x1_ref_c: float, d: Disturbances) -> float:
    """Effective spray that holds x1 at ``x1_ref_c`` in steady state (may be < 0: no spray can).

    From dx1/dt = 0: x2* = x1_ref - (K1 d1 - d3)/d7; from dx2/dt = 0:
    u_eff = (d2 (d4 - x2*) + m_in d6) / (x2* - d5).
    """
    x2_star = x1_ref_c - (p.K1 * d.d1 - d.d3) / d.d7
    return (d.d2 * (d.d4 - x2_star) + p.m_in_kg * d.d6) / (x2_star - d.d5)






def _number(raw: Mapping[str, Any], key: str, file: Path, lo: float, hi: float, section: str) -> float:
    full = f"{section}.{key}"
    if key not in raw:
        raise ConfigError(file, full, "missing")
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, full, f"must be a number in [{lo}, {hi}], got {value!r}")
    x = finite_float(value, file, full, f"a number in [{lo}, {hi}]")
    if not (lo <= x <= hi):
        raise ConfigError(file, full, f"{value} is outside the allowed range [{lo}, {hi}]")
    return x


def _section(raw: Mapping[str, Any], name: str, keys: set[str], file: Path) -> Mapping[str, Any]:
    sec = raw.get(name)
    if not isinstance(sec, Mapping):
        raise ConfigError(file, name, "missing or not a mapping")
    unknown = set(sec) - keys
    if unknown:
        raise ConfigError(file, f"{name}.{sorted(unknown)[0]}", f"unknown key (allowed: {sorted(keys)})")
    return sec


def load_model_config(path: str | Path | None = None) -> ModelConfig:
    """Read and validate config/plant.yaml (or ``path``). Raises :class:`ConfigError`."""
    file = Path(path) if path is not None else config_path("plant.yaml")
    raw = read_yaml_file(file)
    if not isinstance(raw, Mapping):
        raise ConfigError(file, "(file)", "top level must be a mapping")
    allowed = {"model", "nominal_disturbances", "valve", "setpoint_c", "integrator"}
    unknown = set(raw) - allowed
    if unknown:
        raise ConfigError(file, sorted(unknown)[0], f"unknown key (allowed: {sorted(allowed)})")
    m = _section(raw, "model", {"K1", "K2", "K3", "m_in_kg"}, file)
    params = ModelParams(
        K1=_number(m, "K1", file, 1e-6, 1e6, "model"),
        K2=_number(m, "K2", file, 1e-9, 1.0, "model"),
        K3=_number(m, "K3", file, 1e-9, 1.0, "model"),
        m_in_kg=_number(m, "m_in_kg", file, 0.0, 1e6, "model"),
    )
    n = _section(raw, "nominal_disturbances", set(DISTURBANCE_NAMES), file)
    ranges = {"d1": (0, 1e3), "d2": (0.1, 1e3), "d3": (-1e5, 1e5), "d4": (0, 700), "d5": (0, 400),
              "d6": (-10, 10), "d7": (0.1, 1e3)}
    nominal = Disturbances(**{k: _number(n, k, file, *ranges[k], "nominal_disturbances")
                              for k in DISTURBANCE_NAMES})
    v = _section(raw, "valve", {"u_max_kg_s", "rate_limit_kg_s2", "position_noise_kg_s"}, file)
    valve = ValveParams(
        u_max_kg_s=_number(v, "u_max_kg_s", file, 0.01, 1e3, "valve"),
        rate_limit_kg_s2=_number(v, "rate_limit_kg_s2", file, 1e-6, 1e3, "valve"),
        position_noise_kg_s=_number(v, "position_noise_kg_s", file, 0.0, 10.0, "valve"),
    )
    integ = _section(raw, "integrator", {"substeps"}, file)
    substeps = int(_number(integ, "substeps", file, 1, 1000, "integrator"))
    setpoint = _number(raw, "setpoint_c", file, 0.0, 700.0, "(top)")
    return ModelConfig(params=params, nominal=nominal, valve=valve, setpoint_c=setpoint,
                       substeps=substeps, source=str(file))
