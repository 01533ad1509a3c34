"""``hrsg sim``: one scenario, in-process closed loop, synthetic data.

::

    hrsg sim --scenario NAME|FILE --controller smc|pid|pi|pi-ff|pi-ff-ftc|smc-oracle|smc-nofault
             [--formulation paper|default] [--estimator pinn|rls|ekf] [--set key=value ...]
             [--params FILE] [--diagnosis]
             [--no-compare] [--no-plots] --out DIR

Writes ``DIR/metrics.json``, ``DIR/trace.csv`` and the six figures (:mod:`hrsg_bringup.plots`),
unless ``--no-compare`` the plant's PID run to ``DIR/comparison_pid/``, and with ``--diagnosis``
``diagnosis.png``, ``diagnosis.md`` and ``diagnosis.json``. Prints a short metrics table.
Every input is validated before anything runs: a bad input prints ``hrsg sim: error: <file or
option>: <key or path>: <problem, allowed range>`` and exits 2 with nothing written. A run of
more than :data:`STREAM_MIN_SAMPLES` samples streams trace.csv (memory independent of its
duration); one longer than :data:`PROGRESS_AFTER_S` prints progress on stderr.

Outputs, checks and streaming in full: docs/method-notes.md, "Command line and tools",
``hrsg_bringup/commands/sim.py``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hrsg_bringup.compare import format_metric
from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.config import ConfigError
from hrsg_core.metrics import metrics_document, write_metrics_json
from hrsg_core.names import ESTIMATORS
from hrsg_core.rundir import add_output_arguments, check_out_dir, estimate_run_bytes, save_run
from hrsg_core.signals import ValveHealth
from hrsg_core.trace import write_trace_csv
from hrsg_harness.closed_loop import (
    CONTROLLERS,
    FORMULATIONS,
    ClosedLoop,
    RunResult,
)
from hrsg_harness.run_inputs import resolve_run_inputs
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import list_scenarios

COMMAND = "sim"
HELP = "run one scenario in-process (synthetic data): metrics.json, trace.csv, plots"

COMPARISON_CONTROLLER = "pid"
COMPARISON_DIR = "comparison_pid"
#: Runs longer than this many samples stream their trace to disk (memory independent of length).
STREAM_MIN_SAMPLES = 20000
#: Progress lines on stderr: after this many seconds of a run, at most every PROGRESS_EVERY_S.
PROGRESS_AFTER_S = 10.0
PROGRESS_EVERY_S = 20.0

#: Rows of the printed table: (metric key, label).
TABLE_ROWS: tuple[tuple[str, str], ...] = (
    ("iae_c_s", "IAE, degC*s"),
    ("max_abs_err_c", "max |x1 - ref|, degC"),
    ("frac_within_1c", "within +-1 degC, %"),
    ("overshoot_c", "overshoot, degC"),
    ("valve_travel_kg_s", "valve travel, kg/s"),
    ("valve_reversals_per_h", "valve reversals per hour"),
    ("valve_strokes_per_h", "valve full strokes per hour"),
    ("frac_at_rate_limit", "at the valve rate limit, %"),
    ("x1_osc_index", "x1 oscillation index (Hagglund)"),
    ("spray_kg", "spray, kg"),
    ("phi_rmse", "phi RMSE"),
    ("phi_converge_s", "phi convergence, s"),
    ("x2_rmse_c", "x2 RMSE, degC"),
    ("rtf", "real-time factor"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plant_argument(p)
    p.add_argument("--scenario", required=True,
                   help=f"scenario file or shipped name ({', '.join(list_scenarios())})")
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--formulation", default="default", choices=FORMULATIONS,
                   help="paper = equations as printed; default = what we run (default)")
    p.add_argument("--estimator", default=ESTIMATORS[0], metavar="|".join(ESTIMATORS),
                   help="fault estimator (default pinn, the paper's online PINN)")
    p.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[],
                   metavar="KEY=VALUE",
                   help="override scenario keys (dotted, YAML values), e.g. --set seed=3 "
                        "fault.phi='[[0,0],[200,0],[200,0.4]]', or node parameters "
                        "(hrsg_controller.smc.default.k_kg_s=3); repeatable")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="ros__parameters file for observer/PINN/controller "
                        "(default config/nodes.yaml)")
    p.add_argument("--diagnosis", action="store_true",
                   help="also run the valve diagnosis (beyond the paper): the observer takes "
                        "its leak estimate; writes diagnosis.png/.md/.json")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the PID comparison run (the figures then show this controller only)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG figures")
    add_output_arguments(p, out_help="output directory", out_required=True)


def format_table(columns: Mapping[str, Mapping[str, Any]]) -> str:
    """Plain-text table: one row per metric, one column per run label (fractions as %)."""
    labels = list(columns)
    width = max(len(lbl) for _, lbl in TABLE_ROWS)
    colw = max(12, *(len(c) for c in labels))
    lines = [" " * width + "  " + "  ".join(c.rjust(colw) for c in labels)]
    for key, lbl in TABLE_ROWS:
        lines.append(lbl.ljust(width) + "  " + "  ".join(
            format_metric(key, columns[c].get(key)).rjust(colw) for c in labels))
    for c in labels:
        if columns[c].get("valid") is False:
            lines.append(f"{c}: INVALID run: {columns[c].get('invalid_reason')}")
    return "\n".join(lines)


def write_run(result: RunResult, out: Path, formulation: str, *, valid: bool = True,
              invalid_reason: str | None = None) -> dict[str, Any]:
    """metrics.json and trace.csv of one run into ``out`` (created); returns the document.

    A streamed run's trace.csv (``result.trace_csv``) is linked or copied, never re-formatted.
    """
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(result.metrics, result.scenario, result.controller, formulation,
                           valid=valid, invalid_reason=invalid_reason)
    write_metrics_json(doc, out / "metrics.json")
    if result.trace_csv is not None:
        try:
            os.link(result.trace_csv, out / "trace.csv")
        except OSError:
            shutil.copyfile(result.trace_csv, out / "trace.csv")
    else:
        write_trace_csv(result.trace, out / "trace.csv")
    return doc


class Progress:
    """Progress lines on stderr for a long run: none in the first :data:`PROGRESS_AFTER_S`
    seconds, then at most one per :data:`PROGRESS_EVERY_S` seconds."""

    def __init__(self, label: str, n_samples: int, dt_s: float) -> None:
        self.label, self.n, self.dt = label, n_samples, dt_s
        self.t0 = self.last = time.monotonic()

    def __call__(self, done: int) -> None:
        now = time.monotonic()
        if now - self.t0 < PROGRESS_AFTER_S or now - self.last < PROGRESS_EVERY_S:
            return
        self.last = now
        rate = done / (now - self.t0)
        print(f"hrsg sim: {self.label}: {done}/{self.n} samples ({100 * done / self.n:.0f} %, "
              f"{done * self.dt / 3600:.1f} h simulated), about "
              f"{(self.n - done) / rate / 60:.1f} min left", file=sys.stderr, flush=True)


class DiagnosisFeed:
    """The valve diagnosis beside the closed loop: ``feed(meas_k, x1_ref_k)`` diagnoses sample
    k, keeps its record and returns its valve health (the observer takes its leak at k+1, the
    controller distrusts x1 at k+1 on a diagnosed transmitter fault: ``ClosedLoop.run``)."""

    def __init__(self, model_cfg: Any) -> None:
        from hrsg_diagnosis.diagnoser import make_diagnoser  # lazy: startup
        from hrsg_diagnosis.timeline import Timeline  # lazy: startup

        self.diagnoser = make_diagnoser(model_cfg=model_cfg)   # ConfigError: diagnosis.yaml
        self.timeline = Timeline()

    def __call__(self, meas: Any, x1_ref_c: float) -> ValveHealth:
        h = self.diagnoser.step(meas, x1_ref_c)
        self.timeline.add(h, meas.x1_c, x1_ref_c, meas.u_cmd_kg_s)
        return h

    def write(self, out: Path, source: str, dt_s: float) -> None:
        """diagnosis.png, .md, .json into ``out``."""
        from hrsg_diagnosis.outputs import write_outputs  # lazy: startup

        write_outputs(self.timeline, out, source, self.diagnoser.forecast(), dt_s, [])


def _run(loop: ClosedLoop, staging: Path | None, label: str,
         feed: DiagnosisFeed | None = None) -> RunResult:
    sc = loop.scenario
    progress = Progress(label, sc.n_samples, sc.dt_s)
    act = feed is not None
    if staging is None:
        return loop.run(progress=progress, diagnosis=feed, sensor_fault_action=act)
    return loop.run(progress=progress, trace_csv=staging / f"{label}.trace.csv",
                    diagnosis=feed, sensor_fault_action=act)


def main(args: argparse.Namespace) -> int:
    err = sys.stderr
    if apply_plant_argument(args, "hrsg sim"):
        return 2
    try:
        scenario, node_params = resolve_run_inputs(args.scenario, list(args.overrides),
                                                   args.params)
        model_cfg = load_model_config()
        loop = ClosedLoop(scenario, args.controller, args.formulation, model_cfg=model_cfg,
                          node_params=node_params, node_params_file=args.params,
                          estimator=args.estimator)
        compare = None
        if not args.no_compare and args.controller != COMPARISON_CONTROLLER:
            compare = ClosedLoop(scenario, COMPARISON_CONTROLLER, args.formulation,
                                 model_cfg=model_cfg, node_params=node_params,
                                 node_params_file=args.params, estimator=args.estimator)
        feed = DiagnosisFeed(model_cfg) if args.diagnosis else None
        check_out_dir(args.out, force=args.force, need_bytes=estimate_run_bytes(
            scenario.n_samples, 2 if compare is not None else 1))
    except ConfigError as exc:
        print(f"hrsg sim: error: {exc}", file=err)
        return 2

    staging: Path | None = None
    if scenario.n_samples > STREAM_MIN_SAMPLES:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{args.out.name}.stream-", dir=args.out.parent))
    try:
        result = _run(loop, staging, args.controller, feed)
        ref = _run(compare, staging, COMPARISON_CONTROLLER) if compare is not None else None

        def write(d: Path) -> dict[str, dict[str, Any]]:
            cols = {args.controller: write_run(result, d, args.formulation)}
            if ref is not None:
                cols[COMPARISON_CONTROLLER] = write_run(ref, d / COMPARISON_DIR, args.formulation)
            if feed is not None:
                feed.write(d, f"hrsg sim {scenario.name} (synthetic)", scenario.dt_s)
            if not args.no_plots:
                from hrsg_bringup.plots import plot_paper_figures  # lazy: matplotlib

                plot_paper_figures(
                    result.trace, d, controller=args.controller,
                    subtitle=f"scenario {scenario.name}, formulation {args.formulation}",
                    pid_trace=ref.trace if ref is not None else None, warmup_s=scenario.warmup_s,
                    u_max_kg_s=model_cfg.valve.u_max_kg_s)
            return cols

        where, cols = save_run(args.out, write, force=args.force,
                               warn=lambda line: print(f"hrsg sim: {line}", file=err))
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    print(f"scenario {scenario.name} ({scenario.source}), formulation {args.formulation}, "
          f"{scenario.n_samples} samples of {scenario.dt_s:g} s — synthetic data (hrsg_plant_sim)")
    print(format_table(cols))
    print(f"wrote {where}/metrics.json, trace.csv"
          + ("" if args.no_plots else ", *.png")
          + (f", {COMPARISON_DIR}/" if ref is not None else "")
          + (", diagnosis.png/.md/.json" if feed is not None else "")
          + (f" (figures from every {result.trace_step}th sample)" if result.trace_step > 1
             and not args.no_plots else ""))
    return 0


def run(argv: Sequence[str]) -> int:
    """``hrsg sim`` with an argument list (for tests and scripts)."""
    p = argparse.ArgumentParser(prog="hrsg sim")
    add_arguments(p)
    return main(p.parse_args(list(argv)))
