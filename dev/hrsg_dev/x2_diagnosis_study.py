"""What the attemperator-outlet (x2) transmitter buys the valve / sensor diagnosis: the table
of docs/results/x2_diagnosis.md.

``python -m hrsg_dev.x2_diagnosis_study [--out FILE] [--cases TEXT] [--long]`` (the markdown
table to FILE, else to stdout) runs each case of :data:`CASES` twice through
:func:`hrsg_dev.diagnosis_study.run_case` (in-process closed loop, SMC + PINN default, the
diagnosis fed every sample, its leak to the observer, a diagnosed transmitter fault to the
controller's safety layer, as ``hrsg sim --diagnosis``): once as shipped (no x2 transmitter,
``Measurement.x2_c`` NaN) and once with ``sensor.x2_measured=true``. Transmitter faults
(frozen, drifting x1) are the scenarios' own (``sensor.x1_frozen_from_s``,
``sensor.x1_drift_c_per_s``).
Per run: the class published at the end, the class published longest after the onset, the
first publication of the true class after the onset and the first wrong class (neither the
true class nor healthy) after the onset, and the largest |x1 - x1_ref| of the true x1 after
warm-up. ``--long`` adds healthy_24h (2 % model mismatch, 24 h).
Every number is measured here on SYNTHETIC data.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from hrsg_dev.diagnosis_study import CASES, Case, CaseResult, run_case
from hrsg_diagnosis.isolation import HEALTHY

#: The x2 transmitter as the simulator's scenario key.
X2_ON = "sensor.x2_measured=true"
#: The cases of the x2 study (names of :data:`hrsg_dev.diagnosis_study.CASES`), plus the
#: passing-valve case the study names by scenario.
_NAMES = ("healthy", "drifting x1 (-1 degC / 10 min)", "frozen x1", "passing valve 5 %, low load",
          "passing valve 10 %, low load", "passing valve 15 %, low load",
          "leak 15 % at shutdown", "abrupt 0 -> 0.571", "2 % mismatch + degradation")
CASES_X2: tuple[Case, ...] = tuple(c for n in _NAMES for c in CASES if c.name == n)
LONG_CASE = next(c for c in CASES if c.scenario == "healthy_24h")


def first_wrong(r: CaseResult) -> tuple[str, float]:
    """(class, seconds after the onset) of the first published class after the onset that is
    neither the true class nor healthy; ("", NaN) if none (healthy runs: after warm-up)."""
    start = r.case.onset_s if math.isfinite(r.case.onset_s) else -math.inf
    for h in r.timeline.records:
        if h.judged and h.t_s >= start and h.fault_class not in (r.case.true_class, HEALTHY):
            return h.fault_class, (h.t_s - r.case.onset_s if math.isfinite(r.case.onset_s)
                                   else h.t_s)
    return "", math.nan


def final_class(r: CaseResult) -> str:
    """The class published at the last sample."""
    return r.timeline.records[-1].fault_class if r.timeline.records else "(none)"


def _s(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.0f}"


def row(label: str, r: CaseResult) -> str:
    """One markdown table row."""
    wrong, t_wrong = first_wrong(r)
    return (f"| {r.case.name} | {label} | {r.case.true_class} | {final_class(r)} | "
            f"{r.predicted()} | {_s(r.detection_s)} | "
            f"{(wrong + ' at ' + _s(t_wrong)) if wrong else '—'} | {r.excursion_c:.2f} | "
            f"{r.wall_s:.1f} |")


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit 0, or 2 for a bad argument."""
    ap = argparse.ArgumentParser(prog="x2_diagnosis_study", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="write the table here (default: stdout)")
    ap.add_argument("--cases", default="", help="only the cases whose name contains this")
    ap.add_argument("--long", action="store_true", help="add the 24 h healthy run")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    cases = CASES_X2 + ((LONG_CASE,) if args.long else ())
    for case in cases:
        if args.cases not in case.name:
            continue
        for label, c in (("none", case), ("measured", replace(
                case, overrides=(*case.overrides, X2_ON)))):
            r = run_case(c)
            print(f"{case.name} [x2 {label}]: final {final_class(r)}, longest {r.predicted()}, "
                  f"true class after {_s(r.detection_s)} s", flush=True)
            rows.append(row(label, r))
    text = "\n".join([
        "| case | x2 transmitter | true class | class at the end | published longest after "
        "onset | true class first published, s after onset | first wrong class, s after "
        "onset | max abs(x1 - x1_ref) true x1 after warm-up, degC | wall, s |",
        "|---|---|---|---|---|---|---|---|---|", *rows]) + "\n"
    if args.out is None:
        print(text, end="")
        return 0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
