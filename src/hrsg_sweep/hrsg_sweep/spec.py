"""Sweep spec files (config/sweeps/*.yaml): schema, validation, expansion into seeded runs.

Keys: ``name`` ([A-Za-z0-9_.-]), ``scenario`` (shipped name or file), ``runs`` (Monte-Carlo draws
per grid cell), ``master_seed``, ``batch_size`` (runs per Dask task), ``variants`` (what to
compare: ``controller``, ``formulation``, ``name``, ``set``), ``variables`` (drawn per run:
``grid``, ``uniform``, ``normal`` + ``clip``, ``choice``), ``set`` (--set paths; ``"$name"`` = a
variable), ``limits`` (``metric``, ``max``, ``fraction``: the verdict) and ``summary``.

Seeds: ``numpy.random.SeedSequence(master_seed).spawn(cells * runs)``; draw d of grid cell c uses
child ``c * runs + d`` for its variables and for the scenario ``seed`` (unless ``set`` fixes
``seed``), and every variant runs that same draw (common random numbers), so a retried or
re-run task gives the same numbers. Every error is a :class:`ConfigError` naming the spec file
and key (:func:`load_sweep_spec`); :func:`validate_runs` also runs the scenario and node
parameter checks on the extreme values of every variable.

An annotated layout: docs/method-notes.md, "Campaigns and back-fills", ``hrsg_sweep/spec.py``.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.params import read_yaml_file
from hrsg_harness.closed_loop import CONTROLLERS, FORMULATIONS, ClosedLoop
from hrsg_harness.run_inputs import resolve_run_inputs
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import resolve_scenario

TOP_KEYS = ("name", "scenario", "runs", "master_seed", "batch_size", "variants", "variables",
            "set", "limits", "summary")
DISTRIBUTIONS = ("uniform", "normal", "choice", "grid")
LIMIT_KEYS = ("metric", "max", "min", "fraction", "variants")
#: Metrics of :func:`hrsg_core.metrics.compute_metrics` stored per run (numbers; NaN if None).
METRICS: tuple[str, ...] = ("iae_c_s", "ise_c2_s", "max_abs_err_c", "frac_within_1c",
                            "overshoot_c", "valve_travel_kg_s", "spray_kg", "phi_rmse",
                            "phi_converge_s", "phi_drift_closed", "x2_rmse_c", "rtf", "wall_s",
                            "valve_reversals_per_h", "valve_strokes_per_h",
                            "frac_at_rate_limit", "x1_osc_index")
#: Most runs of one campaign (cells x runs x variants): the expanded runs are held in memory
#: (about 2 kB each) before the first task is submitted; split a bigger study into campaigns.
MAX_RUNS = 100_000
#: A normal variable's clip must keep at least this probability mass of the distribution
#: (below it most draws would be the clip bounds).
MIN_CLIP_MASS = 0.5
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_VAR_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_REF_RE = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_SEED_MOD = 2**63


@dataclass(frozen=True)
class Variable:
    """One drawn number: ``kind`` in DISTRIBUTIONS, ``params`` its numbers, ``clip`` for normal."""

    name: str
    kind: str
    params: tuple[float, ...]
    clip: tuple[float, float] | None = None

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(self.params[0], self.params[1]))
        if self.kind == "normal":
            lo, hi = self.clip or (-math.inf, math.inf)
            return float(min(hi, max(lo, rng.normal(self.params[0], self.params[1]))))
        return float(self.params[int(rng.integers(len(self.params)))])

    def extremes(self) -> tuple[float, ...]:
        """The values validation tries: the bounds, or every listed value."""
        if self.kind == "uniform":
            return self.params
        if self.kind == "normal":
            assert self.clip is not None
            return self.clip
        return self.params


@dataclass(frozen=True)
class Variant:
    """A controller/formulation to compare, with its own extra ``--set`` items."""

    name: str
    controller: str
    formulation: str
    set_template: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class Limit:
    """``metric`` <= ``max`` (or >= ``min``) in >= ``fraction`` of the runs of ``variants``."""

    metric: str
    bound: float
    upper: bool
    fraction: float
    variants: tuple[str, ...]

    def text(self) -> str:
        op = "<=" if self.upper else ">="
        return f"{self.metric} {op} {self.bound:g} in >= {100 * self.fraction:g} % of runs"


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: everything the work unit needs (plain data, picklable)."""

    run_id: int
    cell: int
    draw: int
    variant: str
    controller: str
    formulation: str
    scenario: str
    set_items: tuple[str, ...]
    seed: int
    values: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class SweepSpec:
    """A validated spec (module docstring). ``source``: the file; ``text``: its content."""

    name: str
    source: str
    scenario: str
    runs: int
    master_seed: int
    batch_size: int | None
    variants: tuple[Variant, ...]
    variables: tuple[Variable, ...]
    set_template: Mapping[str, Any]
    limits: tuple[Limit, ...]
    worst: int
    map_spec: Mapping[str, Any]
    text: str = field(default="", repr=False)

    @property
    def grid_vars(self) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.kind == "grid")

    @property
    def n_cells(self) -> int:
        return math.prod(len(v.params) for v in self.grid_vars)

    @property
    def n_runs(self) -> int:
        return self.n_cells * self.runs * len(self.variants)


def _err(file: str, key: str, msg: str) -> ConfigError:
    return ConfigError(file, key, msg)


def _number(v: Any, file: str, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(file, key, f"must be a finite number, got {v!r}")
    return float(v)


def _int(v: Any, file: str, key: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _err(file, key, f"must be an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def _variable(name: str, body: Any, file: str) -> Variable:
    key = f"variables.{name}"
    if not _VAR_RE.match(name):
        raise _err(file, key, "a variable name is an identifier ([A-Za-z_][A-Za-z0-9_]*)")
    if not isinstance(body, Mapping):
        raise _err(file, key, f"must be a mapping with one of {list(DISTRIBUTIONS)}, got {body!r}")
    kinds = [k for k in body if k in DISTRIBUTIONS]
    extra = sorted(set(body) - set(DISTRIBUTIONS) - {"clip"})
    if extra:
        raise _err(file, f"{key}.{extra[0]}", f"unknown key (allowed: {[*DISTRIBUTIONS, 'clip']})")
    if len(kinds) != 1:
        raise _err(file, key, f"give exactly one of {list(DISTRIBUTIONS)}")
    kind = kinds[0]
    raw = body[kind]
    if not isinstance(raw, list) or not raw:
        raise _err(file, f"{key}.{kind}", f"empty range: must be a non-empty list, got {raw!r}")
    vals = tuple(_number(x, file, f"{key}.{kind}[{i}]") for i, x in enumerate(raw))
    clip = None
    if kind in ("uniform", "normal") and len(vals) != 2:
        raise _err(file, f"{key}.{kind}", f"must be [lo, hi] (uniform) or [mean, std] (normal), "
                                          f"got {raw!r}")
    if kind == "uniform" and not vals[0] < vals[1]:
        raise _err(file, f"{key}.uniform", f"empty range [{vals[0]:g}, {vals[1]:g}]: need lo < hi")
    if kind == "normal":
        if not vals[1] > 0:
            raise _err(file, f"{key}.normal", f"std must be > 0, got {vals[1]:g}")
        c = body.get("clip")
        if not isinstance(c, list) or len(c) != 2:
            raise _err(file, f"{key}.clip", "normal needs clip: [lo, hi] (the values validated)")
        clip = (_number(c[0], file, f"{key}.clip[0]"), _number(c[1], file, f"{key}.clip[1]"))
        if not clip[0] < clip[1]:
            raise _err(file, f"{key}.clip", f"empty range [{clip[0]:g}, {clip[1]:g}]: need lo < hi")
        mean, std = vals
        mass = 0.5 * (math.erf((clip[1] - mean) / (std * math.sqrt(2.0)))
                      - math.erf((clip[0] - mean) / (std * math.sqrt(2.0))))
        if not mass >= MIN_CLIP_MASS:
            raise _err(file, f"{key}.clip", f"[{clip[0]:g}, {clip[1]:g}] keeps {100 * mass:.3g} % "
                       f"of normal [{mean:g}, {std:g}]: most draws would be a clip bound; the "
                       f"clip must keep >= {100 * MIN_CLIP_MASS:g} % (mean inside it)")
    elif "clip" in body:
        raise _err(file, f"{key}.clip", "only a normal distribution takes clip")
    if kind == "grid" and len(set(vals)) != len(vals):
        raise _err(file, f"{key}.grid", "values must be distinct")
    return Variable(name, kind, vals, clip)


def _refs(value: Any) -> Iterator[str]:
    if isinstance(value, str):
        yield from _REF_RE.findall(value)
    elif isinstance(value, list):
        for v in value:
            yield from _refs(v)
    elif isinstance(value, Mapping):
        for v in value.values():
            yield from _refs(v)


def substitute(value: Any, values: Mapping[str, float]) -> Any:
    """``value`` with every ``$name`` replaced by ``values[name]``: a whole string ``"$name"``
    becomes the number; a ``$name`` inside a string is replaced in its text (``repr`` of the
    number), and the text is then read as YAML (``"[[0, 0], [100, $k]]"`` becomes a list)."""
    if isinstance(value, str):
        whole = _REF_RE.fullmatch(value.strip())
        if whole:
            return values[whole.group(1)]
        if not _REF_RE.search(value):
            return value
        text = _REF_RE.sub(lambda m: repr(float(values[m.group(1)])), value)
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError:
            return text
    if isinstance(value, list):
        return [substitute(v, values) for v in value]
    if isinstance(value, Mapping):
        return {k: substitute(v, values) for k, v in value.items()}
    return value


def set_item(key: str, value: Any) -> str:
    """One ``key=value`` item with the value as single-line YAML (flow style)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
    return f"{key}={text.removesuffix('...').strip()}"


def _set_block(raw: Any, file: str, prefix: str) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise _err(file, prefix, f"must be a mapping of --set paths to values, got {raw!r}")
    for k in raw:
        if not isinstance(k, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_]\w*)*$", k):
            raise _err(file, f"{prefix}.{k}", "a --set path is dotted names (e.g. noise.x1_c)")
    return dict(raw)


def _variants(raw: Any, file: str) -> tuple[Variant, ...]:
    if not isinstance(raw, list) or not raw:
        raise _err(file, "variants", "must be a non-empty list of {controller, formulation, ...}")
    out: list[Variant] = []
    for i, v in enumerate(raw):
        key = f"variants[{i}]"
        if not isinstance(v, Mapping):
            raise _err(file, key, f"must be a mapping, got {v!r}")
        extra = sorted(set(v) - {"name", "controller", "formulation", "set"})
        if extra:
            raise _err(file, f"{key}.{extra[0]}",
                       "unknown key (allowed: ['controller', 'formulation', 'name', 'set'])")
        ctrl = v.get("controller")
        if ctrl not in CONTROLLERS:
            raise _err(file, f"{key}.controller", f"{ctrl!r} is not one of {list(CONTROLLERS)}")
        form = v.get("formulation", "default")
        if form not in FORMULATIONS:
            raise _err(file, f"{key}.formulation", f"{form!r} is not one of {list(FORMULATIONS)}")
        name = v.get("name", ctrl if form == "default" else f"{ctrl}/{form}")
        if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_./-]+$", name):
            raise _err(file, f"{key}.name", f"must be a string of [A-Za-z0-9_./-], got {name!r}")
        if name in {x.name for x in out}:
            raise _err(file, f"{key}.name", f"duplicate variant name {name!r}")
        extra_set = _set_block(v.get("set"), file, f"{key}.set")
        out.append(Variant(name, ctrl, form, tuple(extra_set.items())))
    return tuple(out)


def _limits(raw: Any, file: str, variants: Sequence[str]) -> tuple[Limit, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise _err(file, "limits", "must be a list of {metric, max|min, fraction}")
    out = []
    for i, lim in enumerate(raw):
        key = f"limits[{i}]"
        if not isinstance(lim, Mapping):
            raise _err(file, key, f"must be a mapping, got {lim!r}")
        extra = sorted(set(lim) - set(LIMIT_KEYS))
        if extra:
            raise _err(file, f"{key}.{extra[0]}", f"unknown key (allowed: {list(LIMIT_KEYS)})")
        metric = lim.get("metric")
        if metric not in METRICS:
            raise _err(file, f"{key}.metric", f"{metric!r} is not one of {list(METRICS)}")
        if ("max" in lim) == ("min" in lim):
            raise _err(file, key, "give exactly one of max, min")
        upper = "max" in lim
        bound = _number(lim["max" if upper else "min"], file, f"{key}.{'max' if upper else 'min'}")
        frac = _number(lim.get("fraction", 1.0), file, f"{key}.fraction")
        if not 0.0 < frac <= 1.0:
            raise _err(file, f"{key}.fraction", f"must be in (0, 1], got {frac:g}")
        names = lim.get("variants", list(variants))
        if not isinstance(names, list) or not names or any(n not in variants for n in names):
            raise _err(file, f"{key}.variants", f"must be a non-empty list from {list(variants)}")
        out.append(Limit(metric, bound, upper, frac, tuple(names)))
    return tuple(out)


def _summary(raw: Any, file: str, variables: Sequence[Variable]) -> tuple[int, dict[str, Any]]:
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise _err(file, "summary", "must be a mapping with keys worst, map")
    extra = sorted(set(raw) - {"worst", "map"})
    if extra:
        raise _err(file, f"summary.{extra[0]}", "unknown key (allowed: ['map', 'worst'])")
    worst = _int(raw.get("worst", 5), file, "summary.worst", 0, 100)
    names = [v.name for v in variables]
    m = raw.get("map")
    if m is None:
        m = {"x": names[0], "y": names[1]} if len(names) >= 2 else (
            {"x": names[0]} if names else {})
    if not isinstance(m, Mapping):
        raise _err(file, "summary.map", "must be a mapping with keys x, y, metric, bins")
    extra = sorted(set(m) - {"x", "y", "metric", "bins"})
    if extra:
        raise _err(file, f"summary.map.{extra[0]}",
                   "unknown key (allowed: ['bins', 'metric', 'x', 'y'])")
    for axis in ("x", "y"):
        if axis in m and m[axis] not in names:
            raise _err(file, f"summary.map.{axis}", f"{m[axis]!r} is not a variable ({names})")
    metric = m.get("metric", "max_abs_err_c")
    if metric not in METRICS:
        raise _err(file, "summary.map.metric", f"{metric!r} is not one of {list(METRICS)}")
    bins = _int(m.get("bins", 5), file, "summary.map.bins", 1, 50)
    return worst, {**dict(m), "metric": metric, "bins": bins}


def parse_sweep_spec(raw: Any, file: str, text: str = "") -> SweepSpec:
    """Validate a parsed spec document (module docstring); raises ConfigError."""
    if not isinstance(raw, Mapping):
        raise _err(file, "(file)", "top level must be a mapping")
    for k in raw:
        if k not in TOP_KEYS:
            raise _err(file, str(k), f"unknown key (allowed: {sorted(TOP_KEYS)})")
    for k in ("name", "scenario", "runs", "variants"):
        if k not in raw:
            raise _err(file, k, "missing (required)")
    name = raw["name"]
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _err(file, "name", f"must be a non-empty string of [A-Za-z0-9_.-], got {name!r}")
    scen = raw["scenario"]
    if not isinstance(scen, str):
        raise _err(file, "scenario", f"must be a scenario name or file, got {scen!r}")
    resolved = str(resolve_scenario(scen).resolve())
    shipped = "/" not in scen and not scen.endswith((".yaml", ".yml"))
    scenario = scen if shipped else resolved
    runs = _int(raw["runs"], file, "runs", 1, MAX_RUNS)
    seed = _int(raw.get("master_seed", 0), file, "master_seed", 0, 2**63 - 1)
    batch = raw.get("batch_size")
    batch_size = None if batch is None else _int(batch, file, "batch_size", 1, 1000)
    variants = _variants(raw["variants"], file)
    vraw = raw.get("variables") or {}
    if not isinstance(vraw, Mapping):
        raise _err(file, "variables", "must be a mapping of name -> distribution")
    variables = tuple(_variable(str(n), b, file) for n, b in vraw.items())
    template = _set_block(raw.get("set"), file, "set")
    used = set()
    blocks = [("set", template)] + [(f"variants[{i}].set", dict(v.set_template))
                                    for i, v in enumerate(variants)]
    for where, block in blocks:
        for k, v in block.items():
            for ref in _refs(v):
                if ref not in vraw:
                    raise _err(file, f"{where}.{k}",
                               f"${ref} is not a variable (defined: {sorted(vraw)})")
                used.add(ref)
    unused = [v.name for v in variables if v.name not in used]
    if unused:
        raise _err(file, f"variables.{unused[0]}", "not used by any set entry (use it as $name)")
    spec = SweepSpec(name=name, source=file, scenario=scenario, runs=runs, master_seed=seed,
                     batch_size=batch_size, variants=variants, variables=variables,
                     set_template=template, limits=_limits(raw.get("limits"), file,
                                                           [v.name for v in variants]),
                     worst=0, map_spec={}, text=text)
    worst, map_spec = _summary(raw.get("summary"), file, variables)
    if spec.n_runs > MAX_RUNS:
        raise _err(file, "runs", f"the campaign has {spec.n_runs} runs (cells x runs x variants); "
                                 f"at most {MAX_RUNS}")
    return SweepSpec(**{**spec.__dict__, "worst": worst, "map_spec": map_spec})


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file (structure only; see :func:`validate_runs`)."""
    file = Path(path)
    raw = read_yaml_file(file)
    if raw is None:
        raise _err(str(file), "(file)", "empty")
    return parse_sweep_spec(raw, str(file), file.read_text(encoding="utf-8"))


def _set_items(spec: SweepSpec, values: Mapping[str, float], seed: int,
               variant: Variant) -> tuple[str, ...]:
    items = [set_item(k, substitute(v, values)) for k, v in spec.set_template.items()]
    if "seed" not in spec.set_template:
        items.append(f"seed={seed}")
    return (*items, *(set_item(k, substitute(v, values)) for k, v in variant.set_template))


def expand_runs(spec: SweepSpec) -> list[RunSpec]:
    """Every run of the campaign in run_id order (module docstring: seeds, variants)."""
    grid = spec.grid_vars
    cells = list(itertools.product(*(v.params for v in grid))) if grid else [()]
    children = np.random.SeedSequence(spec.master_seed).spawn(len(cells) * spec.runs)
    out: list[RunSpec] = []
    for c, cell in enumerate(cells):
        fixed = {v.name: x for v, x in zip(grid, cell)}
        for d in range(spec.runs):
            child = children[c * spec.runs + d]
            rng = np.random.default_rng(child)
            values = {v.name: fixed[v.name] if v.kind == "grid" else v.draw(rng)
                      for v in spec.variables}
            seed = int(child.generate_state(2, np.uint64)[1]) % _SEED_MOD
            for variant in spec.variants:
                out.append(RunSpec(
                    run_id=len(out), cell=c, draw=d, variant=variant.name,
                    controller=variant.controller, formulation=variant.formulation,
                    scenario=spec.scenario, set_items=_set_items(spec, values, seed, variant),
                    seed=seed, values=tuple((v.name, values[v.name]) for v in spec.variables)))
    return out


def validate_runs(spec: SweepSpec) -> int:
    """Check the runs that reach every variable's extreme values before anything runs.

    Builds the in-process run (:class:`hrsg_harness.closed_loop.ClosedLoop`: scenario, node
    parameters, controller) of each; returns how many were checked. Raises ConfigError naming
    the spec file, the variable and value, then the scenario/node key and its allowed range.
    """
    base = {v.name: v.extremes()[0] for v in spec.variables}
    probes: list[tuple[str, dict[str, float]]] = [("", base)]
    for v in spec.variables:
        for x in v.extremes():
            probes.append((f"variables.{v.name} = {x:g}", {**base, v.name: x}))
    model_cfg = load_model_config()
    checked = 0
    seen: set[tuple[str, ...]] = set()
    for what, values in probes:
        for variant in spec.variants:
            items = _set_items(spec, values, 0, variant)
            key = (*items, variant.controller, variant.formulation)
            if key in seen:
                continue
            seen.add(key)
            where = f"variants {variant.name}" + (f", {what}" if what else "")
            try:
                sc, params = resolve_run_inputs(spec.scenario, items)
                ClosedLoop(sc, variant.controller, variant.formulation, model_cfg=model_cfg,
                           node_params=params)
            except ConfigError as exc:
                raise ConfigError(spec.source, where, str(exc)) from None
            checked += 1
    return checked


def spec_digest(spec: SweepSpec) -> str:
    """A fingerprint of what the runs depend on (resume refuses a different spec)."""
    runs = [(r.controller, r.formulation, r.set_items) for r in expand_runs(spec)]
    doc = json.dumps({"scenario": spec.scenario, "runs": runs}, sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:16]
