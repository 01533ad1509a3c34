"""What every spray controller shares: the uniform interface and the valve output stage.

Interface (docs/CONTRACTS.md step 4)::

    step(meas: Measurement, est: StateEstimate, phi_hat: float | FaultEstimate,
         x1_ref_c: float) -> ValveCommand
    reset(u_init_kg_s: float | None = None) -> None

``phi_hat`` may be the number or the PINN's FaultEstimate (its ``phi_hat`` is used); the
baselines ignore it. Bumpless start: after ``reset()`` an integrator is initialised at the first
sample from ``meas.u_cmd_kg_s`` (the command the valve already holds); ``reset(u)`` sets ``u``.

Sign convention for every controller: error ``e = x1 - x1_ref`` (degC); too hot (e > 0) opens
the spray. Output: spray command in kg/s; valve range ``0 .. u_max`` (config/plant.yaml).

Output stage (:class:`ValveOutput`): clamp to [0, u_max], then, when ``apply_rate_limit`` is
set, limit the change from the command the valve received last (``meas.u_cmd_kg_s``; our own
last command if that is not finite) to ``rate_limit_kg_s2 * dt`` — the valve's own stroke limit,
so the controller's anti-windup sees what the valve will really do. ``saturated`` is true if
either limit acted.

Valve-friendly shaping shared by the default SMC and ``pi-ff``: :class:`FeedforwardShaper`
(rationale: docs/method-notes.md, "Valve duty", ``hrsg_controller/base.py``).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from hrsg_core.shaping import lowpass, play
from hrsg_core.signals import (
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    ValveCommand,
)
from hrsg_plant_sim.model import ModelParams, ValveParams, spray_for_setpoint_kg_s

#: What ``step`` accepts as its fault argument: the phi_hat number or the PINN's FaultEstimate.
FaultInput = float | FaultEstimate


def phi_of(fault: FaultInput) -> float:
    """phi_hat from a FaultEstimate or a plain number (NaN if neither is usable)."""
    value = fault.phi_hat if isinstance(fault, FaultEstimate) else fault
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class Controller(Protocol):
    """The uniform controller interface the harness and the node call."""

    name: str

    def step(self, meas: Measurement, est: StateEstimate, phi_hat: FaultInput,
             x1_ref_c: float) -> ValveCommand: ...

    def reset(self, u_init_kg_s: float | None = None) -> None: ...


@dataclass
class Limited:
    """Result of the output stage."""

    u_kg_s: float
    at_max: bool        # demand >= u_max or rate-limited upward: opening further is impossible
    at_min: bool        # demand <= 0 or rate-limited downward: closing further is impossible
    saturated: bool     # a limit changed the demand (clamped outside [0, u_max] or rate-limited)


class ValveOutput:
    """Clamp to the valve range and (optionally) to the valve's stroke rate."""

    def __init__(self, valve: ValveParams, apply_rate_limit: bool) -> None:
        self.u_max_kg_s = valve.u_max_kg_s
        self.rate_kg_s2 = valve.rate_limit_kg_s2
        self.apply_rate_limit = apply_rate_limit
        self.last_u_kg_s = 0.0

    def reset(self, u_init_kg_s: float | None = None) -> None:
        self.last_u_kg_s = (0.0 if u_init_kg_s is None
                            else min(self.u_max_kg_s, max(0.0, u_init_kg_s)))

    def limit(self, v_kg_s: float, meas: Measurement) -> Limited:
        u = v_kg_s if math.isfinite(v_kg_s) else self.last_u_kg_s
        at_max = u >= self.u_max_kg_s          # demand at/above the range: no further opening
        at_min = u <= 0.0                      # demand at/below closed: no further closing
        saturated = u > self.u_max_kg_s or u < 0.0
        u = min(self.u_max_kg_s, max(0.0, u))
        if self.apply_rate_limit and math.isfinite(meas.dt_s) and meas.dt_s > 0.0:
            prev = meas.u_cmd_kg_s if math.isfinite(meas.u_cmd_kg_s) else self.last_u_kg_s
            step = self.rate_kg_s2 * meas.dt_s
            if u > prev + step:
                u, at_max, saturated = prev + step, True, True
            elif u < prev - step:
                u, at_min, saturated = prev - step, True, True
        self.last_u_kg_s = u
        return Limited(u, at_max, at_min, saturated)


class FeedforwardShaper:
    """The model feedforward as the law uses it: ``lowpass(play(v_ff, band_kg_s), tau_s)``
    (:func:`~hrsg_core.shaping.play`, :func:`~hrsg_core.shaping.lowpass`), with its state."""

    def __init__(self, band_kg_s: float, tau_s: float) -> None:
        self.band_kg_s, self.tau_s = float(band_kg_s), float(tau_s)
        self.raw: float | None = None
        self.out: float | None = None

    def step(self, v_ff_kg_s: float, dt_s: float) -> float:
        """The shaped feedforward of this sample, kg/s."""
        self.raw = play(v_ff_kg_s, self.raw, self.band_kg_s)
        self.out = lowpass(self.out, self.raw, dt_s, self.tau_s)
        return self.out

    def state_dict(self) -> dict[str, float | None]:
        return {"ff": self.out, "ff_raw": self.raw}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.out, self.raw = d.get("ff"), d.get("ff_raw")


def initial_command(meas: Measurement, u_init_kg_s: float | None, u_max_kg_s: float) -> float:
    """Bumpless starting command: ``u_init_kg_s`` if given, else the valve's current command."""
    u = u_init_kg_s if u_init_kg_s is not None else meas.u_cmd_kg_s
    return min(u_max_kg_s, max(0.0, u)) if math.isfinite(u) else 0.0


def x1_for_control(meas: Measurement, est: StateEstimate | None, source: str) -> float:
    """The outlet temperature a controller acts on: the SMO's x1_hat (``estimate``, falls back
    to the measurement if the estimate is invalid) or the raw measurement (``measurement``)."""
    if source == "estimate" and est is not None and est.valid and math.isfinite(est.x1_hat_c):
        return est.x1_hat_c
    return meas.x1_c


def make_command(meas: Measurement, lim: Limited, v_unclamped_kg_s: float, phi_used: float,
                 mode: str) -> ValveCommand:
    return ValveCommand(sample_index=meas.sample_index, u_kg_s=lim.u_kg_s,
                        v_unclamped_kg_s=v_unclamped_kg_s, phi_hat_used=phi_used, mode=mode,
                        saturated=lim.saturated)


def steady_feedforward_kg_s(model: ModelParams, x1_ref_c: float, d: Disturbances) -> float:
    """Effective spray (kg/s, >= 0) eq. 2 needs in steady state at ``x1_ref_c`` under ``d``
    with d6 = 0 (the inlet temperature's rate: a differentiated, noisy signal); 0 where that is
    undefined or not finite."""
    try:
        v = spray_for_setpoint_kg_s(model, x1_ref_c,
                                    Disturbances(d.d1, d.d2, d.d3, d.d4, d.d5, 0.0, d.d7))
    except ZeroDivisionError:
        return 0.0
    return max(0.0, float(v)) if math.isfinite(v) else 0.0
