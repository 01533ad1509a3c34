"""Scenario files (config/scenarios/*.yaml): schema, loader, validation, piecewise-linear profiles.

A scenario fixes everything the simulator varies over time: setpoint, the disturbances d1..d7 of
paper eq. 2 (as multipliers on / offsets to the nominal values of config/plant.yaml, or absolute),
the fault ``phi`` of eq. 2 and a stuck-open ``leak`` (not in the paper's model), sensor noise,
model mismatch and the seed. Keys: ``name``, ``duration_s``, ``dt_s`` (within
hrsg_core.config.SAMPLE_PERIOD_RANGE_S), ``warmup_s``, ``converge_window_s``, ``seed``,
``setpoint_c`` (required), ``initial``, ``disturbances``, ``fault``, ``noise``,
``plant_mismatch`` and the fidelity sections ``actuator``, ``sensor``, ``plant`` (default: the
ideal two-state plant, run bit for bit as without them; ``lumps`` is required with
``model: lumped`` and refused with ``two_state``).

PWL semantics: linear between points, held outside them; two points at one t are a jump (the
value at that t is the later point's). Every profile may also be given as a bare number.

Every error is a :class:`hrsg_core.config.ConfigError` naming file, key and allowed range
(numbers and sections checked by :func:`hrsg_core.config.check_number` / ``check_mapping``).
The annotated layout and the choices for d6, d7 and combined ranges: docs/method-notes.md,
"Plant and simulator", ``hrsg_plant_sim/scenario.py``.
"""
from __future__ import annotations

import bisect
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
import yaml

from hrsg_core.config import (
    ConfigError,
    check_mapping,
    check_number,
    check_sample_period,
)
from hrsg_core.params import read_yaml_file
from hrsg_core.paths import config_path
from hrsg_core.signals import DISTURBANCE_NAMES, Disturbances
from hrsg_plant_sim.fidelity import PlantSpec, read_fidelity
from hrsg_plant_sim.instruments import ActuatorSpec, SensorSpec
from hrsg_plant_sim.model import ModelConfig

DEFAULT_SCENARIO = "pareh_sar_valve_degradation_1h"
PHI_JUMP_THRESHOLD = 0.05          # phi jumps larger than this open a convergence window

_TOP_KEYS = ("name", "duration_s", "dt_s", "warmup_s", "converge_window_s", "seed", "setpoint_c",
             "initial", "disturbances", "fault", "noise", "plant_mismatch", "actuator", "sensor",
             "plant")
_T_MAX_S = 30 * 86400.0            # longest scenario: 30 days
_MAX_SAMPLES = 10_000_000
_TEMP_RANGE = (0.0, 700.0)
# Allowed ranges of absolute values / offsets per disturbance (units of config/plant.yaml).
_VALUE_RANGE = {"d1": (0.0, 1e3), "d2": (0.0, 1e3), "d3": (-1e5, 1e5), "d4": _TEMP_RANGE,
                "d5": _TEMP_RANGE, "d6": (-10.0, 10.0), "d7": (0.0, 1e3)}
_OFFSET_RANGE = {"d1": (-1e3, 1e3), "d2": (-1e3, 1e3), "d3": (-1e5, 1e5), "d4": (-700.0, 700.0),
                 "d5": (-700.0, 700.0), "d6": (-10.0, 10.0), "d7": (-1e3, 1e3)}
_SCALE_RANGE = (0.0, 10.0)
# Ranges the combined signal must respect (checked against the nominal, see check_against).
SIGNAL_RANGE = {"d1": (0.0, 1e3), "d2": (0.1, 1e3), "d3": (-1e5, 1e5), "d4": _TEMP_RANGE,
                 "d5": (0.0, 400.0), "d6": (-10.0, 10.0), "d7": (0.1, 1e3)}
_MISMATCH_RANGE = (0.5, 2.0)
_CHECK_BLOCK = 4096                # grid points per block of Scenario.check_against
class Jump(NamedTuple):
    """A discontinuity of a profile: at ``t_s`` the value goes from ``before`` to ``after``.

    A tuple ``(t_s, before, after)``, as hrsg_core.metrics reads it.
    """

    t_s: float
    before: float
    after: float

    @property
    def size(self) -> float:
        return abs(self.after - self.before)


@dataclass(frozen=True)
class Profile:
    """Piecewise-linear profile: linear between points, held outside, jump = two points at one t."""

    times_s: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def constant(cls, value: float) -> Profile:
        return cls((0.0,), (float(value),))

    def _segment(self, t_s: float) -> int:
        """Index i of the last point with times_s[i] <= t_s (-1 before the first point)."""
        return bisect.bisect_right(self.times_s, t_s) - 1

    def at(self, t_s: float) -> float:
        """Value at ``t_s`` (right-continuous at jumps)."""
        i = self._segment(t_s)
        if i < 0:
            return self.values[0]
        if i >= len(self.times_s) - 1:
            return self.values[-1]
        t0, t1 = self.times_s[i], self.times_s[i + 1]
        v0, v1 = self.values[i], self.values[i + 1]
        return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)

    def slope_at(self, t_s: float) -> float:
        """Right-hand derivative at ``t_s`` (0 outside the points; jumps themselves excluded)."""
        i = self._segment(t_s)
        if i < 0 or i >= len(self.times_s) - 1:
            return 0.0
        return (self.values[i + 1] - self.values[i]) / (self.times_s[i + 1] - self.times_s[i])

    def sample(self, t_s: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`at`."""
        t = np.asarray(t_s, dtype=float)
        times = np.asarray(self.times_s)
        vals = np.asarray(self.values)
        if len(times) == 1:
            return np.full_like(t, vals[0])
        i = np.searchsorted(times, t, side="right") - 1
        inner = (i >= 0) & (i < len(times) - 1)
        j = np.clip(i, 0, len(times) - 2)
        t0, t1, v0, v1 = times[j], times[j + 1], vals[j], vals[j + 1]
        lin = v0 + (v1 - v0) * (t - t0) / np.where(t1 > t0, t1 - t0, 1.0)
        return np.where(inner, lin, np.where(i < 0, vals[0], vals[-1]))

    def jumps(self, threshold: float = 0.0) -> list[Jump]:
        """Jumps whose size exceeds ``threshold``, in time order."""
        out = []
        for i in range(len(self.times_s) - 1):
            if self.times_s[i] == self.times_s[i + 1]:
                jump = Jump(self.times_s[i], self.values[i], self.values[i + 1])
                if jump.size > threshold:
                    out.append(jump)
        return out

    def max(self) -> float:
        return max(self.values)

    def min(self) -> float:
        return min(self.values)


class SampledProfile:
    """A :class:`Profile` at the samples t_k = k dt_s, equal bit for bit to the plant's copy
    (:func:`hrsg_plant_sim.plant.signal_blocks` samples it the same way), computed ``block``
    samples at a time so that memory does not grow with the run's length."""

    def __init__(self, profile: Profile, dt_s: float, block: int = 4096) -> None:
        self.profile = profile
        self.dt_s = float(dt_s)
        self._block = max(1, int(block))
        self._k0 = 0
        self._values: list[float] = []

    def at_sample(self, k: int) -> float:
        """Value at sample ``k`` >= 0."""
        i = k - self._k0
        if not 0 <= i < len(self._values):
            self._k0, i = k, 0
            ks = np.arange(k, k + self._block)
            self._values = self.profile.sample(ks * self.dt_s).tolist()
        return self._values[i]


@dataclass(frozen=True)
class DisturbanceSpec:
    """One disturbance channel: ``value`` (absolute) or ``nominal * scale + offset``."""

    value: Profile | None = None
    scale: Profile | None = None
    offset: Profile | None = None

    def at(self, t_s: float, nominal: float) -> float:
        if self.value is not None:
            return self.value.at(t_s)
        s = self.scale.at(t_s) if self.scale is not None else 1.0
        o = self.offset.at(t_s) if self.offset is not None else 0.0
        return nominal * s + o

    def slope_at(self, t_s: float, nominal: float) -> float:
        if self.value is not None:
            return self.value.slope_at(t_s)
        s = self.scale.slope_at(t_s) if self.scale is not None else 0.0
        o = self.offset.slope_at(t_s) if self.offset is not None else 0.0
        return nominal * s + o

    def sample(self, t_s: np.ndarray, nominal: float) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        if self.value is not None:
            return self.value.sample(t)
        s = self.scale.sample(t) if self.scale is not None else 1.0
        o = self.offset.sample(t) if self.offset is not None else 0.0
        return nominal * s + o + np.zeros_like(t)


@dataclass(frozen=True)
class Drift:
    """Slow seeded random drift (Ornstein-Uhlenbeck, stationary std devs, time constant)."""

    d1_rel: float = 0.0      # relative std dev of the d1 multiplier (1 + w)
    d4_c: float = 0.0        # std dev added to d4, degC
    tau_s: float = 600.0

    @property
    def active(self) -> bool:
        return self.d1_rel > 0.0 or self.d4_c > 0.0


@dataclass(frozen=True)
class InitialState:
    x1_c: float
    x2_c: float


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Times in s from scenario start; sample k is at t_k = k dt_s."""

    name: str
    source: str
    duration_s: float
    dt_s: float
    warmup_s: float
    converge_window_s: float
    seed: int
    setpoint: Profile
    initial: InitialState | None
    disturbances: Mapping[str, DisturbanceSpec]
    drift: Drift
    phi: Profile
    leak: Profile
    noise_x1_c: float
    plant_mismatch: Mapping[str, float]
    overrides: tuple[str, ...] = ()
    actuator: ActuatorSpec = ActuatorSpec()
    sensor: SensorSpec = SensorSpec()
    plant: PlantSpec = PlantSpec()
    noise_x2_c: float = 0.1          # the x2 transmitter's noise std, degC (sensor.x2_measured)
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_samples(self) -> int:
        """Number of samples k = 0 .. n-1 (t_k < duration_s)."""
        return int(math.floor(self.duration_s / self.dt_s + 1e-9))

    def setpoint_at(self, t_s: float) -> float:
        """x1 reference at ``t_s``, degC."""
        return self.setpoint.at(t_s)

    def disturbances_at(self, t_s: float, nominal: Disturbances) -> Disturbances:
        """d1..d7 at ``t_s`` from the profiles (no drift). d6 = slope of d4 unless given."""
        values = {}
        for name in DISTURBANCE_NAMES:
            spec = self.disturbances.get(name)
            nom = getattr(nominal, name)
            values[name] = spec.at(t_s, nom) if spec is not None else nom
        if "d6" not in self.disturbances:
            spec4 = self.disturbances.get("d4")
            values["d6"] = spec4.slope_at(t_s, nominal.d4) if spec4 is not None else 0.0
        return Disturbances(**values)

    def phi_jumps(self, threshold: float = PHI_JUMP_THRESHOLD) -> list[Jump]:
        """Jumps of phi larger than ``threshold`` (metrics exclude converge_window_s after each)."""
        return self.phi.jumps(threshold)

    def check_against(self, model_cfg: ModelConfig) -> None:
        """Check the combined disturbance signals (nominal x scale + offset) on the sample grid.

        Raises :class:`ConfigError` at the first point out of :data:`SIGNAL_RANGE` (channels in
        the order d1..d7); works through the grid in blocks of :data:`_CHECK_BLOCK` points.
        """
        n = self.n_samples
        for name in DISTURBANCE_NAMES:
            spec = self.disturbances.get(name)
            if spec is None:
                continue
            lo, hi = SIGNAL_RANGE[name]
            for k0 in range(0, n + 1, _CHECK_BLOCK):
                t = np.arange(k0, min(k0 + _CHECK_BLOCK, n + 1)) * self.dt_s
                sig = spec.sample(t, getattr(model_cfg.nominal, name))
                bad = np.flatnonzero((sig < lo) | (sig > hi))
                if not bad.size:
                    continue
                k = int(bad[0])
                raise ConfigError(self.source, f"disturbances.{name}",
                                  f"resulting signal {sig[k]:.6g} at t = {t[k]:g} s is outside "
                                  f"the allowed range [{lo}, {hi}] (nominal "
                                  f"{getattr(model_cfg.nominal, name)} from "
                                  f"{model_cfg.source})")


# ----------------------------------------------------------------------------------------------
# Locating scenario files
# ----------------------------------------------------------------------------------------------

def scenarios_dir() -> Path:
    return config_path("scenarios")


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios (config/scenarios/*.yaml)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.yaml"))


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A scenario name (``"healthy"`` -> config/scenarios/healthy.yaml) or an existing path."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.is_dir():
        raise ConfigError(p, "(file)", "is a directory, expected a scenario YAML file or the name "
                          f"of a shipped scenario ({', '.join(list_scenarios())})")
    text = str(name_or_path)
    if "/" not in text and "\\" not in text and not text.endswith((".yaml", ".yml")):
        candidate = scenarios_dir() / f"{text}.yaml"
        if candidate.is_file():
            return candidate
        raise ConfigError(candidate, "(file)",
                          f"no scenario named {text!r}; shipped: {', '.join(list_scenarios())}")
    raise ConfigError(p, "(file)", "not found")


# ----------------------------------------------------------------------------------------------
# Overrides
# ----------------------------------------------------------------------------------------------

_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str],
                    file: str | Path) -> dict[str, Any]:
    """Apply ``key=value`` strings (dotted keys, YAML values) to ``raw`` in place; returns it."""
    for item in overrides:
        if not isinstance(item, str) or "=" not in item:
            raise ConfigError(file, f"--set {item}", "expected key=value (e.g. noise.x1_c=0.2)")
        key, text = item.split("=", 1)
        key = key.strip()
        if not _KEY_RE.match(key):
            raise ConfigError(file, f"--set {item}", f"invalid key {key!r} (dotted names only)")
        try:
            value = yaml.safe_load(text) if text.strip() else None
        except yaml.YAMLError as exc:
            raise ConfigError(file, key, f"--set value {text!r} is not valid YAML: {exc}") from None
        if value is None:
            raise ConfigError(file, key, f"--set value missing in {item!r}")
        node: dict[str, Any] = raw
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = {}
                node[part] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(file, ".".join(parts[:depth + 1]),
                                  f"--set {key}: this key holds a {type(nxt).__name__}, "
                                  "not a mapping")
            node = nxt
        node[parts[-1]] = value
    return raw


# ----------------------------------------------------------------------------------------------
# Validation helpers
# ----------------------------------------------------------------------------------------------

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _profile(v: Any, file: Path, key: str, lo: float, hi: float) -> Profile:
    if _is_number(v):
        return Profile.constant(check_number(v, file, key, lo, hi))
    if not isinstance(v, list) or not v:
        raise ConfigError(file, key, "must be a number or a non-empty list of [t_s, value] pairs "
                                     f"with values in [{lo}, {hi}]")
    times: list[float] = []
    values: list[float] = []
    for i, point in enumerate(v):
        pkey = f"{key}[{i}]"
        if not isinstance(point, (list, tuple)) or len(point) != 2:
            raise ConfigError(file, pkey, f"must be a pair [t_s, value], got {point!r}")
        t = check_number(point[0], file, f"{pkey}.t_s", 0.0, _T_MAX_S)
        x = check_number(point[1], file, f"{pkey}.value", lo, hi)
        if times and t < times[-1]:
            raise ConfigError(file, pkey,
                              f"times must be non-decreasing: t = {t} after {times[-1]}")
        if len(times) >= 2 and t == times[-1] == times[-2]:
            raise ConfigError(file, pkey, f"more than two points at t = {t} (a jump is two points)")
        times.append(t)
        values.append(x)
    return Profile(tuple(times), tuple(values))


def _validate(raw: Any, file: Path, overrides: tuple[str, ...]) -> Scenario:
    if not isinstance(raw, Mapping):
        raise ConfigError(file, "(file)", "top level must be a mapping")
    check_mapping(raw, file, "", _TOP_KEYS, required=("name", "duration_s", "dt_s", "setpoint_c"))

    name = raw["name"]
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise ConfigError(file, "name",
                          f"must be a non-empty string of [A-Za-z0-9_.-], got {name!r}")
    dt_s = check_sample_period(raw["dt_s"], file, "dt_s")
    duration_s = check_number(raw["duration_s"], file, "duration_s", 0.0, _T_MAX_S, lo_open=True)
    if duration_s <= dt_s:
        raise ConfigError(file, "duration_s", f"{duration_s} must be > dt_s = {dt_s}")
    if duration_s / dt_s > _MAX_SAMPLES:
        raise ConfigError(file, "duration_s", f"duration_s / dt_s must be <= {_MAX_SAMPLES}")
    warmup_s = check_number(raw.get("warmup_s", 0.0), file, "warmup_s", 0.0, duration_s)
    if warmup_s >= duration_s:
        raise ConfigError(file, "warmup_s", f"{warmup_s} must be < duration_s = {duration_s}")
    converge_s = check_number(raw.get("converge_window_s", 300.0), file, "converge_window_s", 0.0,
                              _T_MAX_S)
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63:
        raise ConfigError(file, "seed", f"must be an integer in [0, 2**63), got {seed!r}")
    setpoint = _profile(raw["setpoint_c"], file, "setpoint_c", *_TEMP_RANGE)

    initial = None
    if raw.get("initial") is not None:
        ini = check_mapping(raw["initial"], file, "initial", ("x1_c", "x2_c"))
        for k in ("x1_c", "x2_c"):
            if k not in ini:
                raise ConfigError(file, f"initial.{k}", "missing (give both x1_c and x2_c)")
        initial = InitialState(check_number(ini["x1_c"], file, "initial.x1_c", *_TEMP_RANGE),
                               check_number(ini["x2_c"], file, "initial.x2_c", *_TEMP_RANGE))

    specs: dict[str, DisturbanceSpec] = {}
    drift = Drift()
    dist = raw.get("disturbances")
    if dist is not None:
        dist = check_mapping(dist, file, "disturbances", (*DISTURBANCE_NAMES, "drift"))
        for dname, spec in dist.items():
            key = f"disturbances.{dname}"
            if dname == "drift":
                dr = check_mapping(spec, file, key, ("d1_rel", "d4_c", "tau_s"))
                drift = Drift(
                    d1_rel=check_number(dr.get("d1_rel", 0.0), file, f"{key}.d1_rel", 0.0, 0.2),
                    d4_c=check_number(dr.get("d4_c", 0.0), file, f"{key}.d4_c", 0.0, 50.0),
                    tau_s=check_number(dr.get("tau_s", 600.0), file, f"{key}.tau_s", 0.0, 1e6,
                                       lo_open=True),
                )
                continue
            sp = check_mapping(spec, file, key, ("value", "scale", "offset"))
            if not sp:
                raise ConfigError(file, key, "needs one of value, scale, offset")
            if "value" in sp and ("scale" in sp or "offset" in sp):
                raise ConfigError(file, key, "value is absolute: give it alone, or scale/offset")
            specs[dname] = DisturbanceSpec(
                value=_profile(sp["value"], file, f"{key}.value", *_VALUE_RANGE[dname])
                if "value" in sp else None,
                scale=_profile(sp["scale"], file, f"{key}.scale", *_SCALE_RANGE)
                if "scale" in sp else None,
                offset=_profile(sp["offset"], file, f"{key}.offset", *_OFFSET_RANGE[dname])
                if "offset" in sp else None,
            )

    phi = Profile.constant(0.0)
    leak = Profile.constant(0.0)
    if raw.get("fault") is not None:
        fault = check_mapping(raw["fault"], file, "fault", ("phi", "leak"))
        if "phi" in fault:
            phi = _profile(fault["phi"], file, "fault.phi", 0.0, 1.0)
        if "leak" in fault:
            leak = _profile(fault["leak"], file, "fault.leak", 0.0, 1.0)

    noise_x1_c = noise_x2_c = 0.1
    if raw.get("noise") is not None:
        noise = check_mapping(raw["noise"], file, "noise", ("x1_c", "x2_c"))
        noise_x1_c = check_number(noise.get("x1_c", 0.1), file, "noise.x1_c", 0.0, 10.0)
        noise_x2_c = check_number(noise.get("x2_c", 0.1), file, "noise.x2_c", 0.0, 10.0)

    mismatch = {"K1": 1.0, "K2": 1.0, "K3": 1.0}
    if raw.get("plant_mismatch") is not None:
        mm = check_mapping(raw["plant_mismatch"], file, "plant_mismatch", ("K1", "K2", "K3"))
        for k, v in mm.items():
            mismatch[k] = check_number(v, file, f"plant_mismatch.{k}", *_MISMATCH_RANGE)

    actuator, sensor, plant = read_fidelity(raw, file)
    return Scenario(
        name=name, source=str(file), duration_s=duration_s, dt_s=dt_s, warmup_s=warmup_s,
        converge_window_s=converge_s, seed=int(seed), setpoint=setpoint, initial=initial,
        disturbances=MappingProxyType(specs), drift=drift, phi=phi, leak=leak,
        noise_x1_c=noise_x1_c, noise_x2_c=noise_x2_c,
        plant_mismatch=MappingProxyType(mismatch), overrides=overrides,
        actuator=actuator, sensor=sensor, plant=plant, raw=MappingProxyType(dict(raw)),
    )


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override (``key=value``, dotted keys, YAML values) and validate a scenario.

    ``path`` is a file or the name of a shipped scenario (see :func:`resolve_scenario`).
    Raises :class:`ConfigError` naming file, key and allowed range.
    """
    file = resolve_scenario(path)
    raw = read_yaml_file(file)
    if raw is None:
        raise ConfigError(file, "(file)", "empty")
    if not isinstance(raw, dict):
        raise ConfigError(file, "(file)", "top level must be a mapping")
    ovr = tuple(overrides or ())
    apply_overrides(raw, ovr, file)
    return _validate(raw, file, ovr)
