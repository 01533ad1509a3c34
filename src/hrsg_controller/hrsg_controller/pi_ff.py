"""The tuned PI with the model feedforward (``pi-ff``), and with fault compensation too
(``pi-ff-ftc``): what a plant runs, and what the fault estimate alone adds to it.

Law at sample k (units kg/s of *effective* spray, e = x1f - x1_ref in degC; x1f the controlled
temperature of the ``pi`` section: measurement or SMO estimate, optionally first-order
filtered; gains Kc, Ti of the SIMC-tuned ``pi``, :func:`hrsg_controller.pid.simc_pi`)::

    v_ff = lowpass(play(max(0, spray_for_setpoint(x1_ref, d1..d5, d7; d6 = 0)),
                        feedforward_band_kg_s), feedforward_tau_s)
           (the default SMC's feedforward: the steady effective spray eq. 2 needs at the setpoint)
    eg   = gap(e, gap_c)    (gap action: 0 within +-gap_c, e -+ gap_c outside;
           hrsg_core.shaping.gap)
    v    = v_ff + Kc eg + I
    u    = v / D,   D = 1 (pi-ff) or 1 - phi_hat + eps (pi-ff-ftc)       then valve_output(u)
    I   <- I + Kc dt / Ti eg  unless the valve is at (or rate-limited toward) its upper limit and
           e > 0, or its lower limit and e < 0 (conditional integration), kept within
           [-v_ff, D u_max - v_ff] so that 0 <= v_ff + I <= D u_max

Bumpless start: at the first sample after ``reset()``, I = D u0 - v_ff with u0 the valve's
current command (or ``reset(u0)``), so the first command equals u0 at zero error.

Parameters: the ``pi`` section (gains, filter, x1 source) and the ``pi_ff`` section (eps,
feedforward filter, gap): the same valve-friendly shaping as the default SMC. No gain schedule
on steam flow (why: docs/method-notes.md, "Fair peers", ``hrsg_controller/pi_ff.py``).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hrsg_controller import base
from hrsg_controller.base import steady_feedforward_kg_s
from hrsg_controller.pid import PiConfig, PidGains, identify_process, simc_pi
from hrsg_core.names import CONTROLLER_PI_FF_FTC
from hrsg_core.schema import param
from hrsg_core.shaping import gap, lowpass
from hrsg_core.signals import Measurement, StateEstimate, ValveCommand
from hrsg_plant_sim.model import ModelConfig, ModelParams


@dataclass(frozen=True)
class PiFfConfig:
    """The ``pi_ff`` sub-mapping."""

    eps: float = param("pi-ff-ftc: regularisation epsilon of 1/(1 - phi_hat + eps)", 1e-6, 1.0)
    feedforward_tau_s: float = param("first-order filter on the model feedforward (0: none), s",
                                     0.0, 1e3)
    feedforward_band_kg_s: float = param("play operator (backlash) of this half-width on the "
                                         "model feedforward: drift smaller than it does not "
                                         "move the valve (0: none), kg/s", 0.0, 1.0)
    gap_c: float = param("gap action: the PI acts on the error outside +-gap only, degC",
                         0.0, 10.0)


class PiFeedforward:
    """pi-ff / pi-ff-ftc (module docstring); ``compensate``: divide by 1 - phi_hat + eps."""

    def __init__(self, name: str, gains_of: Callable[[float], PidGains], cfg: PiConfig,
                 ff_cfg: PiFfConfig, compensate: bool, model: ModelParams,
                 output: base.ValveOutput) -> None:
        self.name, self.cfg, self.compensate = name, cfg, compensate
        self.ff_cfg, self.eps = ff_cfg, ff_cfg.eps
        self._gains_of = gains_of
        self.model, self.output = model, output
        self.gains: PidGains | None = None
        self._gains_dt: float | None = None
        self.reset()

    def reset(self, u_init_kg_s: float | None = None) -> None:
        """Bumpless at the next sample from ``u_init_kg_s`` (None: the valve's command)."""
        self._u_init = u_init_kg_s
        self._started = False
        self.integral_kg_s = 0.0
        self.output.reset(u_init_kg_s)
        self._xf: float | None = None
        self._ff = base.FeedforwardShaper(self.ff_cfg.feedforward_band_kg_s,
                                          self.ff_cfg.feedforward_tau_s)
        self._phi_used = 0.0

    def _denominator(self, fault: base.FaultInput) -> float:
        if not self.compensate:
            return 1.0
        phi = base.phi_of(fault)
        if math.isfinite(phi):
            self._phi_used = min(1.0, max(0.0, phi))
        return 1.0 - self._phi_used + self.eps

    def step(self, meas: Measurement, est: StateEstimate, phi_hat: base.FaultInput,
             x1_ref_c: float) -> ValveCommand:
        """One sample of the law; ``phi_hat`` is used by pi-ff-ftc only."""
        denom = self._denominator(phi_hat)
        phi_used = self._phi_used if self.compensate else 0.0
        v_ff = self._ff.step(steady_feedforward_kg_s(self.model, x1_ref_c, meas.d), meas.dt_s)
        if not self._started:
            u0 = base.initial_command(meas, self._u_init, self.output.u_max_kg_s)
            self.integral_kg_s = u0 * denom - v_ff
            self._started = True
        x = base.x1_for_control(meas, est, self.cfg.x1_source)
        dt = meas.dt_s
        if not (math.isfinite(x) and math.isfinite(x1_ref_c) and math.isfinite(dt) and dt > 0):
            lim = self.output.limit(self.output.last_u_kg_s, meas)   # hold the last command
            return base.make_command(meas, lim, math.nan, phi_used, "hold")
        if self._gains_dt != dt:
            self.gains, self._gains_dt = self._gains_of(dt), dt
        g = self.gains
        assert g is not None
        xf = self._xf = lowpass(self._xf, x, dt, self.cfg.filter_tau_s)
        e = gap(xf - x1_ref_c, self.ff_cfg.gap_c)
        v = v_ff + g.kc_kg_s_per_c * e + self.integral_kg_s
        u = v / denom
        lim = self.output.limit(u, meas)
        di = g.kc_kg_s_per_c * dt / g.ti_s * e
        if not ((lim.at_max and di > 0.0) or (lim.at_min and di < 0.0)):
            hi = denom * self.output.u_max_kg_s - v_ff
            self.integral_kg_s = min(hi, max(-v_ff, self.integral_kg_s + di))
        return base.make_command(meas, lim, u, phi_used, self.name)

    def state_dict(self) -> dict[str, Any]:
        return {"integral_kg_s": self.integral_kg_s, "xf": self._xf, "phi_used": self._phi_used,
                "last_u_kg_s": self.output.last_u_kg_s,
                "started": self._started} | self._ff.state_dict()

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.integral_kg_s = float(d["integral_kg_s"])
        self._xf = d["xf"]
        self._phi_used = float(d["phi_used"])
        self.output.last_u_kg_s = float(d["last_u_kg_s"])
        self._started = bool(d["started"])
        self._ff.load_state_dict(d)


def make_pi_ff(name: str, pi_cfg: PiConfig, ff_cfg: PiFfConfig, model_cfg: ModelConfig,
               apply_rate_limit: bool, model: ModelParams | None = None) -> PiFeedforward:
    """``pi-ff`` or ``pi-ff-ftc`` (by ``name``) with the SIMC gains of ``pi_cfg``."""
    process = identify_process(model_cfg, pi_cfg.identification_step_kg_s).process
    return PiFeedforward(name, lambda dt: simc_pi(process, pi_cfg.tau_c_s, dt), pi_cfg,
                         ff_cfg, name == CONTROLLER_PI_FF_FTC,
                         model if model is not None else model_cfg.params,
                         base.ValveOutput(model_cfg.valve, apply_rate_limit))
