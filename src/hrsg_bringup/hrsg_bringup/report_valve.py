"""``hrsg report`` section: valve duty against tracking, per controller and scenario (synthetic).

From the main grid's documents (formulation ``default``):

* :func:`plot_tradeoff` writes ``figures/valve_tradeoff.png``: IAE against command reversals
  per hour (left) and against full strokes per hour (right), one marker per controller, one
  colour per scenario, log axes; the healthy-operation limits of issue 27 (60 reversals/h,
  4 strokes/h) drawn as dashed lines;
* :func:`valve_targets` checks, on every healthy scenario (no valve fault, no leak): ``smc``
  <= :data:`MAX_REVERSALS_PER_H` reversals/h and <= :data:`MAX_STROKES_PER_H` strokes/h, with
  IAE <= ``pi-ff``'s;
* :func:`valve_section` renders the duty table, the checks and the figure as markdown.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hrsg_bringup.compare import format_metric
from hrsg_core.metrics import DATA_LABEL
from hrsg_core.names import (
    CONTROLLER_ORACLE,
    CONTROLLER_PI,
    CONTROLLER_PI_FF,
    CONTROLLER_PI_FF_FTC,
    CONTROLLER_PID,
    CONTROLLER_SMC,
)

#: Controllers of the plot and the table, with their markers.
MARKERS: dict[str, str] = {CONTROLLER_SMC: "o", CONTROLLER_PI_FF: "s", CONTROLLER_PI_FF_FTC: "D",
                           CONTROLLER_PI: "^", CONTROLLER_PID: "v", CONTROLLER_ORACLE: "*"}
#: Healthy-operation limits of the default controller (issue 27 item 2).
MAX_REVERSALS_PER_H = 60.0
MAX_STROKES_PER_H = 4.0
FIGURE = "valve_tradeoff.png"


def _points(docs: Mapping[tuple[str, str, str], Mapping[str, Any]], scenarios: Sequence[str],
            key: str) -> list[tuple[str, str, float, float]]:
    out = []
    for sc in scenarios:
        for c in MARKERS:
            d = docs.get((sc, c, "default"))
            if d is None:
                continue
            x, y = d.get(key), d.get("iae_c_s")
            if x is not None and y is not None and y > 0:
                out.append((sc, c, max(float(x), 0.1), float(y)))
    return out


def plot_tradeoff(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                  scenarios: Sequence[str], path: str | Path) -> Path:
    """The trade-off figure (module docstring) as a PNG at ``path``; returns the path."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib  # lazy: matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    colours = {sc: plt.get_cmap("tab20")(i % 20) for i, sc in enumerate(scenarios)}
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), sharey=True)
    for ax, key, label, limit in ((axes[0], "valve_reversals_per_h", "command reversals per hour",
                                   MAX_REVERSALS_PER_H),
                                  (axes[1], "valve_strokes_per_h", "full strokes per hour",
                                   MAX_STROKES_PER_H)):
        for sc, c, x, y in _points(docs, scenarios, key):
            ax.scatter(x, y, marker=MARKERS[c], color=colours[sc], s=46, edgecolor="k",
                       linewidth=0.4)
        ax.axvline(limit, color="0.3", linestyle="--", linewidth=1.0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{label} (dashed: healthy-operation limit {limit:g})")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("IAE after warm-up, degC*s")
    from matplotlib.lines import Line2D  # lazy: matplotlib

    handles = [Line2D([], [], marker=m, linestyle="", color="0.5", markeredgecolor="k", label=c)
               for c, m in MARKERS.items()]
    handles += [Line2D([], [], marker="o", linestyle="", color=colours[sc], label=sc)
                for sc in scenarios]
    fig.legend(handles=handles, loc="center right", fontsize=7, frameon=False)
    fig.suptitle(f"Tracking against valve duty, formulation default — {DATA_LABEL}")
    fig.tight_layout(rect=(0.0, 0.0, 0.86, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def valve_targets(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                  kinds: Mapping[str, str]) -> list[tuple[str, str, str, str]]:
    """Rows ``(target, scenario, measured, met / **not met**)`` on the healthy scenarios
    (``kinds[sc] == "none"``, :func:`hrsg_bringup.report_peers.fault_kind`)."""
    out: list[tuple[str, str, str, str]] = []
    for sc, kind in kinds.items():
        smc = docs.get((sc, CONTROLLER_SMC, "default"))
        ff = docs.get((sc, CONTROLLER_PI_FF, "default"))
        if kind != "none" or smc is None:
            continue
        rev, strokes = smc.get("valve_reversals_per_h"), smc.get("valve_strokes_per_h")
        ok = (rev is not None and strokes is not None and rev <= MAX_REVERSALS_PER_H
              and strokes <= MAX_STROKES_PER_H)
        out.append((f"healthy: smc <= {MAX_REVERSALS_PER_H:g} reversals/h, <= "
                    f"{MAX_STROKES_PER_H:g} strokes/h", sc,
                    f"{format_metric('', rev, '—', 3)} reversals/h, "
                    f"{format_metric('', strokes, '—', 3)} strokes/h",
                    "met" if ok else "**not met**"))
        if ff is not None and ff.get("iae_c_s") is not None and smc.get("iae_c_s") is not None:
            a, b = float(smc["iae_c_s"]), float(ff["iae_c_s"])
            out.append(("healthy: smc IAE <= pi-ff", sc, f"{a:.4g} vs {b:.4g} (x{a / b:.3f})"
                        if b > 0 else f"{a:.4g} vs {b:.4g}", "met" if a <= b else "**not met**"))
    return out


def duty_table(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
               scenarios: Sequence[str]) -> list[str]:
    """Markdown lines: per scenario and controller, IAE, reversals/h, strokes/h, time at the
    rate limit and the oscillation index of x1."""
    out = ["| scenario | controller | IAE, degC*s | reversals/h | strokes/h | at rate limit, % "
           "| x1 osc. index |", "|---|---|---|---|---|---|---|"]
    for sc in scenarios:
        for c in MARKERS:
            d = docs.get((sc, c, "default"))
            if d is None:
                continue
            out.append(f"| {sc} | {c} | " + " | ".join(
                format_metric(k, d.get(k), none="—", digits=d_)
                for k, d_ in (("iae_c_s", 4), ("valve_reversals_per_h", 3),
                              ("valve_strokes_per_h", 3), ("frac_at_rate_limit", 3),
                              ("x1_osc_index", 3))) + " |")
    return out


def valve_section(docs: Mapping[tuple[str, str, str], Mapping[str, Any]],
                  scenarios: Sequence[str], kinds: Mapping[str, str],
                  figure: str | None) -> str:
    """The markdown section (leading blank line); ``figure``: the PNG's name under figures/."""
    if not scenarios:
        return ""
    out = ["", "## Valve duty against tracking", "",
           f"Formulation `default`, {DATA_LABEL}. Reversal: a turn of the command by more "
           "than 0.1 % of the valve range; strokes: command travel / range, per hour after "
           "warm-up; x1 oscillation index: Hägglund's detector (> 10: oscillating; "
           "docs/method-notes.md, \"Valve duty\").", ""]
    out += duty_table(docs, scenarios)
    checks = valve_targets(docs, kinds)
    if checks:
        out += ["", "### Targets of the valve-duty issue (healthy operation)", "",
                "| target | scenario | measured | status |", "|---|---|---|---|"]
        out += ["| " + " | ".join(c) + " |" for c in checks]
    if figure:
        out += ["", f"![valve duty trade-off](figures/{figure})"]
    return "\n".join(out) + "\n"
