"""Open-loop replay of recorded measurements through the observer, the PINN and the controller.

``hrsg replay BAG`` and ``hrsg replay-csv FILE`` (:mod:`hrsg_bringup.commands.replay`,
:mod:`hrsg_bringup.commands.replay_csv`) run on this module. A replay feeds the measurements of a
recording (x1, d1..d7, the valve command the DCS gave and the measured valve position) to the
chosen estimators/controller in lockstep, as fast as they go, in OPEN loop: nothing acts on a
plant, the recording's commands stay what they were.

Which node gets what (``nodes`` = any non-empty subset of observer, pinn, controller)
-----------------------------------------------------------------------------------------
Per replay sample k, in the order of docs/CONTRACTS.md:

* observer: ``est_k = smo.step(meas_k, phi_hat_{k-1})`` where phi_hat_{k-1} is the replayed
  PINN's, or — PINN not chosen — the RECORDED /hrsg/fault_estimate of sample k-1; at k = 0 the
  PINN's initial estimate, or the recorded ``state_estimate[0].phi_hat_used``.
* pinn: ``fault_k = pinn.step(meas_k, est_k)`` with the replayed est_k or the RECORDED
  /hrsg/state_estimate of sample k.
* controller: ``rec_k = controller.step(meas_k, est_k, fault_k, x1_ref_k)``, replayed or recorded
  inputs likewise, published in **shadow mode**: on /hrsg/valve_recommendation with
  ``shadow = true``, never on /hrsg/valve_command. Shadow is the only mode of a replay (open
  loop: nothing would act on a command, and a replay graph must never put a command where a
  plant gateway listens). x1_ref: the setpoint schedule of ``--scenario``, else of the bag's
  scenario (``custom_data.hrsg_scenario``), else a constant (``--setpoint-c``, default
  ``setpoint_c`` of config/plant.yaml), read by the node through its ``scenario`` parameter.

A node that is not chosen is replaced by its recorded topic (which a CSV export does not have:
there observer and pinn must both run). Invalid source samples are skipped and the rest
renumbered (:mod:`hrsg_replay.sources`, which also says what the estimators do across
the resulting gap).

Two runners, equal by test
--------------------------
* :func:`replay_inprocess`: the cores called directly (no ROS) — the reference, and what
  :func:`bench_replay` times.
* :func:`run_replay_graph`: the nodes as separate processes (the orchestrator's process
  machinery: :class:`~hrsg_ros.procs.ManagedProcess`, :func:`~hrsg_ros.procs.stop_all`,
  :class:`~hrsg_ros.procs.DomainLease`, its parameter files), fed by
  :mod:`hrsg_replay.player`, outputs collected by an in-process evaluator node and optionally
  recorded by :mod:`hrsg_bags.recorder`. In lockstep it gives the in-process numbers bit for
  bit (tests/ros/test_replay.py).

Analysis (:func:`replay_metrics`)
---------------------------------
* **phi_true** = 1 - valve_pos/u_cmd of the same sample (both describe [t_{k-1}, t_k)), only
  where ``u_cmd >= PHI_TRUE_U_MIN_FRAC * u_max`` (10 % of the range, 0.8 kg/s: the position
  noise 0.04 kg/s then moves the ratio by at most 0.05 per sample, 1 sigma) and the position is
  valid. The noisy ratio is robustified by a centred running MEDIAN over ``PHI_TRUE_WINDOW_S``
  (60 s), defined where at least ``PHI_TRUE_MIN_POINTS`` (20) usable ratios fall in the window
  and the sample itself is usable; a median keeps steps sharp and ignores valve-transient
  outliers. It is a non-causal reference: the estimator is judged against the best
  reconstruction the data allows. Negative values mean more spray than commanded (a leak: an
  additive fault outside the multiplicative model) and are reported, not clipped.
* phi_hat vs phi_true: RMSE, bias, max error; **lag** = the shift tau (0..600 s) minimising the
  RMSE of phi_hat(t) against phi_true(t - tau) (only when phi_true varies, std >= 0.02, and
  the minimum lies inside the range; else null);
  **time to within 0.05**: from the event (phi_true leaves its initial median by more than
  0.05) until |phi_hat - phi_true| <= 0.05 for 60 s on every usable sample.
* With a recorded /hrsg/truth (synthetic bags) the same against the simulator's true phi, and
  the SMO's x2 error.
* **Shadow**: the recommendation of sample k against the DCS's command for the same interval
  [t_k, t_k+1), i.e. ``u_cmd`` of sample k+1 (no gap between them): mean / max difference,
  RMS, correlation, fractions of time the recommendation would spray more / less than the DCS
  by more than ``SHADOW_TOL_FRAC`` of the range (0.5 %, 0.04 kg/s: the position noise).
* **Regression**: where the recording has the signals a node replays (bags of make_bags), the
  replayed values against the recorded ones, float64 exactly by default
  (:func:`compare_with_recording`); a difference is reported with topic, sample, time, field and
  both values (:func:`format_differences`).
"""
from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_core.signals import FaultEstimate, StateEstimate, ValveCommand
from hrsg_core.trace import COLUMNS, Trace, TraceBuilder
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_plant_sim.scenario import Scenario, load_scenario, resolve_scenario
from hrsg_replay.bag_source import BagSource
from hrsg_replay.sources import (
    TOPIC_FAULT,
    TOPIC_MEASUREMENT,
    TOPIC_RECOMMENDATION,
    TOPIC_STATE,
    RecordedSource,
    ReplaySample,
)

OBSERVER = "observer"
PINN = "pinn"
CONTROLLER = "controller"
ALL_NODES: tuple[str, ...] = (OBSERVER, PINN, CONTROLLER)
#: ``--nodes`` name -> ROS node name (the section of config/nodes.yaml).
NODE_ROS_NAMES: dict[str, str] = {OBSERVER: "hrsg_observer", PINN: "hrsg_pinn",
                                  CONTROLLER: "hrsg_controller"}
#: Controllers a replay can run (smc-oracle needs the true phi: not in a replay).
REPLAY_CONTROLLERS: tuple[str, ...] = ("smc", "pid", "pi", "smc-nofault")
FORMULATIONS: tuple[str, ...] = ("paper", "default")

PHI_TRUE_U_MIN_FRAC = 0.10
PHI_TRUE_WINDOW_S = 60.0
PHI_TRUE_MIN_POINTS = 20
PHI_TOL = 0.05
PHI_HOLD_S = 60.0
LAG_MAX_S = 600.0
LAG_MIN_STD = 0.02
SHADOW_TOL_FRAC = 0.005

PLAYER_NODE = "hrsg_player"
PLAYER_MODULE = "hrsg_replay.player"
DIAG_PLAYER_RUN = f"{PLAYER_NODE}: run"
SERVICE_PLAYER_START = f"/{PLAYER_NODE}/start"
EVALUATOR_NODE = "hrsg_replay"
RECORDER_NODE = "hrsg_recorder"


class ReplayError(RuntimeError):
    """A replay cannot run as asked (the message says why and what to change)."""


def parse_nodes(value: str | Sequence[str]) -> tuple[str, ...]:
    """``"observer,pinn"`` (or a list) -> the chosen nodes in canonical order."""
    items = value.split(",") if isinstance(value, str) else list(value)
    names = [s.strip() for s in items if s.strip()]
    unknown = [s for s in names if s not in ALL_NODES]
    if unknown or not names:
        raise ConfigError("--nodes", ",".join(names) or "(empty)",
                          f"choose one or more of {', '.join(ALL_NODES)} (comma separated)")
    return tuple(n for n in ALL_NODES if n in names)


# --------------------------------------------------------------------------------------------
# Configuration and plans
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayConfig:
    """What to replay with. ``scenario``/``setpoint_c``: the controller's setpoint schedule
    (module docstring); ``params_file``: node parameters (default config/nodes.yaml)."""

    nodes: tuple[str, ...] = ALL_NODES
    controller: str = "smc"
    formulation: str = "default"
    scenario: str | None = None
    setpoint_c: float | None = None
    params_file: Path | None = None

    def __post_init__(self) -> None:
        parse_nodes(self.nodes)
        if self.controller not in REPLAY_CONTROLLERS:
            raise ConfigError("--controller", self.controller,
                              f"must be one of {list(REPLAY_CONTROLLERS)} in a replay")
        if self.formulation not in FORMULATIONS:
            raise ConfigError("--formulation", self.formulation, f"must be one of {list(FORMULATIONS)}")
        if self.setpoint_c is not None and not (0.0 <= self.setpoint_c <= 700.0):
            raise ConfigError("--setpoint-c", str(self.setpoint_c), "must be in [0, 700] degC")


@dataclass(frozen=True)
class Feeds:
    """Which inputs come from the recording, and phi_hat_{-1} of the observer."""

    state_from_recording: bool
    fault_from_recording: bool
    initial_phi_hat: float | None      # None: the replayed PINN's initial estimate


def plan_feeds(source: RecordedSource, nodes: Sequence[str]) -> Feeds:
    """Check that every chosen node's inputs exist; raise :class:`ReplayError` if not."""
    chosen = set(nodes)
    need_state = OBSERVER not in chosen and bool(chosen & {PINN, CONTROLLER})
    need_fault = PINN not in chosen and bool(chosen & {OBSERVER, CONTROLLER})
    samples = source.all_samples()
    if not samples:
        raise ReplayError(f"{source.description}: no valid sample to replay "
                          f"({len(source.skipped)} skipped)")
    for what, need, attr, topic in (("observer", need_state, "state", TOPIC_STATE),
                                    ("pinn", need_fault, "fault", TOPIC_FAULT)):
        if not need:
            continue
        missing = [s.index for s in samples if getattr(s, attr) is None]
        if missing:
            raise ReplayError(
                f"{source.description}: the {what} is not among --nodes, so its recorded {topic} "
                f"is needed, but {len(missing)} of {len(samples)} samples lack it (first: replay "
                f"sample {missing[0]}); add {what} to --nodes")
    prior: float | None = None
    if OBSERVER in chosen and PINN not in chosen:
        first = samples[0].state
        if first is None:
            raise ReplayError(f"{source.description}: observer without pinn needs the recorded "
                              f"phi_hat_{{-1}} ({TOPIC_STATE} of sample 0); add pinn to --nodes")
        prior = float(first.phi_hat_used)
    return Feeds(state_from_recording=need_state, fault_from_recording=need_fault,
                 initial_phi_hat=prior)


@dataclass(frozen=True)
class SetpointPlan:
    """The controller's setpoint schedule: a scenario file (the node's ``scenario`` parameter)."""

    scenario: Scenario
    yaml_text: str | None        # a generated constant-setpoint scenario (None: ``file``)
    file: Path | None
    origin: str

    def materialize(self, directory: Path) -> Path:
        """The file the controller node reads (the generated one is written into ``directory``)."""
        if self.file is not None:
            return self.file
        path = Path(directory) / "replay_setpoint.yaml"
        path.write_text(self.yaml_text or "")
        return path

    def reference(self, n: int) -> list[float]:
        """x1_ref of replay samples 0..n-1, by the controller node's rule (the scenario's
        profile sampled at k dt_s of the scenario; the profile itself beyond its length)."""
        sc = self.scenario
        m = sc.n_samples
        sampled = sc.setpoint.sample(np.arange(m) * sc.dt_s).tolist()
        return [sampled[k] if k < m else sc.setpoint.at(k * sc.dt_s) for k in range(n)]


def plan_setpoint(source: RecordedSource, cfg: ReplayConfig,
                  model_cfg: ModelConfig) -> SetpointPlan:
    """``--scenario``, else the bag's scenario, else a constant setpoint (module docstring)."""
    if cfg.scenario is not None:
        file = resolve_scenario(cfg.scenario).resolve()
        return SetpointPlan(load_scenario(file), None, file, f"--scenario {cfg.scenario}")
    name = getattr(source, "custom_data", {}).get("hrsg_scenario") if cfg.setpoint_c is None else None
    if name:
        try:
            file = resolve_scenario(name).resolve()
            return SetpointPlan(load_scenario(file), None, file,
                                f"scenario {name} named by the bag's custom_data")
        except ConfigError:
            pass
    value = cfg.setpoint_c if cfg.setpoint_c is not None else model_cfg.setpoint_c
    dt = source.dt_s
    n = max(2, source.n_samples + 1)
    doc = {"name": "replay_setpoint", "duration_s": float(n * dt), "dt_s": float(dt),
           "setpoint_c": float(value)}
    text = ("# Written by hrsg replay: the controller's constant setpoint (only the setpoint "
            "is read).\n" + yaml.safe_dump(doc, sort_keys=False))
    with tempfile.TemporaryDirectory(prefix="hrsg-setpoint-") as tmp:
        path = Path(tmp) / "replay_setpoint.yaml"
        path.write_text(text)
        scenario = load_scenario(path)
    origin = ("--setpoint-c" if cfg.setpoint_c is not None else
              f"setpoint_c of {model_cfg.source}") + f" = {value:g} degC (constant)"
    return SetpointPlan(scenario, text, None, origin)


def load_replay_params(cfg: ReplayConfig) -> dict[str, dict[str, Any]]:
    """The node parameters (observer, PINN, controller) of a replay."""
    from hrsg_harness.closed_loop import load_node_params

    return load_node_params(cfg.params_file)


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------
@dataclass
class ReplayResult:
    """One replay: inputs, per-sample outputs (replayed or fed from the recording), timing."""

    source: RecordedSource
    cfg: ReplayConfig
    feeds: Feeds
    setpoint: SetpointPlan
    samples: list[ReplaySample]
    states: list[StateEstimate | None]
    faults: list[FaultEstimate | None]
    recommendations: list[ValveCommand | None] | None
    reference_c: list[float]
    wall_s: float
    runner: str
    model_cfg: ModelConfig
    timings_ns: dict[str, np.ndarray] | None = None
    graph: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return len(self.samples)

    def produced(self, node: str) -> bool:
        return node in self.cfg.nodes

    @property
    def simulated_s(self) -> float:
        """Length of the replayed stretch in recording time, s."""
        if not self.samples:
            return 0.0
        return self.samples[-1].meas.t_s - self.samples[0].meas.t_s + self.samples[-1].meas.dt_s

    @property
    def rtf(self) -> float | None:
        """Recording seconds replayed per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else None


def replay_inprocess(source: RecordedSource, cfg: ReplayConfig, *,
                     model_cfg: ModelConfig | None = None,
                     node_params: Mapping[str, Mapping[str, Any]] | None = None,
                     timed: bool = False) -> ReplayResult:
    """The reference replay: the cores called directly in the order of the module docstring."""
    from hrsg_controller.factory import make_controller
    from hrsg_observer.smo import SmoConfig, make_observer
    from hrsg_pinn.estimator import make_estimator

    mc = model_cfg if model_cfg is not None else load_model_config()
    params = dict(node_params) if node_params is not None else load_replay_params(cfg)
    pfile: str | Path = cfg.params_file if cfg.params_file is not None else config_path("nodes.yaml")
    feeds = plan_feeds(source, cfg.nodes)
    setpoint = plan_setpoint(source, cfg, mc)
    samples = source.all_samples()
    n = len(samples)
    ref = setpoint.reference(n)
    chosen = set(cfg.nodes)
    SmoConfig.from_params(params["hrsg_observer"], pfile)
    pinn = (make_estimator(mc, params["hrsg_pinn"], formulation=cfg.formulation, file=pfile)
            if PINN in chosen else None)
    ctrl = (make_controller(cfg.controller, cfg.formulation, params["hrsg_controller"], mc,
                            file=pfile) if CONTROLLER in chosen else None)
    prior = pinn.phi_hat if pinn is not None else feeds.initial_phi_hat
    states: list[StateEstimate | None] = []
    faults: list[FaultEstimate | None] = []
    recs: list[ValveCommand | None] | None = [] if ctrl is not None else None
    clock = time.perf_counter_ns
    tim = {c: np.zeros(n, dtype=np.int64) for c in ("smo", "pinn", "controller")} if timed else None
    smo = None
    t0 = time.perf_counter()
    for i, s in enumerate(samples):
        meas = s.meas
        c0 = clock()
        if OBSERVER in chosen:
            if smo is None:
                smo = make_observer(mc, meas, params["hrsg_observer"], file=pfile)
            prev = faults[i - 1] if i > 0 else None
            phi_prev = prior if prev is None else prev.phi_hat
            est = smo.step(meas, float(phi_prev))
        else:
            est = s.state
        c1 = clock()
        fault = pinn.step(meas, est) if pinn is not None else s.fault
        c2 = clock()
        if ctrl is not None and recs is not None:
            recs.append(replace(ctrl.step(meas, est, fault, ref[i]), shadow=True))
        c3 = clock()
        states.append(est)
        faults.append(fault)
        if tim is not None:
            tim["smo"][i], tim["pinn"][i], tim["controller"][i] = c1 - c0, c2 - c1, c3 - c2
    wall = time.perf_counter() - t0
    return ReplayResult(source=source, cfg=cfg, feeds=feeds, setpoint=setpoint, samples=samples,
                        states=states, faults=faults, recommendations=recs, reference_c=ref,
                        wall_s=wall, runner="in-process", model_cfg=mc, timings_ns=tim)


# --------------------------------------------------------------------------------------------
# Comparison with the recording (regression) and between runners
# --------------------------------------------------------------------------------------------
#: Fields compared per signal kind (a recommendation is compared with the recorded command
#: without ``shadow``, which differs by design).
COMPARED_FIELDS: dict[str, tuple[str, ...]] = {
    TOPIC_STATE: ("x1_hat_c", "x2_hat_c", "e1_c", "phi_hat_used", "valid"),
    TOPIC_FAULT: ("phi_hat", "confidence", "learning_active", "loss", "excitation_kg_s", "status"),
    TOPIC_RECOMMENDATION: ("u_kg_s", "v_unclamped_kg_s", "phi_hat_used", "mode", "saturated"),
}


@dataclass(frozen=True)
class Difference:
    """One field of one sample that differs."""

    topic: str
    index: int
    source_index: int
    t_s: float
    field: str
    expected: Any
    got: Any

    def text(self, expected_label: str = "recorded", got_label: str = "replayed") -> str:
        where = f"{self.topic} sample {self.index} (t = {self.t_s:g} s"
        where += f", source sample {self.source_index})" if self.source_index != self.index else ")"
        line = (f"{where}: {self.field} {expected_label} {_show(self.expected)}, "
                f"{got_label} {_show(self.got)}")
        if _is_num(self.expected) and _is_num(self.got):
            line += f" (difference {float(self.got) - float(self.expected):+.3e})"
        return line


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _show(v: Any) -> str:
    return repr(float(v)) if isinstance(v, float) else repr(v)


def _equal(a: Any, b: Any, rtol: float, atol: float) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        if rtol == 0.0 and atol == 0.0:
            return a == b
        return abs(a - b) <= atol + rtol * abs(a)
    return a == b


def compare_streams(topic: str, expected: Sequence[Any], got: Sequence[Any],
                    samples: Sequence[ReplaySample], *, rtol: float = 0.0,
                    atol: float = 0.0) -> list[Difference]:
    """Every differing field of ``got`` against ``expected``, sample by sample.

    Default tolerance 0: float64 values must be identical (NaN equals NaN). A missing signal
    is a difference of field ``(message)``.
    """
    diffs: list[Difference] = []
    names = COMPARED_FIELDS[topic]
    for i, s in enumerate(samples):
        a = expected[i] if i < len(expected) else None
        b = got[i] if i < len(got) else None
        if a is None or b is None:
            if a is not b:
                diffs.append(Difference(topic, s.index, s.source_index, s.meas.t_s, "(message)",
                                        "present" if a is not None else "missing",
                                        "present" if b is not None else "missing"))
            continue
        for name in names:
            va, vb = getattr(a, name), getattr(b, name)
            if not _equal(va, vb, rtol, atol):
                diffs.append(Difference(topic, s.index, s.source_index, s.meas.t_s, name, va, vb))
    return diffs


def format_differences(diffs: Sequence[Difference], compared: Mapping[str, int], *,
                       expected_label: str = "recorded", got_label: str = "replayed",
                       tolerance: str = "float64 identical", limit: int = 8) -> str:
    """A failure message: which topics moved, the first differences with time and values."""
    if not diffs:
        return (f"{got_label} equals {expected_label} ({tolerance}) on "
                + ", ".join(f"{t} ({n} samples)" for t, n in compared.items()))
    by_topic: dict[str, list[Difference]] = {}
    for d in diffs:
        by_topic.setdefault(d.topic, []).append(d)
    lines = [f"{got_label} differs from {expected_label} (tolerance: {tolerance}):"]
    for topic, ds in by_topic.items():
        samples = sorted({d.index for d in ds})
        fields_ = sorted({d.field for d in ds})
        lines.append(f"  {topic}: {len(ds)} values in {len(samples)} of {compared.get(topic, '?')} "
                     f"samples differ (fields {', '.join(fields_)}); first at sample "
                     f"{samples[0]} (t = {ds[0].t_s:g} s)")
        for d in ds[:limit]:
            lines.append("    " + d.text(expected_label, got_label))
        if len(ds) > limit:
            lines.append(f"    ... {len(ds) - limit} more")
    return "\n".join(lines)


@dataclass(frozen=True)
class Comparison:
    """Result of :func:`compare_with_recording` / :func:`compare_results`.

    ``not_compared``: topic -> why it was not compared (e.g. the replay's controller is not the
    one that made the recording)."""

    differences: tuple[Difference, ...]
    compared: dict[str, int]
    message: str
    not_compared: dict[str, str] = field(default_factory=dict)

    @property
    def identical(self) -> bool:
        return not self.differences

    def max_abs_diff(self) -> dict[str, float]:
        """Per topic, the largest |got - expected| over numeric fields (0.0 if identical;
        inf where a flag, string or NaN-ness differs)."""
        out = {t: 0.0 for t in self.compared}
        for d in self.differences:
            if _is_num(d.expected) and _is_num(d.got) and not (
                    isinstance(d.expected, float) and math.isnan(d.expected)) and not (
                    isinstance(d.got, float) and math.isnan(d.got)):
                out[d.topic] = max(out[d.topic], abs(float(d.got) - float(d.expected)))
            else:
                out[d.topic] = math.inf
        return out


def recording_config(source: RecordedSource) -> tuple[str | None, str | None]:
    """(controller, formulation) that made the recording, from the bag's custom_data (None:
    unknown, e.g. a bag recorded by ``hrsg run --record`` or a CSV)."""
    custom = getattr(source, "custom_data", {}) or {}
    return custom.get("hrsg_controller"), custom.get("hrsg_formulation")


def compare_with_recording(result: ReplayResult, *, rtol: float = 0.0,
                           atol: float = 0.0) -> Comparison:
    """Replayed signals against the recording's, where that is a regression check: the
    recording has the signal, and the replay runs the configuration that made it (the PINN's
    formulation — which also feeds the observer — and the controller, per the bag's
    ``custom_data``; unknown counts as equal)."""
    samples = result.samples
    rec_ctrl, rec_form = recording_config(result.source)
    cfg = result.cfg
    form_ok = rec_form is None or rec_form == cfg.formulation
    ctrl_ok = rec_ctrl is None or rec_ctrl == cfg.controller
    diffs: list[Difference] = []
    compared: dict[str, int] = {}
    skipped: dict[str, str] = {}
    form_why = f"formulation {cfg.formulation} replayed, recording made with {rec_form}"
    pairs = []
    if result.produced(OBSERVER) and any(s.state is not None for s in samples):
        if form_ok or not result.produced(PINN):
            pairs.append((TOPIC_STATE, [s.state for s in samples], result.states))
        else:
            skipped[TOPIC_STATE] = form_why
    if result.produced(PINN) and any(s.fault is not None for s in samples):
        if form_ok:
            pairs.append((TOPIC_FAULT, [s.fault for s in samples], result.faults))
        else:
            skipped[TOPIC_FAULT] = form_why
    if result.recommendations is not None and any(s.command is not None for s in samples):
        if ctrl_ok and form_ok:
            pairs.append((TOPIC_RECOMMENDATION, [s.command for s in samples],
                          result.recommendations))
        else:
            skipped[TOPIC_RECOMMENDATION] = (
                f"controller {cfg.controller}/{cfg.formulation} replayed, recording made with "
                f"{rec_ctrl}/{rec_form}: a shadow comparison, not a regression")
    for topic, expected, got in pairs:
        compared[topic] = len(samples)
        diffs += compare_streams(topic, expected, got, samples, rtol=rtol, atol=atol)
    tol = "float64 identical" if rtol == 0.0 and atol == 0.0 else f"rtol {rtol:g}, atol {atol:g}"
    msg = format_differences(diffs, compared, tolerance=tol) if compared else \
        "nothing to compare: the recording has none of the replayed nodes' outputs"
    if skipped:
        msg += "\n  not compared: " + "; ".join(f"{t} ({why})" for t, why in skipped.items())
    return Comparison(tuple(diffs), compared, msg, skipped)


def compare_results(reference: ReplayResult, other: ReplayResult, *, rtol: float = 0.0,
                    atol: float = 0.0) -> Comparison:
    """Two replays of the same source (e.g. graph against in-process), replayed nodes only."""
    samples = reference.samples
    diffs: list[Difference] = []
    compared: dict[str, int] = {}
    for node, topic, a, b in ((OBSERVER, TOPIC_STATE, reference.states, other.states),
                              (PINN, TOPIC_FAULT, reference.faults, other.faults),
                              (CONTROLLER, TOPIC_RECOMMENDATION, reference.recommendations or [],
                               other.recommendations or [])):
        if reference.produced(node):
            compared[topic] = len(samples)
            diffs += compare_streams(topic, a, b, samples, rtol=rtol, atol=atol)
    if len(other.samples) != len(samples):
        diffs.append(Difference(TOPIC_MEASUREMENT, len(samples), len(samples), math.nan,
                                "(sample count)", len(samples), len(other.samples)))
    tol = "float64 identical" if rtol == 0.0 and atol == 0.0 else f"rtol {rtol:g}, atol {atol:g}"
    msg = format_differences(diffs, compared, expected_label=reference.runner,
                             got_label=other.runner, tolerance=tol)
    return Comparison(tuple(diffs), compared, msg)


# --------------------------------------------------------------------------------------------
# Trace and analysis
# --------------------------------------------------------------------------------------------
#: Columns a replay trace adds after :data:`hrsg_core.trace.COLUMNS`.
REPLAY_COLUMNS: tuple[str, ...] = ("source_index", "u_rec_kg_s", "phi_true_raw", "phi_true",
                                   "phi_true_usable")


def phi_true_series(t_s: np.ndarray, u_cmd_kg_s: np.ndarray, valve_pos_kg_s: np.ndarray,
                    valve_pos_valid: np.ndarray, u_max_kg_s: float, *,
                    u_min_frac: float = PHI_TRUE_U_MIN_FRAC, window_s: float = PHI_TRUE_WINDOW_S,
                    min_points: int = PHI_TRUE_MIN_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(raw ratio, robust smoothed phi_true, usable mask) — see the module docstring.

    ``raw = 1 - valve_pos/u_cmd`` where ``u_cmd >= u_min_frac * u_max`` and the position is
    valid (NaN elsewhere); ``smooth`` = centred running median of ``raw`` over ``window_s``,
    where the sample is usable and >= ``min_points`` usable ratios are in the window.
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(u_cmd_kg_s, dtype=float)
    pos = np.asarray(valve_pos_kg_s, dtype=float)
    ok = np.asarray(valve_pos_valid, dtype=bool) & np.isfinite(pos) & np.isfinite(u) & \
        (u >= u_min_frac * u_max_kg_s)
    raw = np.full(t.shape, np.nan)
    raw[ok] = 1.0 - pos[ok] / u[ok]
    smooth = np.full(t.shape, np.nan)
    half = 0.5 * window_s
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    csum = np.concatenate(([0], np.cumsum(ok)))
    for i in np.flatnonzero(ok):
        a, b = lo[i], hi[i]
        if csum[b] - csum[a] >= min_points:
            seg = raw[a:b]
            smooth[i] = float(np.median(seg[np.isfinite(seg)]))
    return raw, smooth, np.isfinite(smooth)


def build_trace(result: ReplayResult) -> Trace:
    """trace.csv of a replay: the columns of ``hrsg sim`` where they exist, plus
    :data:`REPLAY_COLUMNS`.

    ``u_cmd_kg_s`` (row k) is the DCS's command for [t_k, t_k+1) (``u_cmd`` of sample k+1,
    NaN on the last row and before a gap); the recommendation is ``u_rec_kg_s`` and the
    command-derived columns ``v_unclamped_kg_s``, ``phi_hat_used``, ``mode``, ``saturated`` are
    the recommendation's. Truth columns only where the recording has /hrsg/truth; ``x1_ref_c``
    is the controller's setpoint when it does not.
    """
    n = result.n_samples
    b = TraceBuilder(n)
    for i, s in enumerate(result.samples):
        b.record_measurement(s.meas)
        if s.truth is not None:
            b.record_truth(s.truth)
        st, fa = result.states[i], result.faults[i]
        if st is not None:
            b.record_state(st)
        if fa is not None:
            b.record_fault(fa)
        if result.recommendations is not None and result.recommendations[i] is not None:
            b.record_command(result.recommendations[i])
    closing = result.source.closing_truth()
    if closing is not None and closing.sample_index == n:
        b.record_truth(closing)
    tr = b.build()
    data = dict(tr.data)
    u_next = data["u_meas_cmd_kg_s"][1:]
    contiguous = np.isclose(np.diff(data["t_s"]), data_dt(result), rtol=1e-6, atol=1e-9)
    dcs = np.full(n, np.nan)
    if n > 1:
        dcs[:-1] = np.where(contiguous, u_next, np.nan)
    data["u_rec_kg_s"] = data["u_cmd_kg_s"].copy()
    data["u_cmd_kg_s"] = dcs
    if not any(s.truth is not None for s in result.samples):
        data["x1_ref_c"] = np.asarray(result.reference_c, dtype=float)
    data["source_index"] = np.array([s.source_index for s in result.samples], dtype=np.int64)
    raw, smooth, usable = phi_true_series(data["t_s"], data["u_meas_cmd_kg_s"],
                                          data["valve_pos_kg_s"], data["valve_pos_valid"],
                                          result.model_cfg.valve.u_max_kg_s)
    data["phi_true_raw"], data["phi_true"], data["phi_true_usable"] = raw, smooth, usable
    return Trace(data=data, columns=COLUMNS + REPLAY_COLUMNS)


def data_dt(result: ReplayResult) -> float:
    return float(result.source.dt_s)


def _rmse(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def lag_minimising_rmse(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, dt_s: float,
                        max_lag_s: float = LAG_MAX_S) -> tuple[float | None, float | None]:
    """The shift tau in [0, max_lag_s] minimising RMSE(est(t) - ref(t - tau)) and that RMSE.

    Uses sample shifts (uniform ``t_s`` assumed; a replay with gaps shifts by samples). Only
    shifts that keep at least half of the usable pairs count. None when ``ref`` does not vary
    (std < LAG_MIN_STD over its usable samples) or the best shift is the end of the range
    (no minimum inside it: no meaningful lag).
    """
    ok = np.isfinite(ref) & np.isfinite(est)
    if ok.sum() < 10 or float(np.nanstd(ref[ok])) < LAG_MIN_STD:
        return None, None
    best: tuple[float, float] | None = None
    n0 = ok.sum()
    for j in range(0, int(max_lag_s / dt_s) + 1):
        a = est[j:]
        r = ref[:len(ref) - j] if j else ref
        m = np.isfinite(a) & np.isfinite(r)
        if m.sum() < 0.5 * n0:
            break
        e = float(np.sqrt(np.mean((a[m] - r[m]) ** 2)))
        if best is None or e < best[1] - 1e-15:
            best = (j * dt_s, e)
    if best is None or best[0] >= max_lag_s:
        return None, None          # no minimum inside the search range: no meaningful lag
    return best[0], best[1]


def time_to_within(t_s: np.ndarray, est: np.ndarray, ref: np.ndarray, *, tol: float = PHI_TOL,
                   hold_s: float = PHI_HOLD_S) -> dict[str, Any]:
    """Event = first usable t where ``ref`` leaves its initial median (first 120 s of usable
    samples) by more than ``tol``; then the time until |est - ref| <= tol on every usable
    sample for ``hold_s``. Values None when there is no event / it never settles."""
    ok = np.isfinite(ref) & np.isfinite(est)
    out: dict[str, Any] = {"t_event_s": None, "time_to_within_s": None, "tol": tol,
                           "hold_s": hold_s, "status": "no_event"}
    if ok.sum() < 2:
        return out
    t_ok = t_s[ok]
    base_mask = ok & (t_s <= t_ok[0] + 120.0)
    base = float(np.median(ref[base_mask]))
    dep = np.flatnonzero(ok & (np.abs(ref - base) > tol))
    if dep.size == 0:
        return out
    i_ev = int(dep[0])
    t_ev = float(t_s[i_ev])
    out["t_event_s"] = t_ev
    out["status"] = "not_within"
    err_ok = ok & (np.abs(est - ref) <= tol)
    bad = np.concatenate(([0], np.cumsum(ok & ~err_ok)))
    t_last = float(t_s[ok][-1])
    for i in np.flatnonzero(err_ok & (t_s >= t_ev)):
        if t_s[i] + hold_s > t_last:
            break
        j = int(np.searchsorted(t_s, t_s[i] + hold_s, side="right"))
        if bad[j] - bad[i] == 0:
            out["time_to_within_s"] = float(t_s[i] - t_ev)
            out["status"] = "within"
            break
    return out


def phi_metrics(trace: Trace, ref_col: str, dt_s: float) -> dict[str, Any]:
    """phi_hat against ``trace[ref_col]`` (phi_true or the simulator's phi)."""
    est = trace["phi_hat"]
    ref = trace[ref_col]
    t = trace["t_s"]
    ok = np.isfinite(est) & np.isfinite(ref)
    err = est[ok] - ref[ok]
    lag, rmse_lag = lag_minimising_rmse(t, est, ref, dt_s)
    doc: dict[str, Any] = {
        "reference": ref_col,
        "n_compared": int(ok.sum()),
        "frac_compared": float(ok.sum() / max(1, len(t))),
        "rmse": _rmse(err),
        "bias": float(err.mean()) if err.size else None,
        "max_abs_err": float(np.abs(err).max()) if err.size else None,
        "ref_min": float(ref[ok].min()) if ok.any() else None,
        "ref_max": float(ref[ok].max()) if ok.any() else None,
        "lag_s": lag, "rmse_at_lag": rmse_lag,
    }
    doc.update(time_to_within(t, est, ref))
    return doc


def shadow_metrics(trace: Trace, u_max_kg_s: float, tol_frac: float = SHADOW_TOL_FRAC) -> dict[str, Any]:
    """Recommendation (``u_rec_kg_s``) against the DCS command of the same interval
    (``u_cmd_kg_s``): see the module docstring."""
    rec, dcs = trace["u_rec_kg_s"], trace["u_cmd_kg_s"]
    ok = np.isfinite(rec) & np.isfinite(dcs)
    tol = tol_frac * u_max_kg_s
    doc: dict[str, Any] = {"n_compared": int(ok.sum()), "tolerance_kg_s": tol,
                           "pairing": "recommendation of sample k vs DCS u_cmd of sample k+1 "
                                      "(both for [t_k, t_k+1))"}
    if not ok.any():
        return doc
    d = rec[ok] - dcs[ok]
    corr = None
    if np.std(rec[ok]) > 0 and np.std(dcs[ok]) > 0:
        corr = float(np.corrcoef(rec[ok], dcs[ok])[0, 1])
    doc.update({
        "mean_diff_kg_s": float(d.mean()), "mean_abs_diff_kg_s": float(np.abs(d).mean()),
        "max_abs_diff_kg_s": float(np.abs(d).max()), "rms_diff_kg_s": float(np.sqrt(np.mean(d * d))),
        "correlation": corr,
        "frac_more_spray": float((d > tol).mean()), "frac_less_spray": float((d < -tol).mean()),
        "frac_same": float((np.abs(d) <= tol).mean()),
        "mean_rec_kg_s": float(rec[ok].mean()), "mean_dcs_kg_s": float(dcs[ok].mean()),
    })
    return doc


def replay_metrics(result: ReplayResult, trace: Trace | None = None,
                   comparison: Comparison | None = None) -> dict[str, Any]:
    """The replay's metrics.json document (module docstring)."""
    tr = trace if trace is not None else build_trace(result)
    src = result.source
    dt = data_dt(result)
    u_max = result.model_cfg.valve.u_max_kg_s
    doc: dict[str, Any] = {
        "data": ("synthetic" if src.synthetic else "plant data") + f" — {src.description}",
        "replay": {"runner": result.runner, "source_kind": src.kind, "nodes": list(result.cfg.nodes),
                   "controller": result.cfg.controller if CONTROLLER in result.cfg.nodes else None,
                   "formulation": result.cfg.formulation, "shadow": True,
                   "fed_from_recording": [t for t, f in ((TOPIC_STATE, result.feeds.state_from_recording),
                                                         (TOPIC_FAULT, result.feeds.fault_from_recording)) if f],
                   "initial_phi_hat": result.feeds.initial_phi_hat,
                   "setpoint": result.setpoint.origin},
        "n_samples": result.n_samples, "dt_s": dt,
        "skipped_samples": len(src.skipped),
        "skipped_by_reason": _count_by(s.reason for s in src.skipped),
        "gaps": [{"after_sample": g.after_index, "t_before_s": g.t_before_s,
                  "t_after_s": g.t_after_s, "missing_samples": g.missing_samples}
                 for g in src.gaps()],
        "wall_s": result.wall_s, "recording_s": result.simulated_s, "rtf": result.rtf,
        "phi_true": {"definition": "1 - valve_pos_kg_s / u_cmd_kg_s (same sample)",
                     "u_min_kg_s": PHI_TRUE_U_MIN_FRAC * u_max,
                     "u_min_frac_of_range": PHI_TRUE_U_MIN_FRAC,
                     "smoothing": f"centred running median over {PHI_TRUE_WINDOW_S:g} s, "
                                  f">= {PHI_TRUE_MIN_POINTS} usable ratios",
                     "frac_usable": float(np.mean(tr["phi_true_usable"])) if len(tr) else 0.0},
    }
    if result.produced(PINN) or result.feeds.fault_from_recording:
        doc["phi_hat_vs_phi_true"] = phi_metrics(tr, "phi_true", dt)
        if np.isfinite(tr["phi"]).any():
            doc["phi_hat_vs_truth"] = phi_metrics(tr, "phi", dt)
    if result.produced(OBSERVER) and np.isfinite(tr["x2_c"]).any():
        e = tr["x2_hat_c"] - tr["x2_c"]
        doc["x2_rmse_c"] = _rmse(e)
    if result.recommendations is not None:
        doc["shadow"] = shadow_metrics(tr, u_max)
    cmp_ = comparison if comparison is not None else compare_with_recording(result)
    if cmp_.compared or cmp_.not_compared:
        doc["regression"] = {"identical": cmp_.identical, "tolerance": "float64 identical",
                             "compared": cmp_.compared, "max_abs_diff": cmp_.max_abs_diff(),
                             "n_differences": len(cmp_.differences),
                             "not_compared": cmp_.not_compared,
                             "first_differences": [d.text() for d in cmp_.differences[:5]]}
    if result.timings_ns is not None:
        from hrsg_harness.closed_loop import percentiles_us

        doc["timings_us"] = {k: percentiles_us(v) for k, v in result.timings_ns.items()
                             if k == "smo" and result.produced(OBSERVER)
                             or k == "pinn" and result.produced(PINN)
                             or k == "controller" and result.produced(CONTROLLER)}
    if result.graph:
        doc["graph"] = result.graph
    return doc


def _count_by(items: Iterable[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for it in items:
        out[it] = out.get(it, 0) + 1
    return out


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------
REPLAY_FIGURES: tuple[str, ...] = ("phi_hat_vs_phi_true.png", "x_estimates.png",
                                   "shadow_command.png")


def plot_replay(trace: Trace, out_dir: str | Path, *, title: str, u_max_kg_s: float,
                with_phi: bool, with_observer: bool, with_shadow: bool, dpi: int = 110) -> list[Path]:
    """The replay figures (the paper's phi_hat-vs-phi_true figure first)."""
    from hrsg_bringup import plots

    plt = plots.plt
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scale, tlabel = plots._time_scale(trace)
    t = trace["t_s"] / scale
    paths: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)

    if with_phi:
        fig, ax = plt.subplots(figsize=(7.5, 3.8))
        ax.plot(t, trace["phi_true_raw"], ".", ms=1.5, color="0.65",
                label="1 - pos/cmd (raw, u_cmd >= 10 % range)")
        ax.plot(t, trace["phi_true"], color="k", lw=1.4, label="phi_true (60 s running median)")
        if np.isfinite(trace["phi"]).any():
            ax.plot(t, trace["phi"], color="tab:green", lw=0.9, ls="--", label="phi (simulator truth)")
        ax.plot(t, trace["phi_hat"], color="tab:red", lw=1.1, label="phi_hat (PINN)")
        lo = min(-0.05, float(np.nanmin(trace["phi_true"])) - 0.05) if np.isfinite(trace["phi_true"]).any() else -0.05
        ax.set_ylim(max(lo, -2.0), 1.05)
        if lo < -0.1:
            ax.axhline(0.0, color="0.3", lw=0.6)
            ax.text(0.01, 0.03, "phi_true < 0: more spray than commanded (a leak: additive "
                    "fault, outside the multiplicative model)", transform=ax.transAxes, fontsize=7)
        ax.set_xlabel(tlabel)
        ax.set_ylabel("loss of effectiveness")
        ax.legend(loc="best", fontsize=7)
        ax.set_title(f"phi_hat vs phi_true = 1 - u_actual/u_cmd\n{title}", fontsize=9)
        save(fig, REPLAY_FIGURES[0])
    if with_observer:
        fig, ax = plt.subplots(figsize=(7.5, 3.8))
        ax.plot(t, trace["x1_meas_c"], color="0.6", lw=0.6, label="x1 measured")
        ax.plot(t, trace["x1_hat_c"], color="tab:blue", lw=0.9, label="x1_hat (SMO)")
        if np.isfinite(trace["x2_c"]).any():
            ax.plot(t, trace["x2_c"], color="k", lw=1.2, label="x2 (simulator truth)")
        ax.plot(t, trace["x2_hat_c"], color="tab:purple", lw=0.9, ls="--", label="x2_hat (SMO)")
        ax.set_xlabel(tlabel)
        ax.set_ylabel("temperature, degC")
        ax.legend(loc="best", fontsize=7)
        ax.set_title(f"SMO estimates\n{title}", fontsize=9)
        save(fig, REPLAY_FIGURES[1])
    if with_shadow:
        fig, ax = plt.subplots(figsize=(7.5, 3.8))
        ax.step(t, trace["u_cmd_kg_s"], where="post", color="k", lw=1.1, label="DCS command")
        ax.step(t, trace["u_rec_kg_s"], where="post", color="tab:orange", lw=0.9,
                label="recommendation (shadow)")
        ax.axhline(u_max_kg_s, color="0.5", lw=0.6, ls=":", label="valve range")
        ax.set_xlabel(tlabel)
        ax.set_ylabel("spray, kg/s")
        ax.legend(loc="best", fontsize=7)
        ax.set_title(f"Shadow mode: recommended vs DCS valve command\n{title}", fontsize=9)
        save(fig, REPLAY_FIGURES[2])
    return paths


def write_replay_outputs(result: ReplayResult, out: str | Path, *, plots: bool = True,
                         comparison: Comparison | None = None,
                         extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """metrics.json, trace.csv and the figures into ``out`` (atomically). Returns the metrics."""
    from hrsg_core.metrics import write_metrics_json
    from hrsg_core.rundir import atomic_run_dir
    from hrsg_core.trace import write_trace_csv

    tr = build_trace(result)
    doc = replay_metrics(result, tr, comparison)
    if extra:
        doc.update(extra)
    with atomic_run_dir(out) as tmp:
        write_metrics_json(doc, tmp / "metrics.json")
        write_trace_csv(tr, tmp / "trace.csv")
        if plots:
            label = ("SYNTHETIC data" if result.source.synthetic else "plant data") + \
                f", {result.source.description.split(' — ')[0]}, replay ({result.runner})"
            plot_replay(tr, tmp, title=label, u_max_kg_s=result.model_cfg.valve.u_max_kg_s,
                        with_phi=PINN in result.cfg.nodes or result.feeds.fault_from_recording,
                        with_observer=OBSERVER in result.cfg.nodes,
                        with_shadow=result.recommendations is not None)
    return doc


def write_replay_bag(result: ReplayResult, bag_dir: str | Path) -> Path:
    """The in-process replay's inputs and outputs as a bag (measurement, /clock, the replayed
    nodes' topics; the controller's on /hrsg/valve_recommendation), stamped with sample times."""
    from rosgraph_msgs.msg import Clock

    from hrsg_bags.bagio import BagWriter, OfferedQos, TopicSpec
    from hrsg_bringup.tools.make_bags import DeterministicCdr
    from hrsg_ros import convert as convert

    cdr = DeterministicCdr()
    topics = {"/clock": "rosgraph_msgs/msg/Clock",
              TOPIC_MEASUREMENT: "hrsg_msgs/msg/PlantMeasurement"}
    if result.produced(OBSERVER):
        topics[TOPIC_STATE] = "hrsg_msgs/msg/StateEstimate"
    if result.produced(PINN):
        topics[TOPIC_FAULT] = "hrsg_msgs/msg/FaultEstimate"
    if result.recommendations is not None:
        topics[TOPIC_RECOMMENDATION] = "hrsg_msgs/msg/ValveCommand"
    writer = BagWriter(bag_dir, compression="lz4", chunk_size_bytes=256 * 1024,
                       custom_data={"hrsg_replay_of": result.source.description,
                                    "hrsg_synthetic": str(result.source.synthetic).lower(),
                                    "hrsg_nodes": ",".join(result.cfg.nodes)})
    try:
        for name, typ in topics.items():
            writer.add_topic(TopicSpec.local(name, typ, [OfferedQos(
                durability="volatile" if name == "/clock" else "transient_local")]))
        for i, s in enumerate(result.samples):
            t = s.meas.t_s
            ns = convert.stamp_nanoseconds(convert.stamp_from_seconds(t))
            msgs = [("/clock", Clock(clock=convert.stamp_from_seconds(t))),
                    (TOPIC_MEASUREMENT, convert.measurement_to_msg(s.meas))]
            if TOPIC_STATE in topics and result.states[i] is not None:
                msgs.append((TOPIC_STATE, convert.state_to_msg(result.states[i], t)))
            if TOPIC_FAULT in topics and result.faults[i] is not None:
                msgs.append((TOPIC_FAULT, convert.fault_to_msg(result.faults[i], t)))
            if result.recommendations is not None and result.recommendations[i] is not None:
                msgs.append((TOPIC_RECOMMENDATION, convert.command_to_msg(result.recommendations[i], t)))
            for name, msg in msgs:
                writer.write(name, cdr.serialize(msg), ns, publish_time_ns=ns)
    except BaseException:
        writer.abort()
        raise
    writer.close()
    return Path(bag_dir)


# --------------------------------------------------------------------------------------------
# Benchmark section
# --------------------------------------------------------------------------------------------
BENCH_BAG = "pareh_sar_valve_degradation_1h"


def bench_replay(opt: Any = None) -> dict[str, Any]:
    """``hrsg bench`` section: the 1-hour bag through observer + PINN in lockstep (in-process),
    as a real-time factor, next to the harness's closed loop on the same scenario.

    ``opt`` (hrsg_bringup.commands.bench.BenchOptions) is accepted for the section signature; its
    formulation is used, the bag and scenario are fixed (bags/pareh_sar_valve_degradation_1h).
    """
    from hrsg_bringup.tools.make_bags import bags_dir
    from hrsg_harness.closed_loop import ClosedLoop, percentiles_us

    formulation = getattr(opt, "formulation", "default") if opt is not None else "default"
    bag = bags_dir() / BENCH_BAG
    t0 = time.perf_counter()
    source = BagSource(bag)
    read_s = time.perf_counter() - t0
    cfg = ReplayConfig(nodes=(OBSERVER, PINN), formulation=formulation)
    res = replay_inprocess(source, cfg, timed=True)
    cmp_ = compare_with_recording(res)
    scenario = load_scenario(source.custom_data.get("hrsg_scenario", BENCH_BAG))
    harness = ClosedLoop(scenario, source.custom_data.get("hrsg_controller", "smc"), formulation).run()
    assert res.timings_ns is not None
    return {
        "data": "synthetic (bags/, hrsg_plant_sim)",
        "bag": str(bag), "n_samples": res.n_samples, "recording_s": res.simulated_s,
        "bag_read_s": read_s,
        "replay_observer_pinn": {"runner": "in-process, lockstep", "wall_s": res.wall_s,
                                 "rtf": res.rtf, "smo_us": percentiles_us(res.timings_ns["smo"]),
                                 "pinn_us": percentiles_us(res.timings_ns["pinn"]),
                                 "formulation": formulation,
                                 "reproduces_recording": cmp_.identical},
        "harness_closed_loop": {"scenario": scenario.name, "wall_s": harness.wall_s,
                                "rtf": harness.metrics["rtf"]},
    }


#: For hrsg_bringup.commands.bench.SECTION_MODULES.
SECTIONS: dict[str, Callable[[Any], dict[str, Any]]] = {"replay": bench_replay}
