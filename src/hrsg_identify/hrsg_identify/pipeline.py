"""``hrsg identify`` end to end, without writing: record -> stretches -> fit -> validation.

Usable samples are valid (every required signal) and valve-healthy
(:mod:`hrsg_identify.valve`); they form stretches between breaks, stretches shorter than
:data:`MIN_STRETCH_S` are dropped. The last :data:`HOLDOUT_SHARE` of the usable samples is held
back for validation; the fit uses the rest and needs :data:`MIN_FIT_S` of it. Coefficients the
record does not excite (:mod:`hrsg_identify.excitation`), or that lie along a weak
eigen-direction of the covariance (:mod:`hrsg_identify.identifiability`), are not identifiable
from the record: they keep the base value (with its stated prior) and the reason is reported;
the rest is refitted alone and given the intervals of :mod:`hrsg_identify.identifiability`.
For what is not identifiable, :mod:`hrsg_identify.plan` computes a spray-bump test. Raises
:class:`~hrsg_identify.record.IdentifyError` (nothing to write) when the record is too short,
holds no excitation, or no coefficient is determined.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrsg_historian.dcs_tags import load_tag_map
from hrsg_identify.excitation import Excitation, excitation
from hrsg_identify.fit import (
    BURN_IN_S,
    PARAMS,
    FitResult,
    Stretch,
    fit_params,
    make_stretch,
    noise_scales,
    simulate,
)
from hrsg_identify.identifiability import (
    PRIOR_HALF_WIDTH,
    Covariance,
    Layout,
    Residuals,
    covariance,
    jacobian,
    select,
)
from hrsg_identify.plan import DEFAULT_BAND_C, BumpPlan, make_plan
from hrsg_identify.record import IdentifyError, Record, load_record
from hrsg_identify.valve import ValveFindings, valve_findings
from hrsg_plant_sim.model import ModelConfig, ModelParams

MIN_STRETCH_S = 600.0
MIN_FIT_S = 1800.0
HOLDOUT_SHARE = 0.25


@dataclass
class Validation:
    """x1 (and x2) RMSE on the held-back stretches: identified model against the base model."""

    samples: int
    rmse_x1_c: float
    rmse_x1_base_c: float
    rmse_x2_c: float | None = None
    rmse_x2_base_c: float | None = None


@dataclass
class Identification:
    """Everything the writer and the report need."""

    record: Record
    tags_file: str
    base: ModelConfig
    valve: ValveFindings
    fit_ranges: list[tuple[int, int]]
    validation_ranges: list[tuple[int, int]]
    dropped_short: list[tuple[int, int]]
    excitation: Excitation
    fit: FitResult
    not_identified: dict[str, str]
    validation: Validation
    simulated_x1: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    #: AR(1) Jacobian intervals of the fit of every excited coefficient (the interval a fit
    #: without the identifiability analysis reports), for comparison.
    old_ci95: dict[str, tuple[float, float]] = field(default_factory=dict)
    covariance: Covariance | None = None
    weak_directions: list[str] = field(default_factory=list)
    #: Per identified coefficient: its half-width with the x2 tag and with x1 alone.
    x2_value: dict[str, str] = field(default_factory=dict)
    block_s: float = 0.0
    plan: BumpPlan | None = None

    @property
    def params(self) -> ModelParams:
        return self.fit.params


def split_stretches(usable: np.ndarray, brk: np.ndarray, min_len: int
                    ) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """[i0, i1) runs of ``usable`` not crossing a break: (kept, dropped as shorter than min_len)."""
    runs: list[tuple[int, int]] = []
    start = None
    for i in range(usable.size):
        if start is not None and (not usable[i] or brk[i]):
            runs.append((start, i))
            start = None
        if usable[i] and start is None:
            start = i
    if start is not None:
        runs.append((start, usable.size))
    return ([r for r in runs if r[1] - r[0] >= min_len],
            [r for r in runs if r[1] - r[0] < min_len])


def holdout(runs: list[tuple[int, int]], share: float, min_len: int
            ) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """Split the runs at the sample where the last ``share`` of their samples begins."""
    total = sum(b - a for a, b in runs)
    target = total * (1.0 - share)
    fit, val, acc = [], [], 0
    for a, b in runs:
        if acc + (b - a) <= target:
            fit.append((a, b))
        elif acc >= target:
            val.append((a, b))
        else:
            cut = a + int(target - acc)
            fit.append((a, cut))
            val.append((cut, b))
        acc += b - a
    return ([r for r in fit if r[1] - r[0] >= min_len], [r for r in val if r[1] - r[0] >= min_len])


def _rmse(e: list[np.ndarray]) -> float:
    x = np.concatenate(e) if e else np.zeros(0)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan


def validate(rec: Record, p: ModelParams, base: ModelParams, stretches: Sequence[Stretch],
             substeps: int, burn: int) -> Validation:
    """Simulate the held-back stretches with ``p`` and ``base``; RMSE after the burn-in."""
    e1, e1b, e2, e2b = [], [], [], []
    for st in stretches:
        s1, s2 = simulate(p, st, rec.dt_s, substeps)
        b1, b2 = simulate(base, st, rec.dt_s, substeps)
        e1.append(st.x1[burn:] - s1[burn:])
        e1b.append(st.x1[burn:] - b1[burn:])
        if st.x2 is not None:
            e2.append(st.x2[burn:] - s2[burn:])
            e2b.append(st.x2[burn:] - b2[burn:])
    n = sum(max(0, st.n - burn) for st in stretches)
    return Validation(samples=n, rmse_x1_c=_rmse(e1), rmse_x1_base_c=_rmse(e1b),
                      rmse_x2_c=_rmse(e2) if e2 else None,
                      rmse_x2_base_c=_rmse(e2b) if e2b else None)


def _factors(p: ModelParams, base: ModelParams) -> np.ndarray:
    return np.array([getattr(p, k) / getattr(base, k) for k in PARAMS])


def _apply_covariance(result: FitResult, base: ModelParams, cov: Covariance) -> None:
    """Replace the fit's std / ci95 by the HAC + prior intervals of ``cov`` (value units)."""
    for i, k in enumerate(cov.free):
        b = abs(getattr(base, k))
        sd = math.sqrt(max(0.0, float(cov.cov[i, i]))) * b
        v = getattr(result.params, k)
        result.std[k] = sd
        result.ci95[k] = (v - cov.t95 * sd, v + cov.t95 * sd)
    with np.errstate(invalid="ignore", divide="ignore"):
        dg = np.sqrt(np.abs(np.diag(cov.cov)))
        result.corr = cov.cov / np.outer(dg, dg)


def tag_contribution(J: np.ndarray, res: Residuals, free: Sequence[str],
                     cov: Covariance) -> dict[str, str]:
    """What the x2 tag bought: each coefficient's half-width with it and with x1 rows alone."""
    x1_only = select(J, res, free, rows=res.x1_rows)
    out: dict[str, str] = {}
    c1 = covariance(J, res, x1_only.identified, rows=res.x1_rows) if x1_only.identified else None
    for k in free:
        alone = (f"+-{100 * c1.half_width(k):.1f} %" if c1 is not None and k in c1.free
                 else "not identifiable")
        out[k] = f"+-{100 * cov.half_width(k):.1f} % with it; x1 alone: {alone}"
    return out


def identify(csv_files: Sequence[str | Path], tags_file: str | Path, base: ModelConfig,
             window: str | None = None, band_c: float = DEFAULT_BAND_C) -> Identification:
    """Run the identification (module docstring). Raises IdentifyError or ConfigError."""
    tag_map = load_tag_map(tags_file)
    rec = load_record(csv_files, tag_map, window)
    vf = valve_findings(rec, base.valve.u_max_kg_s)
    min_len = int(round(MIN_STRETCH_S / rec.dt_s))
    runs, dropped = split_stretches(rec.valid & vf.healthy, rec.brk, min_len)
    fit_r, val_r = holdout(runs, HOLDOUT_SHARE, min_len)
    fit_s = sum(b - a for a, b in fit_r) * rec.dt_s
    span = rec.stretch(0, rec.n - 1)
    if fit_s < MIN_FIT_S or not val_r:
        raise IdentifyError(
            f"record too short: {sum(b - a for a, b in runs) * rec.dt_s:.0f} s usable (valid, "
            f"valve healthy, stretches >= {MIN_STRETCH_S:.0f} s) in {span}; need "
            f"{MIN_FIT_S:.0f} s to fit plus {HOLDOUT_SHARE:.0%} held back for validation; "
            "no plant.yaml written")
    exc = excitation(rec, fit_r, base.valve.u_max_kg_s)
    if not exc.any_excited:
        a, b = fit_r[0][0], fit_r[-1][1] - 1
        raise IdentifyError(f"no excitation over {rec.stretch(a, b)}: "
                            + "; ".join(f"{k}: {v}" for k, v in exc.reasons.items())
                            + "; no plant.yaml written")
    not_ident = {k: f"not identifiable from this record: {v}; held at the base value (prior: "
                    f"within +-{100 * PRIOR_HALF_WIDTH:.0f} %)" for k, v in exc.reasons.items()}
    stretches = [make_stretch(rec, a, b) for a, b in fit_r]
    candidates = [k for k in PARAMS if exc.excited[k]]
    substeps = base.substeps
    burn = int(round(BURN_IN_S / rec.dt_s))
    s1, s2, has_x2 = noise_scales(stretches)
    lay = Layout(s1=s1, s2=s2, has_x2=has_x2, burn=burn)
    first = fit_params(base.params, candidates, stretches, rec.dt_s, substeps)
    old_ci = dict(first.ci95)
    J, res = jacobian(base.params, _factors(first.params, base.params), stretches, rec.dt_s,
                      substeps, lay)
    verdict = select(J, res, candidates)
    free = list(verdict.identified)
    directions = list(verdict.directions)
    not_ident.update(verdict.reasons)
    result = first
    for _ in range(len(PARAMS)):
        if not free:
            raise IdentifyError("no coefficient determined over "
                                f"{rec.stretch(fit_r[0][0], fit_r[-1][1] - 1)}: "
                                + "; ".join(f"{k}: {v}" for k, v in not_ident.items())
                                + "; no plant.yaml written")
        if tuple(free) != result.free:
            result = fit_params(base.params, free, stretches, rec.dt_s, substeps)
            J, res = jacobian(base.params, _factors(result.params, base.params), stretches,
                              rec.dt_s, substeps, lay)
        again = select(J, res, free)
        if again.identified == tuple(free):
            break
        not_ident.update(again.reasons)
        directions += again.directions
        free = list(again.identified)
    cov = covariance(J, res, free)
    _apply_covariance(result, base.params, cov)
    x2_value = tag_contribution(J, res, free, cov) if has_x2 else {}
    fi = [PARAMS.index(k) for k in free]
    bread = J[:, fi].T @ J[:, fi]
    kappa = max(1.0, float(np.trace(cov.cov_data @ bread)) / len(fi))
    plan = make_plan(result.params, rec, fit_r, base, s1, s2 if has_x2 else None,
                     J, res, [k for k in PARAMS if k not in free], band_c, kappa)
    val = validate(rec, result.params, base.params, [make_stretch(rec, a, b) for a, b in val_r],
                   substeps, burn)
    sim = {(a, b): simulate(result.params, make_stretch(rec, a, b), rec.dt_s, substeps)[0]
           for a, b in fit_r + val_r}
    return Identification(record=rec, tags_file=str(tags_file), base=base, valve=vf,
                          fit_ranges=fit_r, validation_ranges=val_r, dropped_short=dropped,
                          excitation=exc, fit=result, not_identified=not_ident,
                          validation=val, simulated_x1=sim, old_ci95=old_ci,
                          covariance=cov, weak_directions=directions, x2_value=x2_value,
                          block_s=lay.block_len * rec.dt_s, plan=plan)
