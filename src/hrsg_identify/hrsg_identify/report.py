"""The identification report: ``identify.md``, ``identify_fit.png``, ``identify.json``.

The plot shows measured and simulated x1 over every stretch (the held-back part shaded) and
the residuals; the markdown gives the coefficients with their 95 % intervals against the base
values, what the record cannot determine and why, the valve findings and the validation.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hrsg_identify.fit import PARAMS
from hrsg_identify.identifiability import IDENT_HALF_WIDTH, PRIOR_HALF_WIDTH
from hrsg_identify.pipeline import Identification
from hrsg_identify.plan import plan_lines

PLOT_NAME = "identify_fit.png"
REPORT_NAME = "identify.md"
JSON_NAME = "identify.json"


def summary_dict(ident: Identification) -> dict[str, Any]:
    """The numbers of the report (identify.json)."""
    fit, val, exc = ident.fit, ident.validation, ident.excitation
    coeffs: dict[str, Any] = {}
    for k in PARAMS:
        entry: dict[str, Any] = {"value": getattr(ident.params, k),
                                 "base": getattr(ident.base.params, k),
                                 "identified": k in fit.free}
        if k in fit.free:
            entry.update(std=fit.std[k], ci95=list(fit.ci95[k]), verdict="identified")
            if k in ident.x2_value:
                entry["x2_tag"] = ident.x2_value[k]
        else:
            entry.update(verdict="not identifiable from this record",
                         reason=ident.not_identified.get(k, ""),
                         prior=[getattr(ident.base.params, k) * (1 - PRIOR_HALF_WIDTH),
                                getattr(ident.base.params, k) * (1 + PRIOR_HALF_WIDTH)])
        coeffs[k] = entry
    return {
        "files": ident.record.files, "tags": ident.tags_file, "window": ident.record.window,
        "coefficients": coeffs,
        "identifiability": {"threshold_half_width": IDENT_HALF_WIDTH,
                            "prior_half_width": PRIOR_HALF_WIDTH,
                            "weak_directions": ident.weak_directions,
                            "block_s": ident.block_s,
                            "blocks": ident.covariance.n_blocks if ident.covariance else 0,
                            "t95": ident.covariance.t95 if ident.covariance else None},
        "test_plan": ident.plan.as_dict() if ident.plan is not None else None,
        "fit": {"rmse_x1_c": fit.rmse_x1_c, "rmse_x2_c": fit.rmse_x2_c, "rho_x1": fit.rho_x1,
                "residuals": fit.n_residuals, "nfev": fit.nfev,
                "stretches": [list(map(int, r)) for r in ident.fit_ranges]},
        "validation": {"samples": val.samples, "rmse_x1_c": val.rmse_x1_c,
                       "rmse_x1_base_c": val.rmse_x1_base_c, "rmse_x2_c": val.rmse_x2_c,
                       "rmse_x2_base_c": val.rmse_x2_base_c,
                       "stretches": [list(map(int, r)) for r in ident.validation_ranges]},
        "excitation": {"load_span": exc.load_span, "spray_move_kg_s": exc.spray_move_kg_s,
                       "spray_step_kg_s": exc.spray_step_kg_s, "d4_rate_c_s": exc.d4_rate_c_s,
                       "d4_move_c": exc.d4_move_c, "has_x2": exc.has_x2},
        "valve": {"summary": ident.valve.summary, "rate_limit_kg_s2": ident.valve.rate_limit_kg_s2,
                  "max_rate_kg_s2": ident.valve.max_rate_kg_s2,
                  "command_range_kg_s": list(ident.valve.command_range_kg_s)},
    }


def plot_fit(ident: Identification, path: Path) -> None:
    """Measured vs simulated x1 and the residuals over the stretches."""
    import matplotlib  # lazy: matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib

    rec = ident.record
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True,
                                   gridspec_kw={"height_ratios": [2, 1]})
    first = True
    for (a, b), sim in ident.simulated_x1.items():
        t = rec.t_s[a:b] / 3600.0
        ax1.plot(t, rec.x1_c[a:b], color="0.6", lw=0.6, label="x1 measured" if first else None)
        ax1.plot(t, sim, color="C0", lw=1.0, label="x1 simulated (identified)" if first else None)
        ax2.plot(t, rec.x1_c[a:b] - sim, color="C3", lw=0.5)
        first = False
    for a, b in ident.validation_ranges:
        for ax in (ax1, ax2):
            ax.axvspan(rec.t_s[a] / 3600.0, rec.t_s[b - 1] / 3600.0, color="C2", alpha=0.12,
                       label="held back (validation)" if ax is ax1 and (a, b) ==
                       ident.validation_ranges[0] else None)
    ax1.set_ylabel("x1, degC")
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(f"hrsg identify: {', '.join(Path(f).name for f in rec.files)}", fontsize=9)
    ax2.set_ylabel("measured - simulated, degC")
    ax2.set_xlabel("time from record start, h")
    ax2.axhline(0.0, color="k", lw=0.5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _coefficient_table(ident: Identification) -> list[str]:
    rows = ["| coefficient | verdict | value | 95 % interval | base | value / base |",
            "|---|---|---|---|---|---|"]
    for k in PARAMS:
        v, b = getattr(ident.params, k), getattr(ident.base.params, k)
        ratio = f"{v / b:.4f}" if b else "—"
        if k in ident.fit.free:
            lo, hi = ident.fit.ci95[k]
            rows.append(f"| `{k}` | identified | {v:.6g} | [{lo:.6g}, {hi:.6g}] | {b:.6g} | "
                        f"{ratio} |")
        else:
            rows.append(f"| `{k}` | **not identifiable from this record** | {b:.6g} (base) | "
                        f"prior only: [{b * (1 - PRIOR_HALF_WIDTH):.6g}, "
                        f"{b * (1 + PRIOR_HALF_WIDTH):.6g}] | {b:.6g} | — |")
    return rows


def check_lines(ident: Identification, targets: list[str], plan_file: str) -> list[str]:
    """One line per target of an earlier test plan: determined by this record or not."""
    out = []
    for k in targets:
        if k in ident.fit.free and ident.covariance is not None:
            out.append(f"plan check ({plan_file}): {k} identified, 95 % half-width "
                       f"+-{100 * ident.covariance.half_width(k):.1f} %")
        else:
            out.append(f"plan check ({plan_file}): {k} still not identifiable: "
                       f"{ident.not_identified.get(k, '')}")
    return out


def report_text(ident: Identification, plant_yaml: str,
                check: list[str] | None = None) -> str:
    """identify.md."""
    rec, fit, val, exc = ident.record, ident.fit, ident.validation, ident.excitation
    dt = rec.dt_s
    lines = [
        "# Plant identification (`hrsg identify`)", "",
        f"Record: {', '.join(rec.files)} ({rec.window}, {rec.stretch(0, rec.n - 1)}), tag map "
        f"{ident.tags_file}. Written: `{plant_yaml}`.", "",
        "## Coefficients of eq. 2", "", *_coefficient_table(ident), "",
    ]
    if check:
        lines += ["## Test plan check", "", *(f"- {c}" for c in check), ""]
    cov = ident.covariance
    lines += [
        "Identifiability: eigen-directions of the total covariance of the free coefficients "
        "(white-noise covariance"
        + (f" x {cov.inflation:.2f}, the larger of the residuals' integrated autocorrelation "
           f"time and the block HAC sandwich's ratio over {cov.n_blocks} blocks of "
           f"{ident.block_s:.0f} s; t quantile {cov.t95:.3f}" if cov is not None else "")
        + f"; plus the prior of held coefficients); a direction is determined when its 95 % "
          f"half-width is at most +-{100 * IDENT_HALF_WIDTH:.0f} % of the base value. "
          f"Coefficients not determined are held at the base value (prior: within "
          f"+-{100 * PRIOR_HALF_WIDTH:.0f} %), and the identified intervals include that "
          "prior's effect on them.", ""]
    if ident.weak_directions:
        lines += ["Weak directions found (factors of the base values): "
                  + "; ".join(ident.weak_directions) + ".", ""]
    if ident.not_identified:
        lines += ["What this record cannot determine:", ""]
        lines += [f"- `{k}`: {v}." for k, v in ident.not_identified.items()]
        lines.append("")
    if ident.x2_value:
        lines += [f"What the attemperator outlet tag {rec.tag('x2_c')} bought (95 % "
                  "half-width of the identified coefficients):", ""]
        lines += [f"- `{k}`: {v}" for k, v in ident.x2_value.items()]
        lines.append("")
    if ident.valve.has_position:
        lines += [f"What the valve position tag {rec.tag('valve_pos_kg_s')} bought: the "
                  "valve-health screen (samples where it disagrees with the command are left "
                  "out, see Valve below).", ""]
    if ident.plan is not None and (ident.plan.targets or ident.plan.note):
        lines += ["## Test plan", "", *plan_lines(ident.plan, rec.tag("u_cmd_kg_s")), ""]
    if fit.free:
        lines += ["Correlation of the fitted coefficients: "
                  + ", ".join(f"{a}/{b} {fit.corr[i, j]:+.2f}"
                              for i, a in enumerate(fit.free) for j, b in enumerate(fit.free)
                              if j > i) + ".", ""]
    fit_s = sum(b - a for a, b in ident.fit_ranges) * dt
    lines += [
        "## Method", "",
        "Simulation-error least squares of eq. 2 (the plant's RK4 integrator) over "
        f"{len(ident.fit_ranges)} stretches ({fit_s:.0f} s), residuals x1"
        + (" and x2 (attemperator outlet tag)" if rec.x2_c is not None else "")
        + f" after a burn-in per stretch; x1 RMSE {fit.rmse_x1_c:.3f} degC"
        + (f", x2 RMSE {fit.rmse_x2_c:.3f} degC" if fit.rmse_x2_c is not None else "")
        + f"; residual lag-1 autocorrelation {fit.rho_x1:.2f}. Method and limits: "
          "docs/identify.md.", "",
        "Excitation over the fit stretches: fuel d1 spans "
        f"{100 * exc.load_span:.1f} %, spray moves up to {exc.spray_move_kg_s:.2f} kg/s in 2 min "
        f"and {exc.spray_step_kg_s:.2f} kg/s in 10 s, inlet temperature d4 moves "
        f"{exc.d4_move_c:.2f} degC at up to {exc.d4_rate_c_s:.3f} degC/s.", "",
        "## Valve", "", f"{ident.valve.summary}.", "",
        f"Largest command rate {ident.valve.max_rate_kg_s2:.3g} kg/s^2 ("
        + ("reached repeatedly: the rate limit" if ident.valve.rate_limit_kg_s2 is not None
           else "not a repeated plateau: no rate limit shown")
        + f"); command range {ident.valve.command_range_kg_s[0]:.2f}.."
          f"{ident.valve.command_range_kg_s[1]:.2f} kg/s.", "",
        "## Held-back validation", "",
        f"The last {sum(b - a for a, b in ident.validation_ranges) * dt:.0f} s of usable data "
        f"({len(ident.validation_ranges)} stretches) are held back from the fit.", "",
        "| model | x1 RMSE, degC | x2 RMSE, degC |", "|---|---|---|",
        f"| identified | {val.rmse_x1_c:.3f} | "
        + (f"{val.rmse_x2_c:.3f}" if val.rmse_x2_c is not None else "—") + " |",
        f"| base ({ident.base.source}) | {val.rmse_x1_base_c:.3f} | "
        + (f"{val.rmse_x2_base_c:.3f}" if val.rmse_x2_base_c is not None else "—") + " |", "",
        f"![measured vs simulated x1]({PLOT_NAME})", "",
    ]
    if ident.dropped_short:
        lines += [f"Stretches shorter than the minimum left out: {len(ident.dropped_short)} "
                  f"({sum(b - a for a, b in ident.dropped_short) * dt:.0f} s).", ""]
    lines += ["## Reader reports", "", "```", *rec.reader_reports, "```", ""]
    return "\n".join(lines)


def write_report(ident: Identification, out_dir: Path, plant_yaml: str,
                 check: list[str] | None = None) -> Path:
    """Write identify.md, the plot and identify.json into ``out_dir``; returns the .md path."""
    plot_fit(ident, out_dir / PLOT_NAME)
    doc = summary_dict(ident)
    if check:
        doc["plan_check"] = check
    (out_dir / JSON_NAME).write_text(json.dumps(doc, indent=2, default=float)
                                     + "\n", encoding="utf-8")
    md = out_dir / REPORT_NAME
    md.write_text(report_text(ident, plant_yaml, check), encoding="utf-8")
    return md

