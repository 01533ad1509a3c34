"""Plain-Python twins of the hrsg_msgs messages, passed between the ROS-free cores.

The harness passes these directly; the nodes convert them to and from hrsg_msgs (field for
field, same names and units). Data flow per sample k::

    Measurement(k) -> SMO -> StateEstimate(k) -> PINN -> FaultEstimate(k) -> controller
                   -> ValveCommand(k) -> plant integrates [t_k, t_k+1) with u_k

Truth travels on its own and only reaches the metrics.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

DISTURBANCE_NAMES: tuple[str, ...] = ("d1", "d2", "d3", "d4", "d5", "d6", "d7")


@dataclass(frozen=True)
class Disturbances:
    """The paper's measured disturbances d1..d7 (table 1), in the units of config/plant.yaml.

    d1 fuel flow kg/s; d2 desuperheater inlet steam flow kg/s; d3 metal heat-storage term
    K*kg/s (the paper's metal-temperature derivative, steam-equivalent); d4 desuperheater inlet
    steam temperature degC; d5 spray water temperature degC; d6 dd4/dt degC/s; d7
    desuperheater outlet steam flow kg/s.
    """

    d1: float
    d2: float
    d3: float
    d4: float
    d5: float
    d6: float
    d7: float

    def as_tuple(self) -> tuple[float, ...]:
        return (self.d1, self.d2, self.d3, self.d4, self.d5, self.d6, self.d7)

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> Disturbances:
        return cls(**{name: float(values[name]) for name in DISTURBANCE_NAMES})


SOURCE_SIMULATOR = 0
SOURCE_DCS_LOG = 1
SOURCE_BAG = 2
SOURCE_LIVE = 3


@dataclass(frozen=True)
class Measurement:
    """What a DCS gives at sample k (hrsg_msgs/PlantMeasurement)."""

    sample_index: int
    t_s: float
    dt_s: float
    x1_c: float                    # measured outlet temperature (with sensor noise), degC
    d: Disturbances
    u_cmd_kg_s: float              # command the valve received over [t_{k-1}, t_k), kg/s
    valve_pos_kg_s: float = math.nan   # measured valve position, spray-flow equivalent, kg/s
    valve_pos_valid: bool = False
    source: int = SOURCE_SIMULATOR
    #: outlet setpoint in force, degC, as the source gives it (NaN: the source has none)
    setpoint_c: float = math.nan
    #: attemperator (desuperheater) outlet temperature, measured, degC (NaN: no transmitter,
    #: or its reading is not valid)
    x2_c: float = math.nan


def setpoint_in_force(meas: Measurement, scheduled_c: float) -> float:
    """The setpoint a controller follows at ``meas`` (degC): the measured one
    (``meas.setpoint_c``) when finite, else ``scheduled_c`` (the scenario's or a constant)."""
    return meas.setpoint_c if math.isfinite(meas.setpoint_c) else scheduled_c


@dataclass(frozen=True)
class Truth:
    """Simulator ground truth at sample k, evaluation only (hrsg_msgs/PlantTruth)."""

    sample_index: int
    t_s: float
    x1_c: float
    x2_c: float
    phi: float
    leak_frac: float
    u_eff_kg_s: float              # spray that entered the steam over [t_{k-1}, t_k), kg/s
    x1_ref_c: float


@dataclass(frozen=True)
class StateEstimate:
    """SMO output (hrsg_msgs/StateEstimate)."""

    sample_index: int
    x1_hat_c: float
    x2_hat_c: float
    e1_c: float
    phi_hat_used: float
    valid: bool = True


# FaultEstimate.status values
STATUS_OK = 0
STATUS_HOLD = 1
STATUS_RESTORED = 2
STATUS_INVALID_INPUT = 3


@dataclass(frozen=True)
class FaultEstimate:
    """PINN output (hrsg_msgs/FaultEstimate)."""

    sample_index: int
    phi_hat: float
    confidence: float
    learning_active: bool
    loss: float
    excitation_kg_s: float
    status: int = STATUS_OK


@dataclass(frozen=True)
class ValveCommand:
    """Controller output (hrsg_msgs/ValveCommand).

    ``u_kg_s``: the command (clamped to the valve range, rate-limited), kg/s;
    ``v_unclamped_kg_s``: the law's output before that, kg/s; ``mode``: which law or safe
    action produced it; ``shadow``: a recommendation only (replay), never sent to a valve.
    """

    sample_index: int
    u_kg_s: float
    v_unclamped_kg_s: float
    phi_hat_used: float
    mode: str
    saturated: bool
    shadow: bool = False


@dataclass(frozen=True)
class ValveHealth:
    """Valve diagnosis of one sample (hrsg_msgs/ValveHealth, same names and units; the
    message carries ``t_s`` in its stamp). ``level``: 0 OK, 1 WARN, 2 ERROR (REP-107)."""

    sample_index: int
    t_s: float
    fault_class: str
    class_confidence: float
    level: int
    judged: bool
    phi_hat: float
    phi_std: float
    phi_confidence: float
    leak_hat_kg_s: float
    leak_std_kg_s: float
    leak_confidence: float
    observer_leak_kg_s: float
    x1_residual_c: float
    degradation_rate_per_h: float
    degradation_rate_std_per_h: float
    time_to_threshold_h: float
    time_to_threshold_low_h: float
    time_to_threshold_high_h: float
    message: str
    #: Valve stiction (hrsg_diagnosis.stiction), % of the valve range; NaN / 0: none found
    #: (the defaults are what a recording made before these fields reads as).
    stiction_s_pct: float = math.nan
    stiction_s_std_pct: float = math.nan
    stiction_j_pct: float = math.nan
    stiction_confidence: float = 0.0
