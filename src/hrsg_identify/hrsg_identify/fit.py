"""Simulation-error fit of eq. 2's coefficients to a record, with confidence intervals.

The model is simulated over each stretch by the plant's own integrator
(:func:`hrsg_plant_sim.plant.integrate_interval`: RK4, disturbances linear over the interval,
spray and d6 held) from an initial state taken from the data: x1 measured (mean of the first
5 samples), x2 measured if the record has it, else from eq. 2's first line at the measured
x1 slope (:func:`hrsg_plant_sim.model.x2_from_x1_rate`). The spray of interval [t_k, t_k+1) is
the command of sample k+1 (the command the valve received over that interval). d6 = dd4/dt is
the forward difference of d4 smoothed by a zero-phase Savitzky-Golay filter
(:data:`D6_SMOOTH_S`): no lag, and its integral is d4's change.

Residuals: measured minus simulated x1 (and x2 when measured), each divided by its noise level
(high-frequency estimate), after a burn-in of :data:`BURN_IN_S` per stretch.
:func:`scipy.optimize.least_squares` fits the free coefficients as factors of the base values.
:func:`fit_params` gives the Jacobian covariance s^2 (J^T J)^-1 (s^2 the reduced residual
variance) inflated by the AR(1) factor (1 + rho) / (1 - rho) of the x1 residuals, +-1.96
standard deviations: the interval of the fit alone, kept for comparison; the intervals
reported come from :mod:`hrsg_identify.identifiability`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from hrsg_core.signals import Disturbances
from hrsg_identify.record import Record
from hrsg_plant_sim.model import ModelParams, x2_from_x1_rate
from hrsg_plant_sim.plant import integrate_interval

PARAMS: tuple[str, ...] = ("K1", "K2", "K3", "m_in_kg")
BURN_IN_S = 300.0
D6_SMOOTH_S = 9.0
Z95 = 1.959963984540054
#: Bounds of the fitted factors (coefficient / base value).
FACTOR_BOUNDS = (0.2, 5.0)


@dataclass
class Stretch:
    """Samples [i0, i1) of the record, simulated from their own start; inputs prepared."""

    i0: int
    i1: int
    d: list[Disturbances]          # per sample, d6 from the filtered d4
    u: np.ndarray                  # spray over [t_k, t_k+1), k = i0 .. i1-2
    x1: np.ndarray
    x2: np.ndarray | None

    @property
    def n(self) -> int:
        return self.i1 - self.i0


def d6_filtered(d4: np.ndarray, dt_s: float) -> np.ndarray:
    """Forward difference of zero-phase smoothed d4, degC/s (last sample repeats)."""
    n_win = int(round(D6_SMOOTH_S / dt_s)) | 1
    smooth = savgol_filter(d4, n_win, 2, mode="interp") if d4.size > n_win > 2 else d4
    fd = np.diff(smooth) / dt_s
    return np.append(fd, fd[-1]) if fd.size else np.zeros_like(d4)


def make_stretch(rec: Record, i0: int, i1: int) -> Stretch:
    """Prepare samples [i0, i1) of ``rec`` (all valid) for simulation."""
    d4 = rec.d["d4"][i0:i1]
    d6 = d6_filtered(d4, rec.dt_s)
    cols = [rec.d[f"d{i}"][i0:i1] for i in (1, 2, 3)]
    d = [Disturbances(float(a), float(b), float(c), float(e), float(f), float(g), float(h))
         for a, b, c, e, f, g, h in zip(*cols, d4, rec.d["d5"][i0:i1], d6, rec.d["d7"][i0:i1])]
    u = rec.u_cmd_kg_s[i0 + 1:i1].astype(float)
    x2 = rec.x2_c[i0:i1].copy() if rec.x2_c is not None else None
    return Stretch(i0, i1, d, u, rec.x1_c[i0:i1].copy(), x2)


def simulate(p: ModelParams, st: Stretch, dt_s: float,
             substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """x1, x2 of eq. 2 over the stretch from the data's initial state (module docstring)."""
    n = st.n
    x1 = float(np.mean(st.x1[:5]))
    if st.x2 is not None and np.isfinite(st.x2[:5]).any():
        x2 = float(np.nanmean(st.x2[:5]))
    else:
        m = min(n, 31)
        slope = float(np.polyfit(np.arange(m) * dt_s, st.x1[:m], 1)[0]) if m > 2 else 0.0
        x2 = float(x2_from_x1_rate(p, x1, slope, st.d[0]))
    out1 = np.empty(n)
    out2 = np.empty(n)
    out1[0], out2[0] = x1, x2
    d, u = st.d, st.u
    for k in range(n - 1):
        x1, x2 = integrate_interval(p, x1, x2, float(u[k]), d[k], d[k + 1], dt_s, substeps)
        out1[k + 1], out2[k + 1] = x1, x2
    return out1, out2


def noise_level(x: np.ndarray) -> float:
    """High-frequency noise std of a signal: 1.4826 MAD of first differences / sqrt(2)."""
    dx = np.diff(x[np.isfinite(x)])
    if dx.size < 10:
        return 1.0
    mad = float(np.median(np.abs(dx - np.median(dx))))
    return max(1.4826 * mad / math.sqrt(2.0), 1e-3)


def noise_scales(stretches: Sequence[Stretch]) -> tuple[float, float, bool]:
    """(x1 noise level, x2 noise level or 1, every stretch has x2) of the fit stretches."""
    s1 = noise_level(np.concatenate([st.x1 for st in stretches]))
    has_x2 = all(st.x2 is not None for st in stretches)
    s2 = (noise_level(np.concatenate([st.x2 for st in stretches if st.x2 is not None]))
          if has_x2 else 1.0)
    return s1, s2, has_x2


def params_with(base: ModelParams, names: Sequence[str],
                factors: Sequence[float] | np.ndarray) -> ModelParams:
    """``base`` with the named coefficients multiplied by ``factors``."""
    values = {k: getattr(base, k) for k in PARAMS}
    for k, f in zip(names, factors):
        values[k] = values[k] * float(f)
    return ModelParams(**values)


@dataclass
class FitResult:
    """Fitted coefficients, their standard deviations and 95 % intervals, fit quality."""

    params: ModelParams
    free: tuple[str, ...]
    std: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    corr: np.ndarray
    rmse_x1_c: float
    rmse_x2_c: float | None
    rho_x1: float
    n_residuals: int
    nfev: int
    message: str


def residual_parts(p: ModelParams, stretches: Sequence[Stretch], dt_s: float, substeps: int,
                   burn: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Measured minus simulated x1 (and x2), concatenated after the burn-in of each stretch."""
    r1, r2 = [], []
    for st in stretches:
        s1, s2 = simulate(p, st, dt_s, substeps)
        r1.append(st.x1[burn:] - s1[burn:])
        if st.x2 is not None:
            r2.append(st.x2[burn:] - s2[burn:])
    e1 = np.concatenate(r1) if r1 else np.zeros(0)
    e2 = np.concatenate(r2) if r2 else None
    return e1, e2


def _lag1(e: np.ndarray) -> float:
    if e.size < 3 or not np.std(e) > 0:
        return 0.0
    return float(np.corrcoef(e[:-1], e[1:])[0, 1])


def fit_params(base: ModelParams, free: Sequence[str], stretches: Sequence[Stretch],
               dt_s: float, substeps: int) -> FitResult:
    """Fit the ``free`` coefficients (factors of ``base``); the others stay at ``base``."""
    free = tuple(free)
    burn = int(round(BURN_IN_S / dt_s))
    s1, s2, has_x2 = noise_scales(stretches)

    def fun(theta: np.ndarray) -> np.ndarray:
        e1, e2 = residual_parts(params_with(base, free, theta), stretches, dt_s, substeps, burn)
        parts = [e1 / s1] + ([e2 / s2] if e2 is not None and has_x2 else [])
        r = np.concatenate(parts)
        return np.where(np.isfinite(r), r, 0.0)

    x0 = np.ones(len(free))
    sol = least_squares(fun, x0, bounds=FACTOR_BOUNDS, diff_step=1e-4, x_scale=1.0,
                        method="trf", max_nfev=60)
    p = params_with(base, free, sol.x)
    e1, e2 = residual_parts(p, stretches, dt_s, substeps, burn)
    m, q = sol.fun.size, len(free)
    s2_red = float(np.sum(sol.fun ** 2) / max(1, m - q))
    rho = max(0.0, _lag1(e1))
    infl = (1.0 + rho) / (1.0 - rho) if rho < 0.999 else 1e6
    J = sol.jac
    try:
        cov = np.linalg.inv(J.T @ J) * s2_red * infl
    except np.linalg.LinAlgError:
        cov = np.full((q, q), np.inf)
    std: dict[str, float] = {}
    ci: dict[str, tuple[float, float]] = {}
    for i, k in enumerate(free):
        b = getattr(base, k)
        var = float(cov[i, i])
        sd = math.sqrt(var) * abs(b) if math.isfinite(var) and var >= 0 else math.inf
        v = getattr(p, k)
        std[k] = sd
        ci[k] = (v - Z95 * sd, v + Z95 * sd)
    with np.errstate(invalid="ignore", divide="ignore"):
        dg = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(dg, dg)
    return FitResult(params=p, free=free, std=std, ci95=ci, corr=corr,
                     rmse_x1_c=float(np.sqrt(np.mean(e1 ** 2))) if e1.size else math.nan,
                     rmse_x2_c=(float(np.sqrt(np.nanmean(e2 ** 2)))
                                if e2 is not None and e2.size else None),
                     rho_x1=rho, n_residuals=int(m), nfev=int(sol.nfev), message=str(sol.message))
