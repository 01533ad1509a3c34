"""Sliding mode observer of the superheater/desuperheater states (paper eq. 3).

Continuous-time law (paper eq. 3 with the second injection driven by ``e1``)::

    e1        = y - x1h                                   (y = measured x1)
    dx1h/dt   = K2 (K1 d1 + d7 (x2h - x1h) - d3)                     + lam1 sat(e1 / delta1)
    dx2h/dt   = K3 [ d2 (d4 - x2h) + (1 - phih) u (d5 - x2h) + m_in d6 ] + lam2 sat(e1 / delta2)

``sat(z) = max(-1, min(1, z))``. Where the plant measures x2 (``Measurement.x2_c`` finite and
passing ``|y2 - x2h| <= x2_check_c``) the x2 line injects ``x2_lam sat(e2 / x2_delta)`` instead.
The plant terms are evaluated by :mod:`hrsg_plant_sim.model` (the one home of the physics).

:meth:`SlidingModeObserver.step` at sample k (docs/CONTRACTS.md step 2) propagates over
[t_{k-1}, t_k] with RK4 substeps (enough for the stiff injection gains), ``u = meas_k.u_cmd_kg_s``,
``phih = phi_hat_{k-1}`` clipped to [0, 1], an optional additive leak ``leak_hat_kg_s`` (default
0.0), disturbances by ``disturbance_interp`` (``foh``, ``previous``, ``current``); it reports
x1h, x2h (degC) and ``e1_c = y_k - x1h(t_k)``. Invalid input (non-finite ``x1`` or disturbance):
the interval is propagated open loop and the estimate is marked ``valid=False``.
Gain conditions of the paper's section 4 are evaluated by :func:`check_gain_conditions`.

Rationale (e2 -> e1, the x2 extension, the discretisation in full): docs/method-notes.md,
"Sliding mode observer", ``hrsg_observer/smo.py``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.schema import ParamSpec, from_params, param, specs
from hrsg_core.signals import Disturbances, Measurement, StateEstimate
from hrsg_plant_sim.model import ModelConfig, ModelParams, x1_rate_c_s, x2_from_x1_rate, x2_rate_c_s

NODE_NAME = "hrsg_observer"


@dataclass(frozen=True)
class SmoConfig:
    """Observer parameters (the ``hrsg_observer`` section of config/nodes.yaml)."""

    lam1_c_s: float = param("SMO injection gain on the x1 line (eq. 3), degC/s", 1e-4, 100.0)
    delta1_c: float = param("boundary layer of the x1 injection sat(e1/delta1), degC", 1e-3, 50.0)
    lam2_c_s: float = param("SMO injection gain on the x2 line, driven by e1 (eq. 3), degC/s",
                            0.0, 500.0)
    delta2_c: float = param("boundary layer of the x2 injection sat(e1/delta2), degC", 1e-3, 50.0)
    substeps: int = param("minimum RK4 substeps per sample interval", 1, 1000)
    max_h_rho: float = param("largest substep length times spectral radius of the error dynamics "
                             "(more substeps are taken automatically above it), dimensionless",
                             0.05, 2.5)
    disturbance_interp: str = param("disturbances over [t_k-1, t_k]: foh = linear between the two "
                                    "samples, previous = hold sample k-1, current = hold sample k",
                                    choices=("foh", "previous", "current"))
    x2_init_offset_c: float = param("initial x2_hat minus the steady x2 implied by the first x1 "
                                    "sample (used by make_observer without a measured x2), degC",
                                    -200.0, 200.0)
    x2_lam_c_s: float = param("injection gain of the measured x2 (e2 = x2_meas - x2_hat) on the "
                              "x2 line, where the plant has an x2 transmitter, degC/s",
                              0.0, 500.0)
    x2_delta_c: float = param("boundary layer of the x2 injection sat(e2/x2_delta), degC",
                              1e-3, 50.0)
    x2_check_c: float = param("largest |x2_meas - x2_hat| at which a measured x2 is used (a "
                              "larger one is rejected: e1 injection for the interval), degC",
                              0.1, 200.0)

    @classmethod
    def from_params(cls, params: Mapping[str, Any],
                    file: str | Path = "config/nodes.yaml") -> SmoConfig:
        """Validated config from a ``hrsg_observer`` ros__parameters mapping (nested or flat)."""
        return from_params(cls, params, file, NODE_NAME)


#: Parameters of the ``hrsg_observer`` section of config/nodes.yaml (values live there only).
PARAMETER_SPECS: tuple[ParamSpec, ...] = specs(SmoConfig)


def load_smo_config(path: str | Path | None = None) -> SmoConfig:
    """The observer config from config/nodes.yaml (or ``path``)."""
    file = Path(path) if path is not None else config_path("nodes.yaml")
    return SmoConfig.from_params(load_ros_parameters(NODE_NAME, file), file)


def sat(z: float) -> float:
    """Saturation: z clipped to [-1, 1] (the boundary-layer approximation of sign)."""
    return -1.0 if z < -1.0 else (1.0 if z > 1.0 else z)


def _finite_disturbances(d: Disturbances) -> bool:
    return all(math.isfinite(v) for v in d.as_tuple())


class SlidingModeObserver:
    """Paper eq. 3 with e1 in both injections (e2 on the x2 line where x2 is measured); see the
    module docstring for the discretisation."""

    def __init__(self, cfg: SmoConfig, model: ModelParams, x1_0_c: float, x2_0_c: float) -> None:
        self.cfg = cfg
        self.model = model
        self._x0 = (float(x1_0_c), float(x2_0_c))
        self.reset(x1_0_c, x2_0_c)

    # -- state -----------------------------------------------------------------------------
    def reset(self, x1_0_c: float | None = None, x2_0_c: float | None = None) -> None:
        """Back to the initial state (or the given one); forget the previous sample."""
        x1 = self._x0[0] if x1_0_c is None else float(x1_0_c)
        x2 = self._x0[1] if x2_0_c is None else float(x2_0_c)
        self.x1_hat_c = x1
        self.x2_hat_c = x2
        self._prev_t_s: float | None = None
        self._prev_y_c: float | None = None
        self._prev_y2_c: float | None = None
        self._prev_d: Disturbances | None = None
        self._phi_used = 0.0
        self._leak = 0.0
        self.last_substeps = 0

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (for checkpointing)."""
        return {"x1_hat_c": self.x1_hat_c, "x2_hat_c": self.x2_hat_c, "prev_t_s": self._prev_t_s,
                "prev_y_c": self._prev_y_c, "prev_y2_c": self._prev_y2_c,
                "prev_d": None if self._prev_d is None else list(self._prev_d.as_tuple()),
                "phi_used": self._phi_used}

    def load_state_dict(self, d: Mapping[str, Any]) -> None:
        self.x1_hat_c = float(d["x1_hat_c"])
        self.x2_hat_c = float(d["x2_hat_c"])
        self._prev_t_s = None if d["prev_t_s"] is None else float(d["prev_t_s"])
        self._prev_y_c = None if d["prev_y_c"] is None else float(d["prev_y_c"])
        y2 = d.get("prev_y2_c")
        self._prev_y2_c = None if y2 is None else float(y2)
        self._prev_d = None if d["prev_d"] is None else Disturbances(*map(float, d["prev_d"]))
        self._phi_used = float(d["phi_used"])

    # -- dynamics ----------------------------------------------------------------------------
    def rhs(self, x1h: float, x2h: float, y_c: float | None, u_kg_s: float, phi_hat: float,
            d: Disturbances, leak_hat_kg_s: float = 0.0,
            y2_c: float | None = None) -> tuple[float, float]:
        """Right-hand side of eq. 3 (``y_c=None``: no injection, open-loop model); effective
        spray ``(1 - phi_hat) u + leak_hat_kg_s``; ``y2_c``: a measured x2 the x2 line injects
        (e2) instead of e1."""
        p = self.model
        f1 = x1_rate_c_s(p, x1h, x2h, d)
        ue = (1.0 - phi_hat) * u_kg_s
        if leak_hat_kg_s:
            ue += leak_hat_kg_s
        f2 = x2_rate_c_s(p, x2h, ue, d)
        if y_c is not None:
            e1 = y_c - x1h
            f1 += self.cfg.lam1_c_s * sat(e1 / self.cfg.delta1_c)
            if y2_c is None:
                f2 += self.cfg.lam2_c_s * sat(e1 / self.cfg.delta2_c)
        if y2_c is not None:
            f2 += self.cfg.x2_lam_c_s * sat((y2_c - x2h) / self.cfg.x2_delta_c)
        return f1, f2

    def spectral_radius_1_s(self, u_kg_s: float, d: Disturbances,
                            x2_measured: bool = False) -> float:
        """Spectral radius of the linearised error dynamics inside the boundary layer, 1/s
        (``x2_measured``: the x2 line injects e2, not e1)."""
        p, c = self.model, self.cfg
        a11 = -(p.K2 * d.d7 + c.lam1_c_s / c.delta1_c)
        a12 = p.K2 * d.d7
        a21 = 0.0 if x2_measured else -c.lam2_c_s / c.delta2_c
        a22 = -p.K3 * (d.d2 + max(u_kg_s, 0.0))
        if x2_measured:
            a22 -= c.x2_lam_c_s / c.x2_delta_c
        tr, det = a11 + a22, a11 * a22 - a12 * a21
        disc = tr * tr / 4.0 - det
        if disc >= 0.0:
            r = math.sqrt(disc)
            return max(abs(tr / 2.0 + r), abs(tr / 2.0 - r))
        return math.sqrt(det)  # complex pair: |lambda|^2 = det

    # -- the per-sample step -----------------------------------------------------------------
    def step(self, meas: Measurement, phi_hat: float,
             leak_hat_kg_s: float = 0.0) -> StateEstimate:
        """Propagate eq. 3 over [t_{k-1}, t_k] (module docstring) and return the estimate at t_k.

        ``leak_hat_kg_s``: additive leak of the effective spray, kg/s (non-finite: 0)."""
        self._leak = float(leak_hat_kg_s) if math.isfinite(leak_hat_kg_s) else 0.0
        phi = float(phi_hat) if math.isfinite(phi_hat) else self._phi_used
        phi = min(1.0, max(0.0, phi))
        y_ok = math.isfinite(meas.x1_c)
        d_ok = _finite_disturbances(meas.d)
        u = float(meas.u_cmd_kg_s) if math.isfinite(meas.u_cmd_kg_s) else 0.0
        u = max(0.0, u)
        d_now = meas.d if d_ok else self._prev_d
        valid = y_ok and d_ok
        y2 = float(meas.x2_c)
        y2_ok = math.isfinite(y2) and abs(y2 - self.x2_hat_c) <= self.cfg.x2_check_c
        y2_pair = ((self._prev_y2_c, y2) if y2_ok and self._prev_y2_c is not None else None)
        if self._prev_t_s is not None and d_now is not None:
            h_total = meas.t_s - self._prev_t_s
            if not (math.isfinite(h_total) and h_total > 0.0):
                h_total = meas.dt_s
            d_prev = self._prev_d if self._prev_d is not None else d_now
            y_prev = self._prev_y_c if self._prev_y_c is not None else (meas.x1_c if y_ok else None)
            self._propagate(h_total, u, phi, d_prev, d_now, y_prev, meas.x1_c if y_ok else None,
                            y2_pair)
        else:
            self.last_substeps = 0
        self._prev_t_s = meas.t_s
        if y_ok:
            self._prev_y_c = meas.x1_c
        else:
            self._prev_y_c = None
        self._prev_y2_c = y2 if y2_ok else None
        if d_now is not None:
            self._prev_d = d_now
        self._phi_used = phi
        e1 = meas.x1_c - self.x1_hat_c if y_ok else math.nan
        return StateEstimate(sample_index=meas.sample_index, x1_hat_c=self.x1_hat_c,
                             x2_hat_c=self.x2_hat_c, e1_c=e1, phi_hat_used=phi, valid=valid)

    def _propagate(self, h_total: float, u: float, phi: float, d_prev: Disturbances,
                   d_now: Disturbances, y_prev: float | None, y_now: float | None,
                   y2: tuple[float, float] | None = None) -> None:
        """RK4 over the interval (module docstring); ``y2``: the measured x2 at both ends (the
        x2 line injects e2) or None. The right-hand side is :meth:`rhs` (model.py's rate
        functions) written out inline with plain floats, bit-identical to it on random states
        and inputs (tests/unit/test_smo.py); a Disturbances object per stage doubles the step
        time."""
        c = self.cfg
        m2 = y2 is not None
        rho = max(self.spectral_radius_1_s(u, d_prev, m2),
                  self.spectral_radius_1_s(u, d_now, m2))
        n = max(c.substeps, int(math.ceil(h_total * rho / c.max_h_rho)))
        h = h_total / n
        inject = y_prev is not None and y_now is not None
        if c.disturbance_interp == "previous":
            d_now = d_prev
        elif c.disturbance_interp == "current":
            d_prev = d_now
        p = self.model
        K1, K2, K3, m_in = p.K1, p.K2, p.K3, p.m_in_kg
        lam1, lam2 = c.lam1_c_s, c.lam2_c_s
        dl1, dl2 = c.delta1_c, c.delta2_c
        lx2, dlx2 = c.x2_lam_c_s, c.x2_delta_c
        y2a, y2s = (y2[0], y2[1] - y2[0]) if y2 is not None else (0.0, 0.0)
        ue = (1.0 - phi) * u
        if self._leak:
            ue += self._leak
        pa = d_prev.as_tuple()
        # [va, vb - va] per disturbance; the FOH value at alpha is va + alpha (vb - va)
        a1, a2, a3, a4, a5, a6, a7 = pa
        s1, s2, s3, s4, s5, s6, s7 = (vb - va for va, vb in zip(pa, d_now.as_tuple()))
        ya = y_prev if y_prev is not None else 0.0
        ys = y_now - ya if y_now is not None else 0.0
        hh, h6 = 0.5 * h, h / 6.0

        def f(x1: float, x2: float, al: float, q1: float, q2: float, q3: float, q4: float,
              q5: float, q6: float, q7: float) -> tuple[float, float]:
            g1 = K2 * (K1 * q1 + q7 * (x2 - x1) - q3)
            g2 = K3 * (q2 * (q4 - x2) + ue * (q5 - x2) + m_in * q6)
            if inject:
                e1 = (ya + al * ys) - x1
                z = e1 / dl1
                g1 += lam1 * (-1.0 if z < -1.0 else (1.0 if z > 1.0 else z))
                if not m2:
                    z = e1 / dl2
                    g2 += lam2 * (-1.0 if z < -1.0 else (1.0 if z > 1.0 else z))
            if m2:
                z = ((y2a + al * y2s) - x2) / dlx2
                g2 += lx2 * (-1.0 if z < -1.0 else (1.0 if z > 1.0 else z))
            return g1, g2

        x1, x2 = self.x1_hat_c, self.x2_hat_c
        # disturbances at the substep's start (alpha = j/n): the previous substep's end
        q0: tuple[float, ...] = ()
        for j in range(n):
            a0, am, al1 = j / n, (j + 0.5) / n, (j + 1) / n
            qm = (a1 + am * s1, a2 + am * s2, a3 + am * s3, a4 + am * s4, a5 + am * s5,
                  a6 + am * s6, a7 + am * s7)
            q1 = (a1 + al1 * s1, a2 + al1 * s2, a3 + al1 * s3, a4 + al1 * s4, a5 + al1 * s5,
                  a6 + al1 * s6, a7 + al1 * s7)
            if j == 0:
                q0 = (a1 + a0 * s1, a2 + a0 * s2, a3 + a0 * s3, a4 + a0 * s4, a5 + a0 * s5,
                      a6 + a0 * s6, a7 + a0 * s7)
            k1a, k1b = f(x1, x2, a0, *q0)
            k2a, k2b = f(x1 + hh * k1a, x2 + hh * k1b, am, *qm)
            k3a, k3b = f(x1 + hh * k2a, x2 + hh * k2b, am, *qm)
            k4a, k4b = f(x1 + h * k3a, x2 + h * k3b, al1, *q1)
            x1 += h6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            x2 += h6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
            q0 = q1
        if math.isfinite(x1) and math.isfinite(x2):
            self.x1_hat_c, self.x2_hat_c = x1, x2
        self.last_substeps = n


@dataclass(frozen=True)
class GainCheck:
    """Paper section 4 conditions evaluated at one operating point (numbers in config units).

    The paper's inequalities are not dimensionally homogeneous (lam in degC/s against rates in
    1/s; K2 d7^2 in kg/s^2): they are evaluated numerically in degC, kg, kg/s, s, which is how
    the paper's numbers would be read (docs/method-notes.md).
    """

    lam1_c_s: float
    lam1_min: float            # K2 d7 + K3 L_x
    lam2_c_s: float
    lam2_min: float            # K3 L_phi u_max
    k2_d7_sq: float            # K2 d7^2, must be < 1
    L_x_kg_s: float            # Lipschitz constant of f in x2: d2 + u_max
    L_phi_c: float             # Lipschitz constant of f in phi per unit u: max |x2 - d5| = d4 - d5
    lam1_ok: bool
    lam2_ok: bool
    assumption3_ok: bool

    @property
    def all_ok(self) -> bool:
        return self.lam1_ok and self.lam2_ok and self.assumption3_ok


def check_gain_conditions(cfg: SmoConfig, model: ModelParams, d: Disturbances,
                          u_max_kg_s: float) -> GainCheck:
    """Section 4: lam1 > K2 d7 + K3 L_x, lam2 > K3 L_phi u_max, K2 d7^2 < 1 at disturbances ``d``.

    ``f(x2, u, phi) = (d2 + (1-phi) u)(d4 - x2) - (1-phi) u (d4 - d5)`` has
    ``|df/dx2| = d2 + (1-phi) u <= d2 + u_max = L_x`` and ``|df/dphi| = u |x2 - d5|``; with
    ``x2`` between the spray water and the inlet steam temperature (a mixture, d5 <= x2 <= d4),
    ``|f(phi) - f(phi')| <= L_phi u_max |phi - phi'|`` with ``L_phi = d4 - d5``.
    """
    L_x = d.d2 + u_max_kg_s
    L_phi = abs(d.d4 - d.d5)
    lam1_min = model.K2 * d.d7 + model.K3 * L_x
    lam2_min = model.K3 * L_phi * u_max_kg_s
    k2d7 = model.K2 * d.d7 ** 2
    return GainCheck(lam1_c_s=cfg.lam1_c_s, lam1_min=lam1_min, lam2_c_s=cfg.lam2_c_s,
                     lam2_min=lam2_min, k2_d7_sq=k2d7, L_x_kg_s=L_x, L_phi_c=L_phi,
                     lam1_ok=cfg.lam1_c_s > lam1_min, lam2_ok=cfg.lam2_c_s > lam2_min,
                     assumption3_ok=k2d7 < 1.0)


def steady_x2_from_x1_c(model: ModelParams, x1_c: float, d: Disturbances) -> float:
    """x2 for which dx1/dt = 0 at the measured x1: eq. 2's first line with dx1/dt = 0,
    i.e. model.x2_from_x1_rate at zero rate."""
    return float(x2_from_x1_rate(model, x1_c, 0.0, d))


def make_observer(model_cfg: ModelConfig, first_meas: Measurement,
                  params: SmoConfig | Mapping[str, Any] | None = None,
                  model: ModelParams | None = None,
                  file: str | Path = "config/nodes.yaml") -> SlidingModeObserver:
    """Observer initialised at the first sample: x1h = y_0, x2h = the measured x2 of that
    sample where it has one, else the steady x2 for y_0 + ``x2_init_offset_c``.

    ``params``: the checked :class:`SmoConfig`, or the hrsg_observer ros__parameters it is
    built from (default: read config/nodes.yaml). ``model``: the observer's model coefficients
    (default ``model_cfg.params``).
    """
    if isinstance(params, SmoConfig):
        cfg = params
    else:
        cfg = SmoConfig.from_params(params, file) if params is not None else load_smo_config()
    p = model if model is not None else model_cfg.params
    d = first_meas.d if _finite_disturbances(first_meas.d) else model_cfg.nominal
    x1_0 = first_meas.x1_c if math.isfinite(first_meas.x1_c) else model_cfg.setpoint_c
    x2_0 = (first_meas.x2_c if math.isfinite(first_meas.x2_c)
            else steady_x2_from_x1_c(p, x1_0, d) + cfg.x2_init_offset_c)
    return SlidingModeObserver(cfg, p, x1_0, x2_0)


__all__ = ["SmoConfig", "SlidingModeObserver", "GainCheck", "check_gain_conditions",
           "load_smo_config", "make_observer", "steady_x2_from_x1_c", "PARAMETER_SPECS", "sat"]
