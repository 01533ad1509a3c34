"""``hrsg identify`` end to end, without writing: record -> stretches -> fit -> validation.

Usable samples are valid (every required signal) and valve-healthy
(:mod:`hrsg_identify.valve`); they form stretches between breaks, stretches shorter than
:data:`MIN_STRETCH_S` are dropped. The last :data:`HOLDOUT_SHARE` of the usable samples is held
back for validation; the fit uses the rest and needs :data:`MIN_FIT_S` of it. Coefficients the
record does not excite, or whose interval stays wider than the limit of
:mod:`hrsg_identify.excitation`, are not identified: they keep the base value and the reason
is reported. Raises :class:`~hrsg_identify.record.IdentifyError` (nothing to write) when the
record is too short, holds no excitation, or no coefficient is determined.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrsg_identify.excitation import MAX_CI_HALF_WIDTH, Excitation, excitation
from hrsg_identify.fit import (
    BURN_IN_S,
    PARAMS,
    FitResult,
    Stretch,
    fit_params,
    make_stretch,
    simulate,
)
from hrsg_identify.record import IdentifyError, Record, load_record
from hrsg_identify.valve import ValveFindings, valve_findings
from hrsg_plant_sim.model import ModelConfig, ModelParams
from hrsg_replay.dcs_tags import load_tag_map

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


def identify(csv_files: Sequence[str | Path], tags_file: str | Path, base: ModelConfig,
             window: str | None = None) -> Identification:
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
    not_ident = dict(exc.reasons)
    stretches = [make_stretch(rec, a, b) for a, b in fit_r]
    free = [k for k in PARAMS if exc.excited[k]]
    substeps = base.substeps
    result = fit_params(base.params, free, stretches, rec.dt_s, substeps)
    loose = {k: (result.ci95[k][1] - result.ci95[k][0]) / 2.0 / abs(getattr(result.params, k))
             for k in free if getattr(result.params, k) != 0.0}
    wide = [k for k in free if loose.get(k, math.inf) > MAX_CI_HALF_WIDTH]
    if wide:
        for k in wide:
            not_ident[k] = (f"excited, but the record hardly constrains it: 95 % interval "
                            f"+-{100 * loose.get(k, math.inf):.0f} % of the value (limit "
                            f"+-{100 * MAX_CI_HALF_WIDTH:.0f} %)")
        free = [k for k in free if k not in wide]
        if not free:
            raise IdentifyError("no coefficient determined over "
                                f"{rec.stretch(fit_r[0][0], fit_r[-1][1] - 1)}: "
                                + "; ".join(f"{k}: {v}" for k, v in not_ident.items())
                                + "; no plant.yaml written")
        result = fit_params(base.params, free, stretches, rec.dt_s, substeps)
    burn = int(round(BURN_IN_S / rec.dt_s))
    val = validate(rec, result.params, base.params, [make_stretch(rec, a, b) for a, b in val_r],
                   substeps, burn)
    sim = {(a, b): simulate(result.params, make_stretch(rec, a, b), rec.dt_s, substeps)[0]
           for a, b in fit_r + val_r}
    return Identification(record=rec, tags_file=str(tags_file), base=base, valve=vf,
                          fit_ranges=fit_r, validation_ranges=val_r, dropped_short=dropped,
                          excitation=exc, fit=result, not_identified=not_ident,
                          validation=val, simulated_x1=sim)
