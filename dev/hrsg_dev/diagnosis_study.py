"""Measure the valve and sensor diagnosis on seeded synthetic scenarios: docs/results/diagnosis.md.

``python -m hrsg_dev.diagnosis_study [--out docs/results/diagnosis.md] [--quick]``
runs every case of :data:`CASES` in the in-process closed loop (SMC + PINN, default
formulation) with the diagnosis (:mod:`hrsg_diagnosis`) fed every sample and its leak estimate
given to the observer and a diagnosed transmitter fault to the controller's safety layer
(``ClosedLoop.run(diagnosis=..., sensor_fault_action=True)``, as ``hrsg sim --diagnosis``), and
writes: detection delay per
case after the fault onset, the confusion table (true class x class published longest after
onset), leak estimate error, x2_hat RMSE with and without the leak in the observer, false
alarms over the 24 h healthy run, the forecast on the slow-degradation run at 25 / 50 / 75 %
of the way to the threshold, and frozen-x1 detection on the fault matrix's case. Transmitter
faults (frozen, drifting x1) are applied to the measurement the loop sees (the scenario schema
has none). ``--quick`` skips the two long runs, ``--cases TEXT`` runs only the cases whose name
contains TEXT. Every number is measured here on SYNTHETIC data.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_core.signals import Measurement, Truth, ValveHealth
from hrsg_diagnosis.diagnoser import make_diagnoser
from hrsg_diagnosis.isolation import CLASSES, HEALTHY, STICTION
from hrsg_diagnosis.timeline import Timeline


@dataclass(frozen=True)
class Case:
    """A scenario, the class it should be diagnosed as and the fault onset (s); a transmitter
    fault is the scenario's own (``sensor.x1_drift_c_per_s``, ``sensor.x1_frozen_from_s``)."""

    name: str
    scenario: str
    true_class: str
    onset_s: float
    long: bool = False
    #: True (S, J) of the scenario's valve, % of range (None: no stiction).
    stiction: tuple[float, float] | None = None
    #: Scenario overrides (``key=value``) and whether the valve position tag is withheld.
    overrides: tuple[str, ...] = ()
    no_position: bool = False


CASES: tuple[Case, ...] = (
    Case("healthy", "healthy", HEALTHY, math.nan),
    Case("healthy_24h (drift, 2 % mismatch)", "healthy_24h", HEALTHY, math.nan, long=True),
    Case("valve degradation 1 h", "pareh_sar_valve_degradation_1h", "loss_of_effectiveness",
         600.0),
    Case("abrupt 0 -> 0.571", "abrupt_571", "loss_of_effectiveness", 900.0),
    Case("2 % mismatch + degradation", "mismatch_2pct", "loss_of_effectiveness", 600.0),
    Case("passing valve 5 %, low load", "passing_valve_5pct_lowload", "passing_valve", 1200.0),
    Case("passing valve 10 %, low load", "passing_valve_10pct_lowload", "passing_valve", 1200.0),
    Case("passing valve 15 %, low load", "passing_valve_15pct_lowload", "passing_valve", 1200.0),
    Case("leak 15 % at shutdown", "leak_15_shutdown", "passing_valve", 600.0),
    Case("stuck at 15 %", "stuck_valve", "stuck", 900.0),
    Case("frozen x1", "frozen_x1", "sensor_fault_x1", 900.0),
    Case("drifting x1 (-1 degC / 10 min)", "drifting_x1", "sensor_fault_x1", 900.0),
    Case("slow degradation, 4 days at 10 s", "slow_degradation_days", "loss_of_effectiveness",
         43200.0, long=True),
    Case("noisy: healthy, x1 noise 0.5 degC", "healthy", HEALTHY, math.nan,
         overrides=("noise.x1_c=0.5",)),
    Case("stiction S 1 % J 0.5 % (realistic_healthy_s1_tw10_n4)", "realistic_healthy_s1_tw10_n4",
         STICTION, 0.0, stiction=(1.0, 0.5)),
    Case("stiction S 4 % J 2 % (realistic_healthy_s4_tw30_n8)", "realistic_healthy_s4_tw30_n8",
         STICTION, 0.0, stiction=(4.0, 2.0)),
    Case("stiction S 4 % J 2 %, no position tag", "realistic_healthy_s4_tw30_n8", STICTION, 0.0,
         stiction=(4.0, 2.0), no_position=True),
    Case("stiction S 2 % + degradation (realistic_degradation_s2_tw20_n6)",
         "realistic_degradation_s2_tw20_n6", "loss_of_effectiveness", 600.0, stiction=(2.0, 1.0)),
    Case("stiction S 4 % + degradation (realistic_degradation_s4_tw30_n8)",
         "realistic_degradation_s4_tw30_n8", "loss_of_effectiveness", 600.0, stiction=(4.0, 2.0)),
    Case("stiction S 2 % + abrupt 0.571 (realistic_abrupt_s2_tw20_n6)",
         "realistic_abrupt_s2_tw20_n6", "loss_of_effectiveness", 900.0, stiction=(2.0, 1.0)),
)
#: The fault matrix's frozen-x1 case (docs/reliability.md): short_test, frozen from sample 150.
FAULT_MATRIX_FROZEN = Case("fault matrix: x1 frozen from sample 150", "short_test",
                           "sensor_fault_x1", 150.0, overrides=("sensor.x1_frozen_from_s=150",))
#: Slow-degradation truth: phi 0 at 12 h -> 0.6 at 96 h; threshold 0.5 at 82 h.
SLOW_ONSET_H, SLOW_THRESHOLD_H = 12.0, 82.0


@dataclass
class CaseResult:
    """What one case measured."""

    case: Case
    timeline: Timeline
    wall_s: float
    dt_s: float
    truth_leak_kg_s: np.ndarray
    truth_phi: np.ndarray
    x2_rmse_c: float
    x2_rmse_no_leak_c: float
    excursion_c: float
    forecasts: list[dict[str, float]]
    x2_error_c: np.ndarray
    t_s: np.ndarray           # the trace's sample times, s
    modes: list[str]          # the controller's command mode per sample

    def first_mode_time(self, mode: str) -> float | None:
        """Time of the first sample whose command mode is ``mode``, s (None: never)."""
        return next((float(t) for t, m in zip(self.t_s, self.modes, strict=True) if m == mode),
                    None)

    @property
    def x2_rmse_last_600_s_c(self) -> float:
        """x2_hat RMSE over the last 600 s of the run (the settled estimate)."""
        t = self.timeline.column("t_s")
        e = self.x2_error_c[t >= t[-1] - 600.0]
        return float(np.sqrt(np.mean(e * e)))

    @property
    def x2_rmse_after_detection_c(self) -> float:
        """x2_hat RMSE from the first published true class on (NaN if never published)."""
        t_det = self.case.onset_s + self.detection_s
        if not math.isfinite(t_det):
            return math.nan
        e = self.x2_error_c[self.timeline.column("t_s") >= t_det]
        return float(np.sqrt(np.mean(e * e))) if e.size else math.nan

    @property
    def detection_s(self) -> float:
        """Seconds from the onset to the first published true class (NaN if never)."""
        c = self.case
        if not math.isfinite(c.onset_s):
            return math.nan
        return self.timeline.first_time(c.true_class, c.onset_s) - c.onset_s

    @property
    def crossing_delay_s(self) -> float:
        """Seconds from the time the true fault first reaches its WARN threshold (phi_warn or
        leak_warn_frac of the range) to the first published true class after the onset
        (negative: published before the truth got there; NaN if never)."""
        diag = make_diagnoser()
        iso = diag.cfg.isolation
        t = self.timeline.column("t_s")
        if self.case.true_class == "loss_of_effectiveness":
            hit = np.nonzero(self.truth_phi >= iso.phi_warn)[0]
        elif self.case.true_class == "passing_valve":
            hit = np.nonzero(self.truth_leak_kg_s >= iso.leak_warn_frac * diag.u_max_kg_s)[0]
        else:
            return self.detection_s
        if not hit.size:
            return math.nan
        t_cross = float(t[hit[0]])
        return self.timeline.first_time(self.case.true_class, self.case.onset_s) - t_cross

    def predicted(self) -> str:
        """The class published longest after the onset (after warm-up for healthy runs)."""
        t = self.timeline.column("t_s")
        start = self.case.onset_s if math.isfinite(self.case.onset_s) else t[0]
        counts: dict[str, float] = {}
        for r in self.timeline.records:
            if r.judged and r.t_s >= start:
                counts[r.fault_class] = counts.get(r.fault_class, 0.0) + 1.0
        return max(counts, key=lambda k: counts[k]) if counts else "(not judged)"


def run_case(case: Case, *, feed_leak: bool = True, act: bool = True) -> CaseResult:
    """Run one case through the closed loop with the diagnosis (module docstring);
    ``feed_leak``: its leak goes to the observer; ``act``: a diagnosed transmitter fault makes
    the controller's safety layer take its safe action (``sensor_fault_action``)."""
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario, resolve_scenario

    scenario = load_scenario(resolve_scenario(case.scenario), list(case.overrides))
    diag = make_diagnoser()
    timeline = Timeline()
    loop = ClosedLoop(scenario, "smc")
    measure = loop.plant.measure
    leaks: list[float] = []
    phis: list[float] = []
    forecasts: list[dict[str, float]] = []
    marks = [SLOW_ONSET_H + f * (SLOW_THRESHOLD_H - SLOW_ONSET_H) for f in (0.25, 0.5, 0.75)]

    def faulty_measure() -> tuple[Measurement, Truth]:
        meas, truth = measure()
        if case.no_position:
            meas = replace(meas, valve_pos_valid=False)
        return meas, truth

    def on_sample(meas: Measurement, x1_ref: float) -> ValveHealth:
        h = diag.step(meas, x1_ref)
        timeline.add(h, meas.x1_c, x1_ref, meas.u_cmd_kg_s)
        if case.scenario == "slow_degradation_days" and marks and meas.t_s >= marks[0] * 3600:
            f = diag.phi_trend.forecast
            forecasts.append({"t_h": meas.t_s / 3600.0, "fraction": 0.25 * (4 - len(marks)),
                              "predicted_h": f.hours_to_threshold, "low_h": f.hours_low,
                              "high_h": f.hours_high, "rate_per_h": f.rate_per_h,
                              "true_h": SLOW_THRESHOLD_H - meas.t_s / 3600.0,
                              "phi_fit": f.value})
            marks.pop(0)
        return h if feed_leak else replace(h, observer_leak_kg_s=0.0)

    def keep_truth(meas: Measurement, truth: Truth, *_: Any) -> None:
        leaks.append(truth.leak_frac * loop.model_cfg.valve.u_max_kg_s)
        phis.append(truth.phi)

    loop.plant.measure = faulty_measure  # type: ignore[method-assign]
    t0 = time.perf_counter()
    res = loop.run(on_sample=keep_truth, diagnosis=on_sample, sensor_fault_action=act)
    wall = time.perf_counter() - t0
    tr = res.trace
    ok = tr["t_s"] >= scenario.warmup_s
    x2_rmse = float(np.sqrt(np.mean((tr["x2_hat_c"][ok] - tr["x2_c"][ok]) ** 2)))
    excursion = float(np.max(np.abs(tr["x1_c"][ok] - tr["x1_ref_c"][ok])))
    return CaseResult(case, timeline, wall, scenario.dt_s, np.asarray(leaks), np.asarray(phis),
                      x2_rmse, math.nan, excursion, forecasts, tr["x2_hat_c"] - tr["x2_c"],
                      np.asarray(tr["t_s"]), [str(m) for m in tr["mode"]])


def leak_error_kg_s(r: CaseResult) -> float:
    """Mean |leak_hat - leak| over the last quarter of the run, kg/s (NaN if no leak)."""
    if r.case.true_class != "passing_valve":
        return math.nan
    hat = r.timeline.column("leak_hat_kg_s")
    n = len(hat)
    tail = slice(3 * n // 4, n)
    return float(np.nanmean(np.abs(hat[tail] - r.truth_leak_kg_s[tail])))


def _f(v: float, fmt: str = ".2f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def report(results: list[CaseResult], frozen: tuple[CaseResult, CaseResult] | None,
           total_s: float) -> str:
    """The markdown of docs/results/diagnosis.md."""
    out = ["# Valve and sensor diagnosis: measured (synthetic data)", "",
           "Produced by `python -m hrsg_dev.diagnosis_study` "
           f"(in-process closed loop, SMC + PINN default, diagnosis config/diagnosis.yaml; "
           f"{total_s:.0f} s wall on the shared 2-core machine). Every scenario is SYNTHETIC "
           "(config/scenarios/, seeded); none is plant data. The diagnosis reads only the "
           "measurement (x1, command, d1..d7) and the setpoint; its leak estimate is fed to "
           "the observer, a diagnosed transmitter fault to the controller's safety layer.", "",
           "## Per case", "",
           "| case | true class | published longest after onset | detection delay, s (after "
           "onset / after the truth reaches the WARN threshold) | leak error, kg/s | "
           "x2_hat RMSE, degC (leak fed / not fed / fed, after detection / fed, last 600 s) | "
           "WARN+ samples (episodes) | wall, s |",
           "|---|---|---|---|---|---|---|---|"]
    for r in results:
        n, ep = r.timeline.alarms(r.timeline.records[0].t_s if r.timeline.records else 0.0)
        out.append(f"| {r.case.name} | {r.case.true_class} | {r.predicted()} | "
                   f"{_f(r.detection_s, '.0f')} / {_f(r.crossing_delay_s, '.0f')} | "
                   f"{_f(leak_error_kg_s(r), '.3f')} | "
                   f"{_f(r.x2_rmse_c)} / {_f(r.x2_rmse_no_leak_c)} / "
                   f"{_f(r.x2_rmse_after_detection_c)} / {_f(r.x2_rmse_last_600_s_c)} | "
                   f"{n} ({ep}) | "
                   f"{r.wall_s:.1f} |")
    out += ["", "Detection delay: first sample whose published class is the true class, minus "
            "the onset (the drift cannot be seen before it has grown). x2_hat RMSE after the "
            "scenario's warm-up; 'not fed' = the same case with the observer's leak input at 0 "
            "(the paper's observer).", "", "## Confusion table (cases)", "",
            "| true \\ published | " + " | ".join(CLASSES) + " |",
            "|---|" + "---|" * len(CLASSES)]
    for true in CLASSES:
        row = [sum(1 for r in results if r.case.true_class == true and r.predicted() == c)
               for c in CLASSES]
        if any(row) or any(r.case.true_class == true for r in results):
            out.append(f"| {true} | " + " | ".join(str(v) for v in row) + " |")
    out += stiction_section(results)
    healthy = [r for r in results if r.case.true_class == HEALTHY]
    out += ["", "## False alarms (healthy runs)", ""]
    for r in healthy:
        warm = r.timeline.records[0].t_s if r.timeline.records else 0.0
        n, ep = r.timeline.alarms(warm)
        hours = (r.timeline.records[-1].t_s - warm) / 3600.0 if r.timeline.records else 0.0
        out.append(f"- {r.case.name}: {n} WARN/ERROR samples in {ep} episodes over "
                   f"{hours:.1f} simulated hours.")
    slow = [r for r in results if r.forecasts]
    if slow:
        out += ["", "## Forecast on the slow degradation (phi 0 at 12 h -> threshold 0.5 at "
                "82 h)", "", "| way to threshold | at, h | phi fit | rate, 1/h | predicted "
                "time to threshold, h | band, h | true, h |", "|---|---|---|---|---|---|---|"]
        for f in slow[0].forecasts:
            out.append(f"| {f['fraction'] * 100:.0f} % | {f['t_h']:.1f} | {_f(f['phi_fit'], '.3f')}"
                       f" | {_f(f['rate_per_h'], '.4f')} | {_f(f['predicted_h'], '.1f')} | "
                       f"{_f(f['low_h'], '.1f')} .. {_f(f['high_h'], '.1f')} | "
                       f"{f['true_h']:.1f} |")
    if frozen is not None:
        acted, alone = frozen
        out += ["", "## Frozen x1 on the fault matrix's case", "",
                f"short_test, x1 frozen from sample 150 (in-process): sensor_fault_x1 published "
                f"{_f(acted.detection_s, '.0f')} s after the freeze (the validator's "
                "frozen-sample rule needs 120 samples). Excursion max |x1 - x1_ref| (true x1) "
                f"after warm-up: {acted.excursion_c:.2f} degC when the controller's safety layer "
                "takes its safe action on the diagnosis (hold, then the fixed opening after "
                f"hold_timeout_s), {alone.excursion_c:.2f} degC when only the validator's rule "
                "acts (the SMC runs on the frozen reading for 120 samples)."]
    return "\n".join(out) + "\n"


def stiction_section(results: list[CaseResult]) -> list[str]:
    """Per case: where stiction was seen and its S / J estimate against the scenario's."""
    out = ["", "## Stiction (S/J by curve fitting of the valve position on the command)", "",
           "Every case: judged samples with stiction seen (ValveHealth.stiction_confidence > 0) "
           "over all judged samples, the first, the median estimate over the samples seen "
           "(S +- 2 sd; J), S's error against the scenario's, and the class published longest "
           "after the onset (stiction present from the start: after warm-up). *no position "
           "tag*: the valve position withheld, the fit on the effective spray inverted from x1.",
           "", "| case | true S / J, % | seen / judged samples | first seen, s | S, % | "
           "S error | J, % | published longest |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        st = r.timeline.stiction_summary()
        judged = sum(1 for h in r.timeline.records if h.judged)
        true = (f"{r.case.stiction[0]:g} / {r.case.stiction[1]:g}" if r.case.stiction
                else "0 / 0")
        if st["samples_seen"]:
            s_txt = f"{st['s_pct']:.2f} +- {2 * st['s_std_pct']:.2f}"
            err = (f"{100 * (st['s_pct'] - r.case.stiction[0]) / r.case.stiction[0]:+.0f} %"
                   if r.case.stiction else "—")
            first, j_txt = f"{st['t_first_s']:.0f}", f"{st['j_pct']:.2f}"
        else:
            s_txt, err, first, j_txt = "—", "—", "—", "—"
        out.append(f"| {r.case.name} | {true} | {st['samples_seen']} / {judged} | {first} | "
                   f"{s_txt} | {err} | {j_txt} | {r.predicted()} |")
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit 0, or 2 for a bad argument."""
    ap = argparse.ArgumentParser(prog="diagnosis_study", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/results/diagnosis.md")
    ap.add_argument("--quick", action="store_true", help="skip the 24 h and 4-day runs")
    ap.add_argument("--cases", default="", help="only the cases whose name contains this")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results: list[CaseResult] = []
    for case in CASES:
        if (case.long and args.quick) or args.cases not in case.name:
            continue
        r = run_case(case)
        if case.true_class == "passing_valve":
            r.x2_rmse_no_leak_c = run_case(case, feed_leak=False).x2_rmse_c
        print(f"{case.name}: {r.predicted()} (delay {_f(r.detection_s, '.0f')} s), "
              f"{r.wall_s:.1f} s", flush=True)
        results.append(r)
    frozen = (run_case(FAULT_MATRIX_FROZEN), run_case(FAULT_MATRIX_FROZEN, act=False))
    text = report(results, frozen, time.perf_counter() - t0)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
