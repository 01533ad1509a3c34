"""The summary of a campaign: distributions, worst cases, robustness map, verdict.

Written into the campaign directory by :func:`write_summary`:

* ``summary.json`` — per variant: runs, failed, and for :data:`SUMMARY_METRICS` the mean and
  the 5/50/95/99 % quantiles and extremes over the runs that finished; the worst cases (largest
  ``max_abs_err_c``) and the failed runs, each with its ``hrsg sim`` reproduce command; the
  robustness map; the verdict per limit and overall;
* ``summary.md`` — the same as tables ("synthetic data" header);
* ``hist_<metric>.png`` per summary metric and ``map_<variant>.png`` (with ``plots``).

Robustness map: the ``map`` of the spec (``x``, optional ``y``: variables; ``metric``; ``bins``):
a grid variable keeps its own values as cells, a drawn one is cut into ``bins`` equal-width bins
over its drawn range; each cell shows the MAX of the metric over its finished runs and counts
its failed runs. Verdict: a limit holds for a variant when the fraction of its runs that
finished AND meet the bound is at least ``fraction``; PASS when every limit holds.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_sweep.spec import Limit, SweepSpec
from hrsg_sweep.store import ResultStore, write_json
from hrsg_sweep.work import STATUS_OK

SUMMARY_METRICS: tuple[tuple[str, str], ...] = (("iae_c_s", "IAE, degC*s"),
                                                ("max_abs_err_c", "max error, degC"),
                                                ("frac_within_1c", "within +-1 degC"),
                                                ("valve_reversals_per_h", "reversals/h"),
                                                ("valve_strokes_per_h", "strokes/h"))
QUANTILES = (0.05, 0.5, 0.95, 0.99)
WORST_METRIC = "max_abs_err_c"


def distribution(values: Sequence[float]) -> dict[str, Any]:
    """Count, mean, min, quantiles, max of the finite ``values`` (None where there are none)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "min": None, "max": None,
                **{f"p{round(q * 100)}": None for q in QUANTILES}}
    return {"n": int(x.size), "mean": float(x.mean()), "min": float(x.min()),
            "max": float(x.max()),
            **{f"p{round(q * 100)}": float(np.quantile(x, q)) for q in QUANTILES}}


def _value(row: Mapping[str, Any], name: str) -> float:
    return float(json.loads(row["values"])[name])


def _meets(row: Mapping[str, Any], limit: Limit) -> bool:
    v = row.get(limit.metric)
    if row["status"] != STATUS_OK or v is None or not math.isfinite(v):
        return False
    return v <= limit.bound if limit.upper else v >= limit.bound


def verdict(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Each limit x variant: runs, runs meeting it, the fraction, pass; ``pass`` overall."""
    checks = []
    for lim in spec.limits:
        for name in lim.variants:
            mine = [r for r in rows if r["variant"] == name]
            met = sum(1 for r in mine if _meets(r, lim))
            frac = met / len(mine) if mine else 0.0
            checks.append({"limit": lim.text(), "variant": name, "runs": len(mine), "met": met,
                           "fraction": frac, "pass": bool(mine) and frac >= lim.fraction})
    return {"checks": checks, "pass": all(c["pass"] for c in checks),
            "limits_given": bool(spec.limits)}


def _axis(spec: SweepSpec, name: str, values: np.ndarray,
          bins: int) -> tuple[list[str], np.ndarray]:
    """Cell labels and the cell index of each value along one axis of the map."""
    var = next(v for v in spec.variables if v.name == name)
    if var.kind in ("grid", "choice"):
        levels = sorted(var.params)
        return [f"{x:g}" for x in levels], np.searchsorted(levels, values)
    lo, hi = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    return [f"{edges[i]:.4g}..{edges[i + 1]:.4g}" for i in range(bins)], idx


def robustness_map(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per variant, the max of the map's metric per (y, x) cell (module docstring)."""
    m = spec.map_spec
    if "x" not in m:
        return {}
    metric, bins = m["metric"], int(m["bins"])
    xv = np.asarray([_value(r, m["x"]) for r in rows])
    xl, xi = _axis(spec, m["x"], xv, bins)
    if "y" in m:
        yv = np.asarray([_value(r, m["y"]) for r in rows])
        yl, yi = _axis(spec, m["y"], yv, bins)
    else:
        yl, yi = [""], np.zeros(len(rows), dtype=int)
    out: dict[str, Any] = {"x": m["x"], "y": m.get("y"), "metric": metric, "stat": "max",
                           "x_cells": xl, "y_cells": yl, "variants": {}}
    for variant in spec.variants:
        grid: list[list[float | None]] = [[None] * len(xl) for _ in yl]
        fails = [[0] * len(xl) for _ in yl]
        for r, a, b in zip(rows, xi, yi):
            if r["variant"] != variant.name:
                continue
            v = r.get(metric)
            if r["status"] != STATUS_OK or v is None or not math.isfinite(v):
                fails[b][a] += 1
                continue
            cur = grid[b][a]
            grid[b][a] = v if cur is None else max(cur, v)
        out["variants"][variant.name] = {"max": grid, "failed": fails}
    return out


def summarise(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary document (module docstring) of the stored ``rows``."""
    per: dict[str, Any] = {}
    for variant in spec.variants:
        mine = [r for r in rows if r["variant"] == variant.name]
        ok = [r for r in mine if r["status"] == STATUS_OK]
        worst = sorted(ok, key=lambda r: -r[WORST_METRIC] if math.isfinite(r[WORST_METRIC])
                       else math.inf)[:spec.worst]
        per[variant.name] = {
            "controller": variant.controller, "formulation": variant.formulation,
            "runs": len(mine), "failed": len(mine) - len(ok),
            "metrics": {k: distribution([r[k] for r in ok]) for k, _ in SUMMARY_METRICS},
            "worst": [_case(r) for r in worst],
            "failed_runs": [_case(r) for r in mine if r["status"] != STATUS_OK][:20]}
    return {"data": "synthetic (hrsg_plant_sim in-process harness)", "campaign": spec.name,
            "spec": spec.source, "scenario": spec.scenario, "runs": len(rows),
            "expected_runs": spec.n_runs, "master_seed": spec.master_seed,
            "variants": per, "map": robustness_map(spec, rows), "verdict": verdict(spec, rows)}


def _case(r: Mapping[str, Any]) -> dict[str, Any]:
    return {"run_id": r["run_id"], "values": json.loads(r["values"]), "seed": r["seed"],
            **{k: r[k] for k, _ in SUMMARY_METRICS}, "error": r["error"] or None,
            "reproduce": r["reproduce"]}


def _f(v: Any, d: int = 4) -> str:
    return "-" if v is None else (f"{v:.{d}g}" if isinstance(v, float) else str(v))


def render_markdown(doc: Mapping[str, Any]) -> str:
    """summary.md from the summary document."""
    v = doc["verdict"]
    head = "PASS" if v["pass"] else "FAIL"
    lines = [f"# Campaign {doc['campaign']} — synthetic data", "",
             f"Simulator runs only (in-process harness, {doc['scenario']}); none of these numbers "
             f"is plant data. {doc['runs']} of {doc['expected_runs']} runs stored, master seed "
             f"{doc['master_seed']}.", "",
             f"**Verdict: {head if v['limits_given'] else 'no limits given'}**", ""]
    if v["checks"]:
        lines += ["| limit | variant | runs | met | fraction | result |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {c['limit']} | {c['variant']} | {c['runs']} | {c['met']} | "
                  f"{100 * c['fraction']:.1f} % | {'pass' if c['pass'] else 'FAIL'} |"
                  for c in v["checks"]]
        lines.append("")
    lines += ["## Distributions", "",
              "| variant | metric | n | mean | p5 | p50 | p95 | p99 | max |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, p in doc["variants"].items():
        for key, label in SUMMARY_METRICS:
            d = p["metrics"][key]
            lines.append(f"| {name} | {label} | {d['n']} | {_f(d['mean'])} | {_f(d['p5'])} | "
                         f"{_f(d['p50'])} | {_f(d['p95'])} | {_f(d['p99'])} | {_f(d['max'])} |")
    lines += ["", "## Worst cases (largest max error) and failed runs", ""]
    for name, p in doc["variants"].items():
        lines.append(f"### {name} ({p['runs']} runs, {p['failed']} failed)")
        lines.append("")
        for c in p["worst"] + p["failed_runs"]:
            what = (f"FAILED: {c['error']}" if c["error"] else
                    f"max error {_f(c['max_abs_err_c'])} degC, IAE {_f(c['iae_c_s'])}")
            lines += [f"- run {c['run_id']} {c['values']}: {what}", f"  `{c['reproduce']}`"]
        lines.append("")
    m = doc["map"]
    if m:
        lines += [f"## Robustness map: max {m['metric']} over {m['x']}"
                  + (f" x {m['y']}" if m["y"] else ""), ""]
        for name, cells in m["variants"].items():
            lines += [f"{name} (rows {m['y'] or '-'}, columns {m['x']}; +nF = failed runs)", "",
                      "| | " + " | ".join(m["x_cells"]) + " |",
                      "|---|" + "---|" * len(m["x_cells"])]
            for yl, row, frow in zip(m["y_cells"], cells["max"], cells["failed"]):
                lines.append(f"| {yl} | " + " | ".join(
                    _f(v) + (f" +{nf}F" if nf else "") for v, nf in zip(row, frow)) + " |")
            lines.append("")
    return "\n".join(lines) + "\n"


def plot_summary(doc: Mapping[str, Any], rows: Sequence[Mapping[str, Any]],
                 out: Path) -> list[Path]:
    """Histograms per summary metric (variants overlaid) and one map heat map per variant."""
    import matplotlib  # lazy: matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib

    paths: list[Path] = []
    for key, label in SUMMARY_METRICS:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for name in doc["variants"]:
            x = [r[key] for r in rows if r["variant"] == name and r["status"] == STATUS_OK
                 and math.isfinite(r[key])]
            if x:
                ax.hist(x, bins=30, alpha=0.5, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.set_title(f"{doc['campaign']}: {label} (synthetic data)", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out / f"hist_{key}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    m = doc["map"]
    for name, cells in (m["variants"].items() if m else ()):
        data = np.array([[np.nan if v is None else v for v in row] for row in cells["max"]])
        fig, ax = plt.subplots(figsize=(6, 4))
        im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(m["x_cells"])), m["x_cells"], rotation=30, fontsize=7)
        ax.set_yticks(range(len(m["y_cells"])), m["y_cells"], fontsize=7)
        ax.set_xlabel(m["x"])
        ax.set_ylabel(m["y"] or "")
        fig.colorbar(im, ax=ax, label=f"max {m['metric']}")
        ax.set_title(f"{doc['campaign']} {name}: robustness map (synthetic data)", fontsize=9)
        fig.tight_layout()
        paths.append(out / f"map_{name.replace('/', '_')}.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths


def write_summary(spec: SweepSpec, store: ResultStore, *, plots: bool = True) -> dict[str, Any]:
    """summary.json, summary.md (and the figures) into the store's directory; returns the doc."""
    rows = store.read().to_pylist()
    doc = summarise(spec, rows)
    write_json(store.root / "summary.json", doc)
    (store.root / "summary.md").write_text(render_markdown(doc))
    if plots:
        plot_summary(doc, rows, store.root)
    return doc
