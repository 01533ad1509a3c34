"""A tiny, self-contained RK4 loop over model.py's eq. 2 for the algorithm unit tests.

Independent of hrsg_plant_sim.plant on purpose: the observer / PINN / controller tests must not
fail because the simulator changed, and they need to script the spray directly (open loop).
Per sample k: ``measure()`` returns the Measurement of t_k (x1 + Gaussian noise, the command
held over [t_{k-1}, t_k)) and the true state; ``apply(u)`` holds ``u`` over [t_k, t_{k+1}) with
effective spray ``(1 - phi(t_k)) u``.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hrsg_core.signals import Disturbances, Measurement
from hrsg_plant_sim.model import (
    ModelConfig,
    ModelParams,
    load_model_config,
    spray_for_setpoint_kg_s,
    steady_x1_c,
    steady_x2_c,
    x1_rate_c_s,
    x2_rate_c_s,
)


@dataclass
class TrueState:
    x1_c: float
    x2_c: float
    phi: float


class MiniPlant:
    def __init__(self, model_cfg: ModelConfig | None = None, *,
                 phi_fn: Callable[[float], float] = lambda t: 0.0,
                 d_fn: Callable[[float], Disturbances] | None = None,
                 noise_c: float = 0.0, seed: int = 0, K1_factor: float = 1.0,
                 u0_kg_s: float | None = None, dt_s: float = 1.0, substeps: int = 10) -> None:
        self.mc = model_cfg if model_cfg is not None else load_model_config()
        self.p: ModelParams = self.mc.params.scaled(K1=K1_factor)
        self.phi_fn, self.noise_c, self.dt_s, self.n = phi_fn, noise_c, dt_s, substeps
        self.d_fn = d_fn if d_fn is not None else (lambda t: self.mc.nominal)
        self.rng = np.random.default_rng(seed)
        self.k = 0
        d = self.d_fn(0.0)
        u0 = spray_for_setpoint_kg_s(self.p, self.mc.setpoint_c, d) if u0_kg_s is None else u0_kg_s
        ueff0 = (1.0 - phi_fn(0.0)) * u0
        self.x2 = steady_x2_c(self.p, ueff0, d)
        self.x1 = steady_x1_c(self.p, self.x2, d)
        self.u_prev = u0

    @property
    def t_s(self) -> float:
        return self.k * self.dt_s

    def measure(self) -> tuple[Measurement, TrueState]:
        t = self.t_s
        y = self.x1 + self.noise_c * float(self.rng.standard_normal())
        m = Measurement(sample_index=self.k, t_s=t, dt_s=self.dt_s, x1_c=y, d=self.d_fn(t),
                        u_cmd_kg_s=self.u_prev)
        return m, TrueState(self.x1, self.x2, self.phi_fn(t))

    def apply(self, u_kg_s: float) -> None:
        u = min(max(u_kg_s, 0.0), self.mc.valve.u_max_kg_s)
        t0 = self.t_s
        ueff = (1.0 - self.phi_fn(t0)) * u
        h = self.dt_s / self.n

        def f(t: float, a: float, b: float) -> tuple[float, float]:
            d = self.d_fn(t)
            return x1_rate_c_s(self.p, a, b, d), x2_rate_c_s(self.p, b, ueff, d)

        x1, x2 = self.x1, self.x2
        for j in range(self.n):
            t = t0 + j * h
            k1 = f(t, x1, x2)
            k2 = f(t + h / 2, x1 + h / 2 * k1[0], x2 + h / 2 * k1[1])
            k3 = f(t + h / 2, x1 + h / 2 * k2[0], x2 + h / 2 * k2[1])
            k4 = f(t + h, x1 + h * k3[0], x2 + h * k3[1])
            x1 += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            x2 += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.x1, self.x2 = x1, x2
        self.u_prev = u
        self.k += 1


def excitation(t_s: float, base_kg_s: float = 4.0, amp_kg_s: float = 1.0) -> float:
    """A persistently exciting spray command (two sines), kg/s."""
    return base_kg_s + amp_kg_s * (0.6 * math.sin(t_s / 37.0) + 0.4 * math.sin(t_s / 11.0))
