"""Coverage of ``hrsg identify``'s 95 % intervals on seeded SYNTHETIC records.

::

    python -m hrsg_dev.identify_coverage [--records 50] [--workers 2]
        [--tag-sets alternate|both] [--out docs/results/identify.md]
        [--json docs/results/identify_coverage.jsonl]

Record i (seed :data:`SEED_BASE` + i) is drawn by :func:`draw_case`: length 2..6 h, K1, K2, K3
and m_in each x U(0.9, 1.1) of config/plant.yaml, x1 noise 0.05..0.2 degC, drift x0.5..2,
a spray step test in half the records, a sticking episode in half. Each record is identified
with the attemperator outlet tag (x1 and x2) and with x1 alone (``--tag-sets both``), or,
to halve the time, even records with x1 and x2 and odd ones with x1 alone (``alternate``,
the default). Per coefficient the
study counts how often it is reported identified, how often its 95 % interval holds the truth,
and, for the interval a fit of every excited coefficient would print without the
identifiability analysis (AR(1)-inflated Jacobian intervals), every miss and the verdict the
new method gives there. The table replaces the section between the markers in ``--out``
(appended if absent). Records run in a process pool of ``--workers``.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_bringup.tools.make_commissioning import CSV_NAME, true_model, write_dataset
from hrsg_identify.fit import PARAMS
from hrsg_identify.pipeline import identify
from hrsg_identify.record import IdentifyError
from hrsg_plant_sim.model import load_model_config

SEED_BASE = 5000
MARK_BEGIN = "<!-- identify_coverage:begin -->"
MARK_END = "<!-- identify_coverage:end -->"
TAG_SETS = ("x1, x2", "x1")


@dataclass(frozen=True)
class Case:
    """One synthetic record of the study."""

    index: int
    seed: int
    duration_s: float
    factors: dict[str, float]
    x1_noise_c: float
    drift_scale: float
    step_test: bool
    sticking: bool
    tag_sets: tuple[str, ...] = TAG_SETS


def draw_case(i: int, tag_mode: str = "alternate") -> Case:
    """The record of index ``i`` (deterministic); ``tag_mode`` ``both`` or ``alternate``."""
    rng = np.random.default_rng(np.random.SeedSequence([SEED_BASE, i]))
    dur = float(round(rng.uniform(2.0, 6.0) * 60.0) * 60.0)
    fac = {k: float(v) for k, v in zip(PARAMS, rng.uniform(0.9, 1.1, len(PARAMS)))}
    return Case(index=i, seed=SEED_BASE + i, duration_s=dur, factors=fac,
                x1_noise_c=float(rng.uniform(0.05, 0.2)), drift_scale=float(rng.uniform(0.5, 2.0)),
                step_test=bool(rng.random() < 0.5), sticking=bool(rng.random() < 0.5),
                tag_sets=TAG_SETS if tag_mode == "both" else (TAG_SETS[i % 2],))


def run_case(case: Case) -> dict[str, Any]:
    """Generate and identify one record with both tag sets; per coefficient the outcome."""
    base = load_model_config()
    truth = {k: float(getattr(true_model(base, case.factors).params, k)) for k in PARAMS}
    out: dict[str, Any] = {"case": asdict(case), "truth": truth, "runs": {}}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        write_dataset(work, seed=case.seed, duration_s=case.duration_s, factors=case.factors,
                      base=base, readme=False, sticking=case.sticking, step_test=case.step_test,
                      x1_noise_c=case.x1_noise_c, drift_scale=case.drift_scale)
        doc = yaml.safe_load((work / "dcs_tags.yaml").read_text())
        del doc["tags"]["TI-403"]
        (work / "x1_only.yaml").write_text(yaml.safe_dump(doc))
        for tags, name in (("x1, x2", "dcs_tags.yaml"), ("x1", "x1_only.yaml")):
            if tags not in case.tag_sets:
                continue
            try:
                ident = identify([work / CSV_NAME], work / name, base)
            except IdentifyError as exc:
                out["runs"][tags] = {"refused": str(exc)}
                continue
            coeffs = {}
            for k in PARAMS:
                c: dict[str, Any] = {"identified": k in ident.fit.free}
                if k in ident.fit.free:
                    c["ci95"] = list(ident.fit.ci95[k])
                    c["value"] = float(getattr(ident.params, k))
                else:
                    c["reason"] = ident.not_identified.get(k, "")
                if k in ident.old_ci95:
                    c["old_ci95"] = list(ident.old_ci95[k])
                coeffs[k] = c
            out["runs"][tags] = {"coefficients": coeffs}
    out["seconds"] = time.perf_counter() - t0
    return out


def _holds(ci: Sequence[float], v: float) -> bool:
    return float(ci[0]) <= v <= float(ci[1])


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per tag set and coefficient: counts, coverage, half-widths, old-method misses."""
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for tags in TAG_SETS:
        table[tags] = {}
        for k in PARAMS:
            s: dict[str, Any] = {"runs": 0, "identified": 0, "covered": 0, "half_widths": [],
                                 "misses": [], "old_n": 0, "old_covered": 0,
                                 "old_miss_flagged": 0, "old_miss_covered": 0,
                                 "old_miss_missed": 0}
            for res in results:
                run = res["runs"].get(tags, {})
                if "coefficients" not in run:
                    continue
                s["runs"] += 1
                c, v = run["coefficients"][k], res["truth"][k]
                if c["identified"]:
                    s["identified"] += 1
                    s["half_widths"].append((c["ci95"][1] - c["ci95"][0]) / 2.0 / v)
                    if _holds(c["ci95"], v):
                        s["covered"] += 1
                    else:
                        s["misses"].append((res["case"]["index"], c["ci95"], v))
                if "old_ci95" in c:
                    s["old_n"] += 1
                    if _holds(c["old_ci95"], v):
                        s["old_covered"] += 1
                    elif not c["identified"]:
                        s["old_miss_flagged"] += 1
                    elif _holds(c["ci95"], v):
                        s["old_miss_covered"] += 1
                    else:
                        s["old_miss_missed"] += 1
            table[tags][k] = s
    return table


def _pct(a: int, b: int) -> str:
    return f"{100.0 * a / b:.0f} %" if b else "—"


def report_lines(results: Sequence[dict[str, Any]], wall_s: float, workers: int,
                 tag_mode: str = "alternate") -> list[str]:
    """The markdown section (between the markers)."""
    n = len(results)
    table = summarize(results)
    cases = [r["case"] for r in results]
    durs = [c["duration_s"] / 3600.0 for c in cases]
    lines = [MARK_BEGIN, "## Coverage of the 95 % intervals (identifiability analysis)", "",
             f"**SYNTHETIC.** `python -m hrsg_dev.identify_coverage --records {n} "
             f"--workers {workers} --tag-sets {tag_mode}`: {n} seeded records "
             f"({min(durs):.1f}..{max(durs):.1f} h; "
             "K1, K2, K3, m_in each x U(0.9, 1.1); x1 noise 0.05..0.2 degC; drift x0.5..2; "
             f"spray step test in {sum(c['step_test'] for c in cases)}, sticking episode in "
             f"{sum(c['sticking'] for c in cases)}), "
             + ("each identified with x1 and x2 and with x1 alone"
                if tag_mode == "both" else
                "even records identified with x1 and x2, odd ones with x1 alone")
             + f"; {wall_s:.0f} s wall on {workers} worker(s) on a shared 2-core machine "
             f"({np.mean([r['seconds'] for r in results]):.0f} s wall per record).",
             "",
             "*identified*: records where the coefficient is reported identified; *coverage*: "
             "share of those whose 95 % interval holds the truth; *old*: the AR(1) Jacobian "
             "interval of the fit of every excited coefficient (no identifiability analysis); "
             "*old misses*: its intervals that miss the truth, split by what the new method "
             "reports there (flagged not identifiable / identified with an interval holding "
             "the truth / identified and missed).", "",
             "| tags | coefficient | identified | coverage | mean 95 % half-width | old: "
             "coverage | old misses: flagged / covered / missed |",
             "|---|---|---|---|---|---|---|"]
    for tags in TAG_SETS:
        for k in PARAMS:
            s = table[tags][k]
            hw = f"{100 * np.mean(s['half_widths']):.2f} %" if s["half_widths"] else "—"
            old_miss = s["old_n"] - s["old_covered"]
            lines.append(
                f"| {tags} | `{k}` | {s['identified']}/{s['runs']} | "
                f"{_pct(s['covered'], s['identified'])} ({s['covered']}/{s['identified']}) | "
                f"{hw} | {_pct(s['old_covered'], s['old_n'])} ({s['old_covered']}/{s['old_n']})"
                f" | {old_miss}: {s['old_miss_flagged']} / {s['old_miss_covered']} / "
                f"{s['old_miss_missed']} |")
    pooled_id = sum(table[t][k]["identified"] for t in TAG_SETS for k in PARAMS)
    pooled_cov = sum(table[t][k]["covered"] for t in TAG_SETS for k in PARAMS)
    lines += ["", f"Pooled over coefficients and tag sets: {pooled_cov}/{pooled_id} identified "
              f"intervals hold the truth ({_pct(pooled_cov, pooled_id)}).", ""]
    misses = [(t, k, m) for t in TAG_SETS for k in PARAMS for m in table[t][k]["misses"]]
    if misses:
        lines += ["Every miss of an identified interval (record, tags, coefficient, interval / "
                  "truth):", ""]
        lines += [f"- record {m[0]}, {t}, `{k}`: [{m[1][0] / m[2]:.4f}, {m[1][1] / m[2]:.4f}] "
                  "x truth" for t, k, m in misses]
        lines.append("")
    refused = [(r["case"]["index"], t, r["runs"][t]["refused"]) for r in results for t in TAG_SETS
               if "refused" in r["runs"].get(t, {})]
    if refused:
        lines += ["Refused records: " + "; ".join(f"{i} ({t}): {m.split(';')[0]}"
                                                  for i, t, m in refused) + ".", ""]
    return lines + [MARK_END]


def write_section(path: Path, lines: Sequence[str]) -> None:
    """Replace the marked section of ``path`` (append it if absent)."""
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    block = "\n".join(lines)
    if MARK_BEGIN in text and MARK_END in text:
        a, b = text.index(MARK_BEGIN), text.index(MARK_END) + len(MARK_END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip("\n") + ("\n\n" if text else "") + block + "\n"
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def run_study(n: int, workers: int, tag_mode: str = "alternate",
              progress: Path | None = None) -> tuple[list[dict[str, Any]], float]:
    """Run records 0..n-1; (results in index order, wall seconds). Each finished record is
    appended to ``progress`` (JSON lines) as it arrives."""
    t0 = time.perf_counter()
    cases = [draw_case(i, tag_mode) for i in range(n)]
    results: list[dict[str, Any]] = []

    def keep(res: dict[str, Any]) -> None:
        results.append(res)
        if progress is not None:
            with progress.open("a", encoding="utf-8") as f:
                f.write(json.dumps(res) + "\n")

    if workers <= 1:
        for c in cases:
            keep(run_case(c))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(run_case, c) for c in cases]):
                keep(fut.result())
    results.sort(key=lambda r: int(r["case"]["index"]))
    return results, time.perf_counter() - t0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="identify_coverage", description=__doc__.splitlines()[0])
    p.add_argument("--records", type=int, default=50, help="number of records (1..500)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (1..8)")
    p.add_argument("--out", type=Path, default=Path("docs/results/identify.md"))
    p.add_argument("--tag-sets", choices=("alternate", "both"), default="alternate",
                   help="identify each record with both tag sets, or alternate them")
    p.add_argument("--json", type=Path, default=None,
                   help="write each record's raw result here as it finishes (JSON lines)")
    a = p.parse_args(argv)
    if not 1 <= a.records <= 500:
        print("identify_coverage: --records must be in 1..500", file=sys.stderr)
        return 2
    if not 1 <= a.workers <= 8:
        print("identify_coverage: --workers must be in 1..8", file=sys.stderr)
        return 2
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text("", encoding="utf-8")
    results, wall = run_study(a.records, a.workers, a.tag_sets, a.json)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    write_section(a.out, report_lines(results, wall, a.workers, a.tag_sets))
    print(f"wrote {a.out} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
