"""One-sided, fault-compensating sliding mode control of the outlet temperature (paper eq. 7).

``paper`` formulation — eq. 7 exactly as printed, on the measured outlet temperature::

    s = x1 - x1_ref
    v = k min(1, s / delta)   if s > 0,   else 0
    u = v / (1 - phih + eps)                  then clamp to the valve range [0, u_max]

One-sided: whenever x1 <= x1_ref the command is exactly 0 (before the valve's rate limit, which
only slows the closing).

``default`` formulation — same one-sided, fault-compensating structure as u = u_eq + u_sw on the
SMO's filtered x1_hat: a boundary-layer switching term with a noise-scaled gap, a model
feedforward (the effective spray eq. 2 needs at the setpoint) and an integral correction with
conditional anti-windup; ``u = (v_eq + v_sw) / (1 - phih + eps)``, clamped to [0, u_max] and the
valve rate limit. One-sided (rules R1-R3, tests/unit/test_smc.py): while x1f < x1_ref the
feedback only reduces the spray; from closed and cold the command stays 0.

Variants (factory names): ``smc`` (phih from the PINN), ``smc-oracle`` (the harness passes the
true phi), ``smc-nofault`` (phih forced to 0: the same law without fault compensation).
Output: the valve command u in kg/s. The default law in full, and why this law and these
numbers: docs/method-notes.md, "One-sided SMC", ``hrsg_controller/smc.py``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hrsg_controller.base import (
    FaultInput,
    FeedforwardShaper,
    ValveOutput,
    initial_command,
    make_command,
    phi_of,
    steady_feedforward_kg_s,
    x1_for_control,
)
from hrsg_core.names import CONTROLLER_NOFAULT, FORMULATIONS, SMC_VARIANTS
from hrsg_core.schema import param
from hrsg_core.shaping import gap, lowpass, play
from hrsg_core.signals import Measurement, StateEstimate, ValveCommand
from hrsg_plant_sim.model import ModelParams, x1_rate_c_s

VARIANTS = SMC_VARIANTS


@dataclass(frozen=True)
class SmcPaperConfig:
    """Eq. 7 as printed (``smc.paper``)."""

    k_kg_s: float = param("eq. 7 gain k: largest effective spray demand, kg/s", 0.0, 1e3)
    delta_c: float = param("eq. 7 boundary layer delta, degC", 1e-4, 100.0)
    eps: float = param("eq. 7 regularisation epsilon of 1/(1 - phi_hat + eps)", 1e-6, 1.0)


@dataclass(frozen=True)
class SmcDefaultConfig:
    """The default SMC law (``smc.default``, module docstring)."""

    k_kg_s: float = param("gain k of the one-sided switching term, kg/s", 0.0, 1e3)
    delta_c: float = param("boundary layer delta of the switching term, degC", 1e-4, 100.0)
    eps: float = param("regularisation epsilon of 1/(1 - phi_hat + eps)", 1e-6, 1.0)
    ki_kg_s2_per_c: float = param("equivalent-control (integral) rate ki, kg/s per degC per s",
                                  0.0, 100.0)
    tau_s_s: float = param("sliding-surface lead tau_s in s = e + tau_s dx1/dt, s", 0.0, 1e4)
    model_feedforward: bool = param("add the model's equivalent control: the steady effective "
                                    "spray eq. 2 needs at the setpoint under the measured d1..d7")
    x1_source: str = param("controlled temperature: estimate (SMO x1_hat) or measurement",
                           choices=("estimate", "measurement"))
    x1_filter_tau_s: float = param("first-order filter on the controlled temperature (0: none), "
                                   "s", 0.0, 1e3)
    gap_c: float = param("gap of the switching term: it acts on s - gap for s > gap, degC",
                         0.0, 10.0)
    feedforward_tau_s: float = param("first-order filter on the model feedforward (0: none), s",
                                     0.0, 1e3)
    feedforward_band_kg_s: float = param("play operator (backlash) of this half-width on the "
                                         "model feedforward: drift smaller than it does not "
                                         "move the valve (0: none), kg/s", 0.0, 1.0)
    gap_noise_ratio: float = param("gap sized from the noise: gap = max(gap_c, ratio x RMS of "
                                   "the SMO output error e1 over noise_tau_s)", 0.0, 10.0)
    noise_tau_s: float = param("time constant of the running RMS of e1 (the noise estimate), s",
                               1.0, 1e5)
    phi_band: float = param("play operator (backlash) of this half-width on the phi_hat the law "
                            "divides by: estimate jitter smaller than it does not move the valve "
                            "(0: none)", 0.0, 0.1)
    integral_gap_c: float = param("gap action on the integral correction: z integrates e "
                                  "outside +-gap only, degC", 0.0, 10.0)
    cold_ratio: float = param("gain of the boundary-layer term below the setpoint relative to "
                              "above it: for s < -gap it is k cold_ratio max(-1, (s + gap) / "
                              "delta) <= 0, it only takes spray away (0: one-sided)", 0.0, 1.0)


@dataclass(frozen=True)
class SmcParams:
    """The ``smc`` sub-mapping: both formulations' parameters."""

    paper: SmcPaperConfig
    default: SmcDefaultConfig


def _clip_phi(phi: float, fallback: float) -> float:
    if not math.isfinite(phi):
        return fallback
    return min(1.0, max(0.0, float(phi)))


class OneSidedSmc:
    """Eq. 7 (``formulation='paper'``) or the default law (module docstring)."""

    def __init__(self, variant: str, formulation: str, paper: SmcPaperConfig,
                 default: SmcDefaultConfig, model: ModelParams, output: ValveOutput) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"SMC variant must be one of {VARIANTS}, got {variant!r}")
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        self.name, self.formulation = variant, formulation
        self.paper, self.default = paper, default
        self.model, self.output = model, output
        self.reset()

    def reset(self, u_init_kg_s: float | None = None) -> None:
        """Default formulation: at the first sample z is set so that the command equals
        ``u_init_kg_s`` (None: the valve's current command ``meas.u_cmd_kg_s``) at s = 0 under
        that sample's phi_hat (bumpless start). The paper formulation has no state."""
        self._u_init = u_init_kg_s
        self._started = False
        self.z_kg_s = 0.0
        self.output.reset(u_init_kg_s)
        self._phi_used = 0.0
        self.last_s_c = math.nan
        self.last_v_sw_kg_s = 0.0
        self._x1f: float | None = None
        self._e1_ms: float | None = None
        self._ff = FeedforwardShaper(self.default.feedforward_band_kg_s,
                                     self.default.feedforward_tau_s)

    def _phi(self, phi_hat: float) -> float:
        if self.name == CONTROLLER_NOFAULT:
            return 0.0
        phi = _clip_phi(phi_hat, self._phi_used)
        if self.formulation == "default" and self._started:
            phi = play(phi, self._phi_used, self.default.phi_band)
        self._phi_used = phi
        return self._phi_used

    def step(self, meas: Measurement, est: StateEstimate, phi_hat: FaultInput,
             x1_ref_c: float) -> ValveCommand:
        """One sample of eq. 7 / the default law; ``phi_hat``: number or FaultEstimate
        (ignored by ``smc-nofault``)."""
        phi = self._phi(phi_of(phi_hat))
        if not self._started:
            u0 = initial_command(meas, self._u_init, self.output.u_max_kg_s)
            ff = self._feedforward(x1_ref_c, meas) if self.formulation == "default" else 0.0
            self.z_kg_s = u0 * (1.0 - phi + self.default.eps) - ff
            self._started = True
        if self.formulation == "paper":
            return self._step_paper(meas, phi, x1_ref_c)
        return self._step_default(meas, est, phi, x1_ref_c)

    def _step_paper(self, meas: Measurement, phi: float, x1_ref_c: float) -> ValveCommand:
        c = self.paper
        s = meas.x1_c - x1_ref_c
        if not math.isfinite(s):
            lim = self.output.limit(self.output.last_u_kg_s, meas)
            return make_command(meas, lim, math.nan, phi, "hold")
        v = c.k_kg_s * min(1.0, s / c.delta_c) if s > 0.0 else 0.0
        u = v / (1.0 - phi + c.eps)
        self.last_s_c, self.last_v_sw_kg_s = s, v
        return make_command(meas, self.output.limit(u, meas), u, phi, self.name)

    def _step_default(self, meas: Measurement, est: StateEstimate, phi: float,
                      x1_ref_c: float) -> ValveCommand:
        c = self.default
        x1 = x1_for_control(meas, est, c.x1_source)
        dt = meas.dt_s
        if not (math.isfinite(x1 - x1_ref_c) and math.isfinite(dt) and dt > 0.0):
            lim = self.output.limit(self.output.last_u_kg_s, meas)
            return make_command(meas, lim, math.nan, phi, "hold")
        x1f = self._x1f = lowpass(self._x1f, x1, dt, c.x1_filter_tau_s)
        e = x1f - x1_ref_c
        gap_c = c.gap_c
        if c.gap_noise_ratio > 0.0:
            e1 = est.e1_c if est is not None and est.valid else math.nan
            if math.isfinite(e1):
                self._e1_ms = lowpass(self._e1_ms, e1 * e1, dt, c.noise_tau_s)
            if self._e1_ms is not None:
                gap_c = max(gap_c, c.gap_noise_ratio * math.sqrt(self._e1_ms))
        rate = 0.0
        if c.tau_s_s > 0.0 and est is not None and est.valid:
            r = x1_rate_c_s(self.model, est.x1_hat_c, est.x2_hat_c, meas.d)
            rate = r if math.isfinite(r) else 0.0
        s = e + c.tau_s_s * rate
        if s > gap_c:
            v_sw = c.k_kg_s * min(1.0, (s - gap_c) / c.delta_c)
        elif s < -gap_c and c.cold_ratio > 0.0:
            v_sw = c.k_kg_s * c.cold_ratio * max(-1.0, (s + gap_c) / c.delta_c)
        else:
            v_sw = 0.0
        v_ff = self._ff.step(self._feedforward(x1_ref_c, meas), dt)
        denom = 1.0 - phi + c.eps
        v_eq = max(0.0, v_ff + self.z_kg_s)
        u = (v_eq + v_sw) / denom
        lim = self.output.limit(u, meas)
        dz = c.ki_kg_s2_per_c * dt * gap(e, c.integral_gap_c)
        if not ((lim.at_max and dz > 0.0) or (lim.at_min and dz < 0.0)):
            z_max = denom * self.output.u_max_kg_s - v_ff
            self.z_kg_s = min(z_max, max(-v_ff, self.z_kg_s + dz))
        self.last_s_c, self.last_v_sw_kg_s = s, v_sw
        return make_command(meas, lim, u, phi, self.name)

    def _feedforward(self, x1_ref_c: float, meas: Measurement) -> float:
        """Model equivalent control (effective kg/s, >= 0), or 0 when disabled / not finite.

        Steady state by definition: evaluated with d6 (the inlet temperature's rate) = 0. A
        measured d6 is a differentiated signal; feeding it forward would move the valve with
        its noise (docs/method-notes.md)."""
        if not self.default.model_feedforward:
            return 0.0
        return steady_feedforward_kg_s(self.model, x1_ref_c, meas.d)

    def state_dict(self) -> dict[str, Any]:
        return {"z_kg_s": self.z_kg_s, "phi_used": self._phi_used,
                "last_u_kg_s": self.output.last_u_kg_s, "started": self._started,
                "x1f": self._x1f, "e1_ms": self._e1_ms} | self._ff.state_dict()

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.z_kg_s = float(d["z_kg_s"])
        self._phi_used = float(d["phi_used"])
        self.output.last_u_kg_s = float(d["last_u_kg_s"])
        self._started = bool(d["started"])
        self._x1f = d.get("x1f")
        self._ff.load_state_dict(d)
        self._e1_ms = d.get("e1_ms")
