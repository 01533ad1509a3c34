"""Historian back-fill: DCS CSV exports of several units / months through the estimators in
parallel chunks, stitched into one trace and report per unit.

Inputs ``UNIT=PATH`` or a bare ``PATH`` (unit = file stem), read with
:class:`hrsg_replay.sources.CsvSource` and joined per unit on one time axis (overlapping files
of one unit are an error). Each unit is cut into chunks of ``chunk_s`` with ``overlap_s`` of
warm-up, one Dask task each (:func:`run_chunk`: observer + PINN + the controller in shadow
mode), so chunks of every unit run in parallel; the valve and sensor diagnosis runs as one task
per unit. Outputs: ``OUT/<unit>/`` as ``hrsg replay-csv`` writes them (metrics.json, trace.csv,
figures), ``OUT/<unit>/diagnosis/`` and ``OUT/backfill.json``. The setpoint is a constant
(``setpoint_c``). The plant model and node parameters are read once in the calling process
(:func:`load_inputs`, with a dry run so a bad parameter fails before any cluster starts) and
sent with every task. A unit name must pass :func:`hrsg_core.rundir.check_entry_name`.

Units, chunks and seams in full: docs/method-notes.md, "Campaigns and back-fills",
``hrsg_sweep/backfill.py``.
"""
from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hrsg_core.config import ConfigError
from hrsg_core.rundir import check_entry_name
from hrsg_core.signals import setpoint_in_force
from hrsg_diagnosis.config import load_diagnosis_config
from hrsg_diagnosis.diagnoser import make_diagnoser
from hrsg_diagnosis.outputs import write_outputs
from hrsg_diagnosis.timeline import Timeline
from hrsg_historian.dcs_tags import load_tag_map
from hrsg_plant_sim.model import ModelConfig, load_model_config
from hrsg_replay.csv_source import CsvSource
from hrsg_replay.inprocess import ReplayResult, replay_inprocess
from hrsg_replay.plan import (
    ALL_NODES,
    Feeds,
    ReplayConfig,
    ReplayError,
    load_replay_params,
    plan_setpoint,
)
from hrsg_replay.sources import RecordedSource, ReplaySample
from hrsg_sweep.engine import Engine
from hrsg_sweep.progress import ProgressBar

MIN_CHUNK_S = 60.0
#: The file backfill writes into OUT beside the unit directories.
SUMMARY_FILE = "backfill.json"


def parse_inputs(items: Sequence[str]) -> dict[str, list[Path]]:
    """``[UNIT=]PATH`` items -> ``{unit: [paths]}`` in the order given; ConfigError if a file is
    missing or a unit name cannot be a directory of OUT (:func:`check_entry_name`)."""
    units: dict[str, list[Path]] = {}
    for item in items:
        unit, sep, path = item.partition("=")
        p = Path(path if sep else item)
        name = unit if sep else p.stem
        check_entry_name(name, f"unit name of {item!r}", reserved=(SUMMARY_FILE,))
        if not p.is_file():
            raise ConfigError(p, "(file)", "not found")
        units.setdefault(name, []).append(p)
    if not units:
        raise ConfigError("(command line)", "CSV", "give at least one historian export")
    return units


class UnitSource(RecordedSource):
    """The kept samples of one unit's exports on one time axis (module docstring)."""

    kind = "csv"

    def __init__(self, unit: str, sources: Sequence[Any]) -> None:
        srcs = sorted(sources, key=lambda s: s.t0_epoch_s if s.t0_epoch_s is not None else 0.0)
        kept: list[ReplaySample] = []
        skipped = []
        t_first = srcs[0].t0_epoch_s or 0.0
        t_end = -float("inf")
        for s in srcs:
            shift = (s.t0_epoch_s or 0.0) - t_first
            samples = s.all_samples()
            if samples and samples[0].meas.t_s + shift <= t_end:
                raise ConfigError(s.path, "(file)", f"unit {unit}: overlaps the time span of an "
                                  f"earlier export of the same unit")
            for smp in samples:
                i = len(kept)
                kept.append(ReplaySample(index=i, source_index=smp.source_index, meas=replace(
                    smp.meas, sample_index=i, t_s=smp.meas.t_s + shift)))
            if samples:
                t_end = kept[-1].meas.t_s
            skipped += [replace(k, t_s=k.t_s + shift) for k in s.skipped]
        dts = {round(s.dt_s, 9) for s in srcs}
        if len(dts) != 1:
            raise ConfigError(srcs[-1].path, "(file)", f"unit {unit}: exports resample to "
                              f"different dt_s {sorted(dts)}")
        super().__init__(kept, skipped, srcs[0].dt_s, None)
        self.unit = unit
        self.files = [str(s.path) for s in srcs]
        self.synthetic = all(s.synthetic for s in srcs)
        self.description = (f"unit {unit}: {len(srcs)} DCS export(s)"
                            + (" — SYNTHETIC data" if self.synthetic else " (plant data)"))


@dataclass(frozen=True)
class Chunk:
    """Replay samples [warm, end) of a unit; samples [start, end) are kept."""

    unit: str
    index: int
    warm: int
    start: int
    end: int


def plan_chunks(unit: str, source: RecordedSource, chunk_s: float, overlap_s: float) -> list[Chunk]:
    """Cut the unit's samples by recording time (module docstring); ConfigError on bad sizes."""
    if not chunk_s >= MIN_CHUNK_S:
        raise ConfigError("--chunk-h", f"{chunk_s / 3600:g}", f"must be >= {MIN_CHUNK_S:g} s")
    if not 0.0 <= overlap_s < chunk_s:
        raise ConfigError("--overlap-min", f"{overlap_s / 60:g}", "must be >= 0 and shorter "
                          "than a chunk")
    t = [s.meas.t_s for s in source.all_samples()]
    if not t:
        return []
    out: list[Chunk] = []
    start = 0
    while start < len(t):
        end = start
        while end < len(t) and t[end] < t[start] + chunk_s:
            end += 1
        warm = start
        while warm > 0 and t[warm - 1] >= t[start] - overlap_s:
            warm -= 1
        out.append(Chunk(unit, len(out), warm, start, end))
        start = end
    return out


@dataclass(frozen=True)
class ChunkTask:
    """What a worker needs for one chunk (picklable): its samples from ``warm`` on."""

    chunk: Chunk
    samples: tuple[ReplaySample, ...]
    dt_s: float
    cfg: ReplayConfig
    model_cfg: ModelConfig | None = None
    node_params: Mapping[str, Mapping[str, Any]] | None = None


def chunk_task(chunk: Chunk, source: RecordedSource, cfg: ReplayConfig,
               model_cfg: ModelConfig | None = None,
               node_params: Mapping[str, Mapping[str, Any]] | None = None) -> ChunkTask:
    samples = source.all_samples()[chunk.warm:chunk.end]
    local = tuple(ReplaySample(index=i, source_index=s.source_index,
                               meas=replace(s.meas, sample_index=i))
                  for i, s in enumerate(samples))
    return ChunkTask(chunk, local, source.dt_s, cfg, model_cfg, node_params)


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Replay one chunk in this process; returns the kept part of the outputs and wall time."""
    src = RecordedSource(task.samples, [], task.dt_s, None)
    src.description = f"unit {task.chunk.unit} chunk {task.chunk.index}"
    t0 = time.perf_counter()
    res = replay_inprocess(src, task.cfg, model_cfg=task.model_cfg, node_params=task.node_params)
    k = task.chunk.start - task.chunk.warm
    return {"chunk": task.chunk, "states": res.states[k:], "faults": res.faults[k:],
            "recommendations": None if res.recommendations is None else res.recommendations[k:],
            "wall_s": time.perf_counter() - t0, "replayed": len(task.samples)}


def stitch(source: UnitSource, cfg: ReplayConfig, parts: Sequence[Mapping[str, Any]],
           wall_s: float, model_cfg: ModelConfig | None = None
           ) -> tuple[ReplayResult, list[dict[str, Any]]]:
    """One ReplayResult over the whole unit from its chunk outputs, and the seam steps."""
    parts = sorted(parts, key=lambda p: p["chunk"].index)
    states: list[Any] = []
    faults: list[Any] = []
    recs: list[Any] | None = [] if cfg.nodes and "controller" in cfg.nodes else None
    seams = []
    for p in parts:
        c = p["chunk"]
        if states and faults[-1] is not None and p["faults"][0] is not None:
            seams.append({"sample": c.start, "t_s": source.sample(c.start).meas.t_s,
                          "phi_hat_before": faults[-1].phi_hat,
                          "phi_hat_after": p["faults"][0].phi_hat})
        for j, (st, fa) in enumerate(zip(p["states"], p["faults"])):
            g = c.start + j
            states.append(None if st is None else replace(st, sample_index=g))
            faults.append(None if fa is None else replace(fa, sample_index=g))
        if recs is not None and p["recommendations"] is not None:
            recs += [replace(r, sample_index=c.start + j)
                     for j, r in enumerate(p["recommendations"])]
    mc = model_cfg if model_cfg is not None else load_model_config()
    setpoint = plan_setpoint(source, cfg, mc)
    samples = source.all_samples()
    result = ReplayResult(source=source, cfg=cfg, feeds=Feeds(False, False, None),
                          setpoint=setpoint, samples=samples, states=states,
                          faults=faults, recommendations=recs,
                          reference_c=setpoint.in_force(samples),
                          wall_s=wall_s, runner=f"backfill ({len(parts)} chunks)", model_cfg=mc)
    return result, seams


def diagnose_unit(task: tuple[str, RecordedSource, float | None, ModelConfig | None]
                  ) -> dict[str, Any]:
    """The diagnosis of one unit's record, in order: ``(unit, source, setpoint_c or None,
    model config or None)`` -> ``{"unit", "timeline", "forecast"}``
    (hrsg_diagnosis.timeline.Timeline, Forecast)."""
    unit, source, setpoint_c, model_cfg = task
    diag = make_diagnoser(load_diagnosis_config(), model_cfg)
    ref = diag.setpoint_c if setpoint_c is None else setpoint_c
    tl = Timeline()
    for s in source.samples():
        sp = setpoint_in_force(s.meas, ref)
        tl.add(diag.step(s.meas, sp), s.meas.x1_c, sp, s.meas.u_cmd_kg_s)
    return {"unit": unit, "timeline": tl, "forecast": diag.forecast()}


def replay_config(controller: str = "smc", formulation: str = "default",
                  setpoint_c: float | None = None, params_file: Path | None = None) -> ReplayConfig:
    """The back-fill's replay: observer, PINN, controller in shadow mode, constant setpoint."""
    return ReplayConfig(nodes=ALL_NODES, controller=controller, formulation=formulation,
                        scenario=None, setpoint_c=setpoint_c, params_file=params_file)


def load_inputs(cfg: ReplayConfig, units: Mapping[str, RecordedSource]
                ) -> tuple[ModelConfig, dict[str, dict[str, Any]]]:
    """The plant model (config/plant.yaml or ``$HRSG_PLANT_FILE``) and the node parameters of
    ``cfg``, checked by replaying the first samples of the first unit here (ConfigError, or
    :class:`hrsg_replay.plan.ReplayError` as ConfigError, before any cluster starts)."""
    mc = load_model_config()
    params = load_replay_params(cfg)
    load_diagnosis_config()
    for unit, src in units.items():
        first = src.all_samples()[:2]
        if not first:
            continue
        probe = RecordedSource(first, [], src.dt_s, None)
        probe.description = f"unit {unit} (dry run of its first samples)"
        try:
            replay_inprocess(probe, cfg, model_cfg=mc, node_params=params)
        except ReplayError as exc:
            raise ConfigError(cfg.params_file or "config/nodes.yaml", "(replay)",
                              str(exc)) from None
        break
    return mc, params


def load_units(inputs: Mapping[str, Sequence[Path]],
               tags: str | Path | None) -> dict[str, UnitSource]:
    """Read every export (ConfigError for a bad tag map or an export with nothing to replay)."""
    tag_map = load_tag_map(tags)
    units: dict[str, UnitSource] = {}
    for unit, paths in inputs.items():
        srcs = []
        for p in paths:
            src = CsvSource(p, tag_map)
            if not src.report.ok or src.n_samples == 0:
                first = src.report.errors[0] if src.report.errors else "no valid sample"
                raise ConfigError(p, "(file)", f"nothing to replay: {first}")
            srcs.append(src)
        units[unit] = UnitSource(unit, srcs)
    return units


def run_backfill(units: Mapping[str, UnitSource], cfg: ReplayConfig, out: str | Path, *,
                 chunk_s: float, overlap_s: float, scheduler: str | None = None,
                 workers: int | None = None, plots: bool = True,
                 stream: Any = None, model_cfg: ModelConfig | None = None,
                 node_params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Plan, run (Dask) and stitch every unit; write ``OUT/<unit>/`` and ``OUT/backfill.json``.

    ``model_cfg`` / ``node_params``: sent with every task (default: read here, once). Returns
    the backfill.json document. A chunk whose task fails makes its unit fail (reported in the
    document, nothing written for that unit); the other units are written.
    """
    from hrsg_replay.outputs import write_replay_outputs  # lazy: rclpy
    from hrsg_sweep.store import write_json  # lazy: pyarrow

    mc = model_cfg if model_cfg is not None else load_model_config()
    params = dict(node_params) if node_params is not None else load_replay_params(cfg)
    plans = {u: plan_chunks(u, s, chunk_s, overlap_s) for u, s in units.items()}
    tasks = [chunk_task(c, units[u], cfg, mc, params) for u, cs in plans.items() for c in cs]
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    parts: dict[str, list[dict[str, Any]]] = {u: [] for u in units}
    errors: dict[str, str] = {}
    with Engine(scheduler, workers) as engine:
        bar = ProgressBar(len(tasks), stream=stream, label="chunks")
        print(f"backfill: {len(units)} unit(s), {len(tasks)} chunks of {chunk_s / 3600:g} h "
              f"(+{overlap_s / 60:g} min warm-up) on {engine.description}", file=bar.stream)
        for task, res, err in engine.map_unordered(run_chunk, tasks, prefix="backfill"):
            if err is not None:
                errors.setdefault(task.chunk.unit, f"chunk {task.chunk.index}: {err}")
                bar.update(failed=1)
                continue
            parts[task.chunk.unit].append(res)
            bar.update(ok=1)
        bar.close()
        diagnoses: dict[str, dict[str, Any]] = {}
        jobs = [(u, s, cfg.setpoint_c, mc) for u, s in units.items() if u not in errors]
        for job, res, err in engine.map_unordered(diagnose_unit, jobs, prefix="diagnose"):
            diagnoses[job[0]] = {"error": err} if err is not None else res
        description = engine.description
    wall = time.perf_counter() - t0
    doc: dict[str, Any] = {"data": "see each unit (synthetic exports are labelled)",
                           "engine": description, "chunk_s": chunk_s, "overlap_s": overlap_s,
                           "wall_s": wall, "units": {}}
    sim_total = 0.0
    for unit, src in units.items():
        cpu = sum(p["wall_s"] for p in parts[unit])
        entry: dict[str, Any] = {"files": src.files, "samples": src.n_samples,
                                 "chunks": len(plans[unit]), "task_wall_s": cpu,
                                 "replayed_samples": sum(p["replayed"] for p in parts[unit]),
                                 "synthetic": src.synthetic}
        if unit in errors:
            entry["error"] = errors[unit]
        else:
            result, seams = stitch(src, cfg, parts[unit], wall, mc)
            sim_total += result.simulated_s
            entry.update({"recording_h": result.simulated_s / 3600, "seams": seams,
                          "out": str(outdir / unit)})
            write_replay_outputs(result, outdir / unit, plots=plots, extra={"backfill": {
                "chunks": len(plans[unit]), "chunk_s": chunk_s, "overlap_s": overlap_s,
                "engine": description, "files": src.files}})
            entry["diagnosis"] = _write_diagnosis(diagnoses.get(unit), src, outdir / unit, plots)
        doc["units"][unit] = entry
    doc["recording_h"] = sim_total / 3600
    doc["recording_h_per_wall_h"] = sim_total / wall if wall > 0 else None
    write_json(outdir / SUMMARY_FILE, doc)
    return doc


def _write_diagnosis(res: Mapping[str, Any] | None, src: RecordedSource, unit_dir: Path,
                     plots: bool) -> dict[str, Any]:
    """Write ``unit_dir/diagnosis/`` from a :func:`diagnose_unit` result; its JSON entry."""
    if res is None or "timeline" not in res:
        return {"error": (res or {}).get("error", "not run")}
    tl, out = res["timeline"], unit_dir / "diagnosis"
    if not tl.records:
        return {"error": "no valid samples to diagnose"}
    out.mkdir(parents=True, exist_ok=True)
    skipped = [{"source_index": k.source_index, "t_s": k.t_s, "reason": k.reason,
                "detail": k.detail} for k in src.skipped]
    files = write_outputs(tl, out, getattr(src, "description", "backfill"), res["forecast"],
                          src.dt_s, skipped)
    if not plots:
        for f in files:
            if f.suffix == ".png":
                f.unlink()
    last = tl.records[-1]
    return {"class": last.fault_class, "confidence": last.class_confidence,
            "message": last.message, "out": str(out)}
