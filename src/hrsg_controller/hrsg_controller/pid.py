"""The baselines: the plant's PID of paper section 5 (``pid``) and a tuned PI (``pi``).

Both are the same discrete positional PI(D) law with conditional-integration anti-windup
(:class:`PidController`); they differ only in where the gains come from.

Sign and units (the paper gives neither). Error ``e = x1 - x1_ref`` in degC, so a too-hot
outlet opens the spray; the controller output is a spray command in kg/s, clamped to the valve
range ``0 .. u_max`` (config/plant.yaml) and, by default, to the valve's stroke rate
(:mod:`hrsg_controller.base`). Sample time: the measurement's ``dt_s``.

Discrete law at sample k (``xf`` = the controlled temperature, optionally first-order filtered
with time constant ``filter_tau_s``)::

    e_k  = xf_k - x1_ref_k
    v_k  = Kc e_k + I_k + Kc Td (xf_k - xf_{k-1}) / dt           (kg/s)
    u_k  = valve_output(v_k)                                       (clamp + rate limit)
    I_{k+1} = I_k + Kc dt / Ti e_k    unless the output is saturated in the direction of e_k;
                                      I is kept within [0, u_max].

``pid``: the paper's Kp = 1.5, Ki = 96, Kd = 0 read as a DCS PI block (Kc = 1.5/100 u_max kg/s
per degC, Ti = 96 s; :func:`pid_interpretation`). ``pi``: SIMC-tuned (Skogestad 2003) from a
step-response identification of the nominal model (:func:`identify_process`). The readings,
the numbers behind them and the tuning rules: docs/method-notes.md, "PID interpretation",
``hrsg_controller/pid.py``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrsg_controller.base import (
    FaultInput,
    ValveOutput,
    initial_command,
    make_command,
    x1_for_control,
)
from hrsg_core.names import CONTROLLER_PI, CONTROLLER_PID
from hrsg_core.schema import param
from hrsg_core.shaping import lowpass
from hrsg_core.signals import Disturbances, Measurement, StateEstimate, ValveCommand
from hrsg_plant_sim.model import (
    ModelConfig,
    ModelParams,
    spray_for_setpoint_kg_s,
    steady_x1_c,
    steady_x2_c,
    x1_rate_c_s,
    x2_rate_c_s,
)

_X1_SOURCES = ("measurement", "estimate")
_X1_SOURCE_DOC = "controlled temperature: measurement (raw x1) or estimate (SMO x1_hat)"
_FILTER_DOC = "first-order filter on the controlled temperature (0: none), s"


@dataclass(frozen=True)
class PidConfig:
    """The paper's PID (``pid`` section)."""

    kp_pct_per_c: float = param("paper PID proportional gain Kp, % of valve range per degC",
                                0.0, 1e4)
    ti_s: float = param("paper PID integral (reset) time Ti (the paper's 96), s", 1e-3, 1e6)
    td_s: float = param("paper PID derivative time Td (Kd = 0: 0), s", 0.0, 1e4)
    filter_tau_s: float = param(_FILTER_DOC, 0.0, 1e3)
    x1_source: str = param(_X1_SOURCE_DOC, choices=_X1_SOURCES)


@dataclass(frozen=True)
class PiConfig:
    """The SIMC-tuned PI (``pi`` section)."""

    tau_c_s: float = param("SIMC closed-loop time constant tau_c of the tuned PI, s", 0.0, 1e4)
    identification_step_kg_s: float = param("spray step of the step-response identification, "
                                            "kg/s", 1e-4, 100.0)
    filter_tau_s: float = param(_FILTER_DOC, 0.0, 1e3)
    x1_source: str = param(_X1_SOURCE_DOC, choices=_X1_SOURCES)


@dataclass(frozen=True)
class PidGains:
    """Gains of the discrete law in kg/s units."""

    kc_kg_s_per_c: float
    ti_s: float
    td_s: float


# -- process identification and tuning ----------------------------------------------------------
@dataclass(frozen=True)
class ProcessModel:
    """Step-response model of x1 against the spray at the nominal point.

    gain_c_per_kg_s: steady-state dx1/du (negative: spray cools). T1_s >= T2_s: time constants
    (from the numerical Jacobian of model.py's eq. 2). u0_kg_s: the spray at the nominal point.
    step_gain_c_per_kg_s: the gain read off the simulated nonlinear step response (check).
    """

    gain_c_per_kg_s: float
    T1_s: float
    T2_s: float
    u0_kg_s: float
    step_gain_c_per_kg_s: float


def _jacobian(p: ModelParams, x1: float, x2: float, u: float,
              d: Disturbances) -> tuple[np.ndarray, np.ndarray]:
    """Numerical (central-difference) Jacobian of eq. 2 wrt (x1, x2) and wrt u_eff."""
    def f(a: float, b: float, c: float) -> np.ndarray:
        return np.array([x1_rate_c_s(p, a, b, d), x2_rate_c_s(p, b, c, d)])
    h = 1e-4
    A = np.column_stack([(f(x1 + h, x2, u) - f(x1 - h, x2, u)) / (2 * h),
                         (f(x1, x2 + h, u) - f(x1, x2 - h, u)) / (2 * h)])
    B = (f(x1, x2, u + h) - f(x1, x2, u - h)) / (2 * h)
    return A, B


@dataclass(frozen=True)
class Identified:
    process: ProcessModel
    A: np.ndarray
    B: np.ndarray


def identify_process(model_cfg: ModelConfig, step_kg_s: float) -> Identified:
    """Step-response identification of the nominal model (model.py, config/plant.yaml).

    Time constants and the linear gain from the numerical Jacobian at the nominal steady state;
    the step gain from an RK4 simulation of the nonlinear eq. 2 after a spray step of
    ``step_kg_s`` held for 20 T1 (the two gains agree to the step's nonlinearity).
    """
    p, d = model_cfg.params, model_cfg.nominal
    u0 = max(0.0, spray_for_setpoint_kg_s(p, model_cfg.setpoint_c, d))
    x2 = steady_x2_c(p, u0, d)
    x1 = steady_x1_c(p, x2, d)
    A, B = _jacobian(p, x1, x2, u0, d)
    eig = np.linalg.eigvals(A)
    if np.any(np.abs(eig.imag) > 1e-12) or np.any(eig.real >= 0):
        raise ValueError(f"nominal model is not a stable, overdamped second-order process: {eig}")
    taus = sorted((-1.0 / eig.real).tolist(), reverse=True)
    gain_lin = float(-(np.array([1.0, 0.0]) @ np.linalg.solve(A, B)))
    # nonlinear step response
    u1 = u0 + step_kg_s
    h = taus[1] / 20.0
    n = int(math.ceil(20.0 * taus[0] / h))
    a, b = x1, x2
    for _ in range(n):
        def f(xa: float, xb: float) -> tuple[float, float]:
            return x1_rate_c_s(p, xa, xb, d), x2_rate_c_s(p, xb, u1, d)
        k1 = f(a, b)
        k2 = f(a + h / 2 * k1[0], b + h / 2 * k1[1])
        k3 = f(a + h / 2 * k2[0], b + h / 2 * k2[1])
        k4 = f(a + h * k3[0], b + h * k3[1])
        a += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        b += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    step_gain = (a - x1) / step_kg_s
    return Identified(ProcessModel(gain_lin, taus[0], taus[1], u0, step_gain), A, B)


def simc_pi(process: ProcessModel, tau_c_s: float, dt_s: float) -> PidGains:
    """SIMC PI for k/((T1 s+1)(T2 s+1)) with the half rule and the ZOH's half-sample delay."""
    T1 = process.T1_s + process.T2_s / 2.0
    theta = process.T2_s / 2.0 + dt_s / 2.0
    kc = T1 / (abs(process.gain_c_per_kg_s) * (tau_c_s + theta))
    ti = min(T1, 4.0 * (tau_c_s + theta))
    return PidGains(kc, ti, 0.0)


def paper_pid_gains(cfg: PidConfig, u_max_kg_s: float) -> PidGains:
    """Reading A of the paper's gains: Kp in % of range per degC, Ti in s."""
    return PidGains(cfg.kp_pct_per_c / 100.0 * u_max_kg_s, cfg.ti_s, cfg.td_s)


@dataclass(frozen=True)
class PidInterpretation:
    """Numbers behind the reading of the paper's Kp = 1.5, Ki = 96, Kd = 0.

    Reading A (ours): Kp = 1.5 %/degC, Ti = 96 s. Reading B (literal): Ki = 96 %/(degC s), i.e.
    Ti = Kp / Ki. Closed-loop poles are those of the linearised nominal plant with the
    continuous PI; ``*_max_real_1_s`` > 0 means unstable.
    """

    process_gain_c_per_kg_s: float
    process_gain_c_per_pct: float
    T1_s: float
    T2_s: float
    kc_kg_s_per_c: float
    loop_gain: float                     # |k| Kc, dimensionless
    ti_a_s: float
    ti_b_s: float
    poles_a_1_s: tuple[complex, ...]
    poles_b_1_s: tuple[complex, ...]
    a_max_real_1_s: float
    b_max_real_1_s: float
    equivalent_simc_tau_c_s: float       # tau_c for which SIMC would give reading A's Kc


def _pi_closed_loop_poles(A: np.ndarray, B: np.ndarray, kc: float, ti: float) -> np.ndarray:
    # states (dx1, dx2, xi), xi' = e = dx1, du = kc (e + xi / ti), dx' = A dx + B du
    M = np.zeros((3, 3))
    M[:2, :2] = A + np.outer(B, [kc, 0.0])
    M[:2, 2] = B * kc / ti
    M[2, 0] = 1.0
    return np.linalg.eigvals(M)


def pid_interpretation(model_cfg: ModelConfig, cfg: PidConfig, step_kg_s: float,
                       dt_s: float) -> PidInterpretation:
    """Reading A (the printed 96 is Ti in s) against reading B (the printed 96 is Ki in
    %/(degC s), Ti = Kp/Ki), both with Kp = cfg.kp_pct_per_c % per degC, on our nominal model."""
    ident = identify_process(model_cfg, step_kg_s)
    pm = ident.process
    u_max = model_cfg.valve.u_max_kg_s
    kc = cfg.kp_pct_per_c / 100.0 * u_max
    ti_b = cfg.kp_pct_per_c / cfg.ti_s
    pa = _pi_closed_loop_poles(ident.A, ident.B, kc, cfg.ti_s)
    pb = _pi_closed_loop_poles(ident.A, ident.B, kc, ti_b)
    T1h = pm.T1_s + pm.T2_s / 2.0
    theta = pm.T2_s / 2.0 + dt_s / 2.0
    tau_eq = T1h / (abs(pm.gain_c_per_kg_s) * kc) - theta
    return PidInterpretation(
        process_gain_c_per_kg_s=pm.gain_c_per_kg_s,
        process_gain_c_per_pct=pm.gain_c_per_kg_s * u_max / 100.0,
        T1_s=pm.T1_s, T2_s=pm.T2_s, kc_kg_s_per_c=kc,
        loop_gain=abs(pm.gain_c_per_kg_s) * kc, ti_a_s=cfg.ti_s, ti_b_s=ti_b,
        poles_a_1_s=tuple(complex(z) for z in pa), poles_b_1_s=tuple(complex(z) for z in pb),
        a_max_real_1_s=float(np.max(pa.real)), b_max_real_1_s=float(np.max(pb.real)),
        equivalent_simc_tau_c_s=float(tau_eq))


# -- the controller -----------------------------------------------------------------------------
class PidController:
    """Positional PI(D) with conditional-integration anti-windup (module docstring)."""

    def __init__(self, name: str, gains: PidGains | Callable[[float], PidGains],
                 filter_tau_s: float, x1_source: str, output: ValveOutput) -> None:
        """``gains``: fixed gains, or a function of the sample time (evaluated at the first
        sample and whenever dt changes; the SIMC tuning depends on dt)."""
        self.name = name
        self._gains_of = gains if callable(gains) else (lambda dt, g=gains: g)
        self._gains_dt: float | None = None
        self.gains: PidGains | None = None if callable(gains) else gains
        self.filter_tau_s = filter_tau_s
        self.x1_source = x1_source
        self.output = output
        self.reset()

    def reset(self, u_init_kg_s: float | None = None) -> None:
        """Integrator set at the first sample so that the output equals ``u_init_kg_s`` (or,
        if None, the valve's current command ``meas.u_cmd_kg_s``) at zero error: bumpless."""
        self._u_init = u_init_kg_s
        self._started = False
        self.integral_kg_s = 0.0
        self.output.reset(u_init_kg_s)
        self._xf: float | None = None
        self._xf_prev: float | None = None

    def step(self, meas: Measurement, est: StateEstimate, phi_hat: FaultInput,
             x1_ref_c: float) -> ValveCommand:
        """One sample of the law; ``phi_hat`` is ignored (the baselines are fault-unaware)."""
        if not self._started:
            self.integral_kg_s = initial_command(meas, self._u_init, self.output.u_max_kg_s)
            self._started = True
        x = x1_for_control(meas, est, self.x1_source)
        dt = meas.dt_s
        if not (math.isfinite(x) and math.isfinite(x1_ref_c) and math.isfinite(dt) and dt > 0):
            lim = self.output.limit(self.output.last_u_kg_s, meas)   # hold the last command
            return make_command(meas, lim, math.nan, 0.0, "hold")
        if self._gains_dt != dt:
            self.gains, self._gains_dt = self._gains_of(dt), dt
        g = self.gains
        assert g is not None      # set just above
        xf = lowpass(self._xf, x, dt, self.filter_tau_s)
        self._xf_prev, self._xf = self._xf, xf
        e = xf - x1_ref_c
        deriv = 0.0
        if g.td_s > 0.0 and self._xf_prev is not None:
            deriv = g.kc_kg_s_per_c * g.td_s * (xf - self._xf_prev) / dt
        v = g.kc_kg_s_per_c * e + self.integral_kg_s + deriv
        lim = self.output.limit(v, meas)
        di = g.kc_kg_s_per_c * dt / g.ti_s * e
        if not ((lim.at_max and di > 0.0) or (lim.at_min and di < 0.0)):
            self.integral_kg_s = min(self.output.u_max_kg_s, max(0.0, self.integral_kg_s + di))
        return make_command(meas, lim, v, 0.0, self.name)

    def state_dict(self) -> dict[str, Any]:
        return {"integral_kg_s": self.integral_kg_s, "xf": self._xf, "xf_prev": self._xf_prev,
                "last_u_kg_s": self.output.last_u_kg_s, "started": self._started}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.integral_kg_s = float(d["integral_kg_s"])
        self._xf, self._xf_prev = d["xf"], d["xf_prev"]
        self.output.last_u_kg_s = float(d["last_u_kg_s"])
        self._started = bool(d["started"])


def make_pid(cfg: PidConfig, model_cfg: ModelConfig, apply_rate_limit: bool) -> PidController:
    """The paper's PID (reading A)."""
    return PidController(CONTROLLER_PID, paper_pid_gains(cfg, model_cfg.valve.u_max_kg_s),
                         cfg.filter_tau_s,
                         cfg.x1_source, ValveOutput(model_cfg.valve, apply_rate_limit))


def make_pi(cfg: PiConfig, model_cfg: ModelConfig, apply_rate_limit: bool) -> PidController:
    """The SIMC-tuned PI (gains from the identified nominal model and the sample time)."""
    process = identify_process(model_cfg, cfg.identification_step_kg_s).process
    return PidController(CONTROLLER_PI, lambda dt: simc_pi(process, cfg.tau_c_s, dt),
                         cfg.filter_tau_s,
                         cfg.x1_source, ValveOutput(model_cfg.valve, apply_rate_limit))
