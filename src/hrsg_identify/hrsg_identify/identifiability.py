"""Which coefficients a record determines, and intervals that hold under correlated residuals.

All quantities are in factor units (coefficient / base value), so a half-width of 0.05 is
+-5 % of the base value. For the fitted residual vector r (measured minus simulated, scaled by
each signal's noise level) and its Jacobian J over all four coefficients at the fitted point:

* **Interval of the free set F** (the others, X, held at the base value): the delete-one-block
  jackknife over time blocks b (Kuensch 1989; for least squares the cluster-robust CR3
  estimator): ``d_b = -(B - B_b)^-1 g_b`` is the linearised change of the estimate when
  block b is left out (``B = J_F^T J_F``, ``B_b`` its part from block b, ``g_b = J_F,b^T r_b``
  the block's score; x1 and x2 rows of the same samples in one block) and the covariance is
  ``(nb - 1)/nb sum_b (d_b - mean d)(d_b - mean d)^T``. Each coefficient gets its own
  variance: the block scores carry the residuals' autocorrelation as far as the
  sensitivities share it, a different noise level of the x1 and x2 rows, and blocks of high
  leverage (a step test) count with their own weight. The block length is
  :data:`BLOCK_FACTOR` times the x1 residuals' integrated autocorrelation time tau, at least
  :data:`MIN_BLOCK_S`, at most a :data:`MIN_BLOCKS`-th of the samples. 95 % intervals use
  Student's t with nb - q degrees of freedom.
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

from hrsg_identify.fit import JAC_STEP, PARAMS, Stretch, params_with, residual_parts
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
    """(scaled residuals, sample position per row as (stretch, index), x1-row mask).

    The residuals of :func:`hrsg_identify.fit.residual_parts`, x1 rows then x2 rows (when
    ``lay.has_x2``), each divided by its noise level; non-finite rows are 0.
    """
    e1, e2 = residual_parts(p, stretches, dt_s, substeps, lay.burn)
    pos1 = np.concatenate([np.stack([np.full(max(0, st.n - lay.burn), j),
                                     np.arange(lay.burn, st.n)], axis=1)
                           for j, st in enumerate(stretches)]) if stretches else np.zeros((0, 2))
    parts, pos = [e1 / lay.s1], [pos1]
    if lay.has_x2 and e2 is not None:
        parts.append(e2 / lay.s2)
        pos.append(pos1)
    r = np.concatenate(parts)
    x1 = np.zeros(r.size, dtype=bool)
    x1[:e1.size] = True
    return np.where(np.isfinite(r), r, 0.0), np.concatenate(pos).astype(int), x1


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


def block_jackknife(Jf: np.ndarray, r: np.ndarray, block: np.ndarray, nb: int,
                    B: np.ndarray) -> np.ndarray:
    """Delete-one-block jackknife covariance of the linearised least-squares estimate
    (module docstring); ``block`` the block index 0..nb-1 of every row, ``B = Jf^T Jf``."""
    q = Jf.shape[1]
    if nb < 2 or q == 0:
        return np.eye(q) * 1e12         # not determined
    g = np.zeros((nb, q))
    np.add.at(g, block, Jf * r[:, None])
    Bb = np.zeros((nb, q, q))
    np.add.at(Bb, block, Jf[:, :, None] * Jf[:, None, :])
    A = B[None, :, :] - Bb
    try:
        d = -np.linalg.solve(A, g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:     # a block that alone determines a direction
        d = -(np.linalg.pinv(A) @ g[:, :, None])[:, :, 0]
    dm = d - d.mean(axis=0)
    cov = (dm.T @ dm) * (nb - 1) / nb
    return np.asarray(0.5 * (cov + cov.T))


def prior_covariance(Binv: np.ndarray, Bfx: np.ndarray) -> np.ndarray:
    """``S P S^T``, ``S = -B^-1 B_fx``: what the held coefficients' prior (:data:`PRIOR_SD`
    each, independent) adds to the covariance of the free factors; ``B^-1`` the free block's
    inverse information, ``B_fx`` the free-held block of the information."""
    S = -Binv @ Bfx
    return np.asarray(S @ S.T) * PRIOR_SD ** 2


@dataclass
class Covariance:
    """Total covariance of the free factors and what it rests on."""

    free: tuple[str, ...]
    cov: np.ndarray            # total (data + held coefficients' prior), factor units
    cov_data: np.ndarray       # data part only
    n_blocks: int
    inflation: float           # largest ratio of a data variance to its white-noise value
    t95: float

    def half_width(self, k: str) -> float:
        i = self.free.index(k)
        return self.t95 * math.sqrt(max(0.0, float(self.cov[i, i])))


def covariance(J: np.ndarray, res: Residuals, free: Sequence[str],
               rows: np.ndarray | None = None) -> Covariance:
    """Block-jackknife covariance of the free factors plus the propagated prior of the held
    ones (module docstring)."""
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
    cov_data = block_jackknife(Jf, r, inv, nb, B)
    white = Binv * float(np.sum(r ** 2)) / max(1, r.size - q)
    dw = np.diag(white)
    infl = float(np.max(np.diag(cov_data) / dw)) if q and np.all(dw > 0) else 1.0
    dof = max(1, nb - q)
    cov = cov_data.copy()
    if xi:
        cov = cov + prior_covariance(Binv, Jf.T @ Jx)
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
