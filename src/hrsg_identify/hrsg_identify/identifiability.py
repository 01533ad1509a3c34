"""Which coefficients a record determines, and intervals that hold under correlated residuals.

All quantities are in factor units (coefficient / base value), so a half-width of 0.05 is
+-5 % of the base value. For the fitted residual vector r (measured minus simulated, scaled by
each signal's noise level) and its Jacobian J over all four coefficients at the fitted point:

* **Interval of the free set F** (the others, X, held at the base value): the white-noise
  covariance ``s^2 B^-1`` (``B = J_F^T J_F``, s^2 the reduced residual variance) times an
  inflation, the largest of 1, the residuals' integrated autocorrelation time tau (x1 or x2,
  whichever is larger: the effective sample size is n / tau) and, per coefficient, the ratio
  of the block (HAC) sandwich ``B^-1 M B^-1`` to it (``M = nb/(nb - q) sum_b g_b g_b^T``,
  ``g_b = J_F,b^T r_b`` the score of time block b, x1 and x2 rows of the same samples in one
  block). The block length is :data:`BLOCK_FACTOR` tau, at least :data:`MIN_BLOCK_S`, at
  most a :data:`MIN_BLOCKS`-th of the samples. 95 % intervals use Student's t with
  n / inflation - q degrees of freedom (nb - q when the sandwich ratio sets the inflation).
* **Held coefficients** carry the stated prior: base value, uniform within
  +-:data:`PRIOR_HALF_WIDTH` (sd ``PRIOR_HALF_WIDTH / sqrt(3)``). Their uncertainty moves the
  free estimates by ``S = -(J_F^T J_F)^-1 J_F^T J_X``; the total covariance is
  ``C = B^-1 M B^-1 + S P S^T``.
* **Identifiability**: eigen-directions of C. While the weakest direction's 95 % half-width
  exceeds :data:`IDENT_HALF_WIDTH`, the coefficient with the largest weight in it is declared
  not identifiable from this record and moved to X. What is left is identified.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import t as student_t

from hrsg_identify.fit import PARAMS, Stretch, params_with, simulate
from hrsg_plant_sim.model import ModelParams

#: A direction (and a coefficient) counts as determined when its 95 % half-width is at most
#: this share of the base value.
IDENT_HALF_WIDTH = 0.10
#: Prior of a coefficient the record does not determine: base value, uniform within +-this.
PRIOR_HALF_WIDTH = 0.10
PRIOR_SD = PRIOR_HALF_WIDTH / math.sqrt(3.0)
MIN_BLOCK_S = 120.0
BLOCK_FACTOR = 10.0
MIN_BLOCKS = 20
#: Relative step of the forward-difference Jacobian.
JAC_STEP = 1e-4


@dataclass
class Residuals:
    """Scaled residuals of one parameter point, with the time block of every row."""

    r: np.ndarray
    block: np.ndarray          # block id per row
    x1_rows: np.ndarray        # bool: row is an x1 residual


@dataclass
class Layout:
    """Noise scales and the block structure of the residual vector."""

    s1: float
    s2: float
    has_x2: bool
    burn: int
    block_len: int = 0


def residuals(p: ModelParams, stretches: Sequence[Stretch], dt_s: float, substeps: int,
              lay: Layout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scaled residuals, sample position per row as (stretch, index), x1-row mask)."""
    r1, r2, pos1, pos2 = [], [], [], []
    for j, st in enumerate(stretches):
        s1, s2 = simulate(p, st, dt_s, substeps)
        r1.append((st.x1[lay.burn:] - s1[lay.burn:]) / lay.s1)
        idx = np.arange(lay.burn, st.n)
        pos1.append(np.stack([np.full(idx.size, j), idx], axis=1))
        if lay.has_x2 and st.x2 is not None:
            r2.append((st.x2[lay.burn:] - s2[lay.burn:]) / lay.s2)
            pos2.append(pos1[-1])
    r = np.concatenate(r1 + r2)
    pos = np.concatenate(pos1 + pos2)
    x1 = np.zeros(r.size, dtype=bool)
    x1[:sum(a.size for a in r1)] = True
    return np.where(np.isfinite(r), r, 0.0), pos, x1


def integrated_time(e: np.ndarray, max_lag: int = 1200) -> float:
    """1 + 2 sum rho_k of ``e`` (samples), summed while rho_k >= 0.05."""
    e = e - e.mean()
    v = float(np.dot(e, e))
    if e.size < 10 or v <= 0:
        return 1.0
    n = e.size
    spec = np.fft.rfft(e, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:min(max_lag, n - 1)] / v
    tau = 1.0
    for k in range(1, acf.size):
        if acf[k] < 0.05:
            break
        tau += 2.0 * float(acf[k])
    return tau


def jacobian(base: ModelParams, factors: np.ndarray, stretches: Sequence[Stretch], dt_s: float,
             substeps: int, lay: Layout) -> tuple[np.ndarray, Residuals]:
    """Forward-difference Jacobian of the scaled residuals in all four factors; residuals."""
    p0 = params_with(base, PARAMS, factors)
    r0, pos, x1 = residuals(p0, stretches, dt_s, substeps, lay)
    J = np.empty((r0.size, len(PARAMS)))
    for i in range(len(PARAMS)):
        f = factors.copy()
        h = JAC_STEP * max(1.0, abs(f[i]))
        f[i] += h
        ri, _, _ = residuals(params_with(base, PARAMS, f), stretches, dt_s, substeps, lay)
        J[:, i] = (ri - r0) / h
    if lay.block_len <= 0:
        tau = integrated_time(r0[x1])
        n_samples = int(x1.sum())
        lay.block_len = int(min(max(MIN_BLOCK_S / dt_s, math.ceil(BLOCK_FACTOR * tau)),
                                max(1, n_samples // MIN_BLOCKS)))
    block = pos[:, 0] * 10_000_000 + pos[:, 1] // lay.block_len
    return J, Residuals(r=r0, block=block, x1_rows=x1)


@dataclass
class Covariance:
    """Total covariance of the free factors and what it rests on."""

    free: tuple[str, ...]
    cov: np.ndarray            # total (data + held coefficients' prior), factor units
    cov_data: np.ndarray       # data part only
    n_blocks: int
    inflation: float           # factor on the white-noise covariance
    t95: float

    def half_width(self, k: str) -> float:
        i = self.free.index(k)
        return self.t95 * math.sqrt(max(0.0, float(self.cov[i, i])))


def covariance(J: np.ndarray, res: Residuals, free: Sequence[str],
               rows: np.ndarray | None = None) -> Covariance:
    """HAC sandwich of the free factors plus the propagated prior of the held ones."""
    free = tuple(free)
    fi = [PARAMS.index(k) for k in free]
    xi = [i for i in range(len(PARAMS)) if i not in fi]
    sel = np.ones(res.r.size, dtype=bool) if rows is None else rows
    Jf, Jx, r, blk = J[sel][:, fi], J[sel][:, xi], res.r[sel], res.block[sel]
    q = len(fi)
    B = Jf.T @ Jf
    try:
        Binv = np.linalg.inv(B)
    except np.linalg.LinAlgError:
        Binv = np.linalg.pinv(B)
    _, inv = np.unique(blk, return_inverse=True)
    nb = int(inv.max()) + 1 if inv.size else 0
    g = np.zeros((nb, q))
    np.add.at(g, inv, Jf * r[:, None])
    M = (g.T @ g) * nb / max(1, nb - q)
    hac = Binv @ M @ Binv
    white = Binv * float(np.sum(r ** 2)) / max(1, r.size - q)
    tau = max(integrated_time(r[res.x1_rows[sel]]),
              integrated_time(r[~res.x1_rows[sel]]) if (~res.x1_rows[sel]).any() else 1.0)
    dw = np.diag(white)
    ratio = float(np.max(np.diag(hac) / dw)) if q and np.all(dw > 0) else 1.0
    infl = max(1.0, tau, ratio)
    cov_data = white * infl
    n_eff = r.size / infl
    dof = max(1, (nb if ratio >= max(1.0, tau) and nb else int(n_eff)) - q)
    cov = cov_data.copy()
    if xi:
        S = -Binv @ (Jf.T @ Jx)
        cov = cov + S @ (np.eye(len(xi)) * PRIOR_SD ** 2) @ S.T
    return Covariance(free=free, cov=cov, cov_data=cov_data, n_blocks=nb, inflation=infl,
                      t95=float(student_t.ppf(0.975, dof)))


@dataclass
class Verdict:
    """Result of the eigen-analysis: identified set, reasons, the weak directions found."""

    identified: tuple[str, ...]
    reasons: dict[str, str] = field(default_factory=dict)
    directions: list[str] = field(default_factory=list)


def direction_text(v: np.ndarray, names: Sequence[str]) -> str:
    """``0.71 K3 - 0.70 m_in_kg`` (weights of a unit eigenvector, sign of the largest > 0)."""
    v = v * (1.0 if v[int(np.argmax(np.abs(v)))] > 0 else -1.0)
    parts = [(abs(float(c)), ("-" if c < 0 else "+"), k) for c, k in zip(v, names)
             if abs(float(c)) >= 0.1]
    text = " ".join(f"{s} {a:.2f} {k}" for a, s, k in parts).lstrip("+ ")
    return text


def select(J: np.ndarray, res: Residuals, candidates: Sequence[str],
           rows: np.ndarray | None = None) -> Verdict:
    """Drop coefficients along weak eigen-directions of the total covariance (module doc)."""
    free = [k for k in PARAMS if k in candidates]
    out = Verdict(identified=())
    while free:
        c = covariance(J, res, free, rows)
        w, V = np.linalg.eigh(c.cov)
        i = int(np.argmax(w))
        hw = c.t95 * math.sqrt(max(0.0, float(w[i])))
        if hw <= IDENT_HALF_WIDTH:
            break
        v = V[:, i]
        k = free[int(np.argmax(np.abs(v)))]
        d = direction_text(v, free)
        out.directions.append(f"{d}: +-{100 * hw:.1f} %")
        out.reasons[k] = (f"not identifiable from this record: the direction {d} (factors of "
                          f"the base values) is determined only to +-{100 * hw:.1f} % (95 %; "
                          f"threshold +-{100 * IDENT_HALF_WIDTH:.0f} %); held at the base value "
                          f"(prior: within +-{100 * PRIOR_HALF_WIDTH:.0f} %)")
        free.remove(k)
    out.identified = tuple(free)
    return out
