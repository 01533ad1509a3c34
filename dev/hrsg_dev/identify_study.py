"""Measure ``hrsg identify`` on SYNTHETIC records from plants with known coefficients.

::

    python -m hrsg_dev.identify_study [--out docs/results/identify.md] [--seeds 4]

Writes a markdown report with three measurements (all data synthetic, from the commissioning
generator :mod:`hrsg_bringup.tools.make_commissioning`):

1. coefficient error and 95 %-interval coverage over seeds and +-10 % mismatch patterns, with
   and without the attemperator outlet tag (x1 only);
2. what record length is needed (the generator's moves compressed into shorter records);
3. the mismatch scenario (config/scenarios/mismatch_2pct.yaml, and the same with +-10 %)
   closed loop (``smc``) with the shipped model, with the model identified from a commissioning
   record of the true plant, and with the true (matched) model.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_bringup.tools.make_commissioning import CSV_NAME, true_model, write_dataset
from hrsg_dev.identify_coverage import MARK_BEGIN, MARK_END
from hrsg_harness.closed_loop import run_closed_loop
from hrsg_identify.fit import PARAMS
from hrsg_identify.pipeline import Identification, identify
from hrsg_identify.record import IdentifyError
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.scenario import load_scenario

PATTERNS: dict[str, dict[str, float]] = {
    "all +10 %": {"K1": 1.1, "K2": 1.1, "K3": 1.1, "m_in_kg": 1.1},
    "all -10 %": {"K1": 0.9, "K2": 0.9, "K3": 0.9, "m_in_kg": 0.9},
    "+ - + -": {"K1": 1.1, "K2": 0.9, "K3": 1.1, "m_in_kg": 0.9},
    "- + - +": {"K1": 0.9, "K2": 1.1, "K3": 0.9, "m_in_kg": 1.1},
}
LENGTHS_S = (2400.0, 3600.0, 5400.0, 7200.0, 10800.0)
RECORD_S = 10800.0
MISMATCH_SCENARIO = "mismatch_2pct"
SCENARIO_CASES: dict[str, dict[str, float]] = {
    "mismatch_2pct (K1 x1.02)": {"K1": 1.02},
    "mismatch_2pct with K1 x1.10, K2 x0.90, K3 x1.10": {"K1": 1.1, "K2": 0.9, "K3": 1.1},
}


def run_one(work: Path, base: ModelConfig, factors: Mapping[str, float], seed: int,
            duration_s: float, with_x2: bool) -> tuple[Identification | None, str]:
    """Generate a record, identify it; (result, "") or (None, refusal message)."""
    write_dataset(work, seed=seed, duration_s=duration_s, factors=factors, base=base,
                  readme=False)
    tags = work / "dcs_tags.yaml"
    if not with_x2:
        doc = yaml.safe_load(tags.read_text())
        del doc["tags"]["TI-403"]
        tags = work / "dcs_tags_x1_only.yaml"
        tags.write_text(yaml.safe_dump(doc))
    try:
        return identify([work / CSV_NAME], tags, base), ""
    except IdentifyError as exc:
        return None, str(exc)


def _truth(base: ModelConfig, factors: Mapping[str, float]) -> dict[str, float]:
    p = true_model(base, factors).params
    return {k: float(getattr(p, k)) for k in PARAMS}


def coverage_section(work: Path, base: ModelConfig, seeds: Sequence[int]) -> list[str]:
    lines = ["## 1. Coefficient error and interval coverage", "",
             f"{len(PATTERNS)} mismatch patterns (factors vs config/plant.yaml) x {len(seeds)} "
             f"seeds (100 p + 1..{len(seeds)} for pattern p = 1..{len(PATTERNS)}: no noise "
             f"realisation is shared), {RECORD_S / 3600:.0f}-h records (generator defaults: "
             "load moves, one spray step, one sticking episode, x1 noise 0.1 degC, drift as in "
             "the scenarios). Error = "
             "|identified - true| / true; coverage = share of runs whose 95 % interval holds the "
             "true value; n = identified runs / runs.", ""]
    for with_x2 in (True, False):
        errs: dict[str, list[float]] = {k: [] for k in PARAMS}
        cover: dict[str, list[bool]] = {k: [] for k in PARAMS}
        width: dict[str, list[float]] = {k: [] for k in PARAMS}
        runs = 0
        for i, fac in enumerate(PATTERNS.values()):
            truth = _truth(base, fac)
            for seed in seeds:
                ident, _ = run_one(work, base, fac, 100 * (i + 1) + seed, RECORD_S, with_x2)
                runs += 1
                if ident is None:
                    continue
                for k in ident.fit.free:
                    v = getattr(ident.params, k)
                    lo, hi = ident.fit.ci95[k]
                    errs[k].append(abs(v - truth[k]) / truth[k])
                    cover[k].append(lo <= truth[k] <= hi)
                    width[k].append((hi - lo) / 2.0 / abs(v))
        lines += [f"**{'x1 and x2 (attemperator outlet tag)' if with_x2 else 'x1 only'}**", "",
                  "| coefficient | n | mean error | max error | mean 95 % half-width | coverage |",
                  "|---|---|---|---|---|---|"]
        for k in PARAMS:
            e = np.asarray(errs[k])
            if e.size == 0:
                lines.append(f"| `{k}` | 0/{runs} | — | — | — | — |")
                continue
            lines.append(f"| `{k}` | {e.size}/{runs} | {100 * e.mean():.2f} % | "
                         f"{100 * e.max():.2f} % | {100 * np.mean(width[k]):.2f} % | "
                         f"{100 * np.mean(cover[k]):.0f} % |")
        lines.append("")
    return lines


def length_section(work: Path, base: ModelConfig, seeds: Sequence[int]) -> list[str]:
    fac = PATTERNS["+ - + -"]
    truth = _truth(base, fac)
    lines = ["## 2. Record length", "",
             "Pattern `+ - + -`; the same moves compressed into shorter records. Cell: mean "
             "error / mean 95 % half-width of the identified runs, or why not identified.", "",
             "| record | tags | " + " | ".join(f"`{k}`" for k in PARAMS) + " |",
             "|---|---|" + "---|" * len(PARAMS)]
    for dur in LENGTHS_S:
        for with_x2 in (True, False):
            cells: dict[str, list[tuple[float, float]]] = {k: [] for k in PARAMS}
            why: dict[str, str] = {}
            for seed in seeds:
                ident, msg = run_one(work, base, fac, seed, dur, with_x2)
                if ident is None:
                    why = {k: "refused: " + msg.split(":")[0] for k in PARAMS}
                    continue
                for k in PARAMS:
                    if k in ident.fit.free:
                        v = getattr(ident.params, k)
                        lo, hi = ident.fit.ci95[k]
                        cells[k].append((abs(v - truth[k]) / truth[k], (hi - lo) / 2 / abs(v)))
                    else:
                        why.setdefault(k, "not identified: "
                                       + ident.not_identified.get(k, "")[:40] + "...")
            row = []
            for k in PARAMS:
                if cells[k]:
                    e, w = np.mean([c[0] for c in cells[k]]), np.mean([c[1] for c in cells[k]])
                    row.append(f"{100 * e:.2f} % / {100 * w:.2f} % ({len(cells[k])}/{len(seeds)})")
                else:
                    row.append(why.get(k, "—"))
            lines.append(f"| {dur / 60:.0f} min | {'x1, x2' if with_x2 else 'x1'} | "
                         + " | ".join(row) + " |")
    return lines + [""]


def _metrics_row(label: str, m: Mapping[str, Any]) -> str:
    def f(key: str, fmt: str) -> str:
        v = m.get(key)
        return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    return (f"| {label} | {f('phi_rmse', '.4f')} | {f('x2_rmse_c', '.3f')} | "
            f"{f('iae_c_s', '.1f')} | {f('max_abs_err_c', '.3f')} |")


def scenario_section(work: Path, base: ModelConfig) -> list[str]:
    lines = ["## 3. Mismatch scenarios re-run with the identified model", "",
             f"config/scenarios/{MISMATCH_SCENARIO}.yaml (phi 0 -> 0.5, inlet ramp), controller "
             "`smc`, formulation `default`. *shipped*: observer, PINN and controller use "
             "config/plant.yaml, the plant the mismatched coefficients; *identified*: they use "
             "the model identified from a 3-h commissioning record (seed 1, x1 and x2) of the "
             "true plant, the plant keeps its true K1..K3 (its m_in is the identified one: the "
             "scenario format scales K1..K3 only); *matched*: they use the true model.", ""]
    for label, fac in SCENARIO_CASES.items():
        ident, msg = run_one(work, base, fac, 1, RECORD_S, True)
        lines += [f"**{label}**", ""]
        if ident is None:
            lines += [f"identification refused: {msg}", ""]
            continue
        true_p = true_model(base, fac).params
        idp = ident.params
        mm = {k: float(fac.get(k, 1.0)) for k in ("K1", "K2", "K3")}
        over_ship = [f"plant_mismatch.{k}={v!r}" for k, v in mm.items()]
        over_id = [f"plant_mismatch.{k}={getattr(true_p, k) / getattr(idp, k)!r}"
                   for k in ("K1", "K2", "K3")]
        over_match = [f"plant_mismatch.{k}=1.0" for k in ("K1", "K2", "K3")]
        runs = [
            ("shipped model", base, over_ship),
            ("identified model", replace(base, params=idp), over_id),
            ("matched (true) model", true_model(base, fac), over_match),
        ]
        lines += ["| model used by observer/PINN/controller | phi RMSE | x2 RMSE, degC | "
                  "IAE, degC*s | max error, degC |", "|---|---|---|---|---|"]
        for name, mc, over in runs:
            res = run_closed_loop(load_scenario(MISMATCH_SCENARIO, over), "smc", model_cfg=mc)
            lines.append(_metrics_row(name, res.metrics))
        lines += ["", "identified / true: " + ", ".join(
            f"{k} {getattr(idp, k) / getattr(true_p, k):.4f}" for k in PARAMS) + "", ""]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="identify_study", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/results/identify.md"))
    p.add_argument("--seeds", type=int, default=4, help="seeds per pattern (default 4)")
    a = p.parse_args(argv)
    if not 1 <= a.seeds <= 50:
        print("identify_study: --seeds must be in 1..50", file=sys.stderr)
        return 2
    base = load_model_config()
    seeds = list(range(1, a.seeds + 1))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        body = (coverage_section(work, base, seeds) + length_section(work, base, seeds[:3])
                + scenario_section(work, base))
    head = ["# `hrsg identify` measured on synthetic records", "",
            "**All data here is SYNTHETIC** (the hrsg-ftc simulator; no plant data). Generated "
            f"by `python -m hrsg_dev.identify_study --seeds {a.seeds}` in "
            f"{time.perf_counter() - t0:.0f} s. Method and limits: docs/identify.md.", ""]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    old = a.out.read_text(encoding="utf-8") if a.out.exists() else ""
    keep = []
    if MARK_BEGIN in old and MARK_END in old:    # the coverage study's section stays
        keep = ["", old[old.index(MARK_BEGIN):old.index(MARK_END) + len(MARK_END)]]
    a.out.write_text("\n".join(head + body + keep) + "\n", encoding="utf-8")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
