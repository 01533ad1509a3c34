"""The DCS tag map (config/dcs_tags.yaml): which export column carries which signal, in which unit.

:func:`load_tag_map` validates the file (every problem a :class:`~hrsg_core.config.ConfigError`
naming the file and the key); :func:`unit_conversion` maps a tag's unit to our unit of its signal
through the one unit table (:mod:`hrsg_core.units`), for the validation and for the reader
(:mod:`hrsg_historian.dcs_csv`, which also takes :func:`normalize_unit` from here).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrsg_core import units
from hrsg_core.config import (
    ConfigError,
    check_mapping,
    check_number,
    check_sample_period,
)
from hrsg_core.names import SIGNAL_SETPOINT, SIGNAL_X2
from hrsg_core.params import read_yaml_file
from hrsg_core.paths import config_path
from hrsg_core.units import normalize_unit as normalize_unit
from hrsg_plant_sim.model import load_model_config

REQUIRED_SIGNALS: tuple[str, ...] = ("x1_c", "d1", "d2", "d3", "d4", "d5", "d6", "d7",
                                     "u_cmd_kg_s")
#: Signals a record may lack: the valve position, the operator setpoint in force and the
#: attemperator-outlet (x2) transmitter.
OPTIONAL_SIGNALS: tuple[str, ...] = ("valve_pos_kg_s", SIGNAL_SETPOINT, SIGNAL_X2)
SIGNALS: tuple[str, ...] = REQUIRED_SIGNALS + OPTIONAL_SIGNALS
RESAMPLE_METHODS: tuple[str, ...] = ("linear", "hold")
DEFAULT_QUALITY_MARKERS: tuple[str, ...] = (
    "bad", "bad input", "bad quality", "i/o timeout", "io timeout", "#n/a", "n/a", "na", "nan",
    "null", "none", "comm fail", "no data", "shutdown", "calc failed", "scan off", "pt created",
    "over range", "under range", "configure", "out of serv", "---", "?")

_SIGNAL_QUANTITY: dict[str, str] = {
    "x1_c": "temperature", "d4": "temperature", "d5": "temperature",
    "d1": "mass_flow", "d2": "mass_flow", "d7": "mass_flow",
    "u_cmd_kg_s": "mass_flow", "valve_pos_kg_s": "mass_flow",
    "d3": "heat_storage", "d6": "temperature_rate", SIGNAL_SETPOINT: "temperature",
    SIGNAL_X2: "temperature",
}
_VALVE_SIGNALS = ("u_cmd_kg_s", "valve_pos_kg_s")
_TOP_KEYS = ("timestamp", "resample", "tags", "constants", "quality_markers", "limits")
_TAG_KEYS = ("signal", "unit", "scale", "offset", "range", "description")
_BIG = 1e9


def unit_conversion(unit: str, signal: str, u_max_kg_s: float) -> tuple[float, float]:
    """(factor, offset) with ``our value = raw * factor + offset`` for ``signal`` (x1_c, d1..d7,
    u_cmd_kg_s, valve_pos_kg_s, aux:<name>); ``%`` of a valve signal is of ``u_max_kg_s``.
    Raises ``ValueError`` saying why the unit does not fit
    (:func:`hrsg_core.units.unit_conversion`)."""
    return units.unit_conversion(unit, signal, _SIGNAL_QUANTITY.get(signal),
                                 u_max_kg_s if signal in _VALVE_SIGNALS else None)


@dataclass(frozen=True)
class TagSpec:
    """One column of the export: which signal it carries and how to convert it.

    ``signal``: x1_c, d1..d7, u_cmd_kg_s, valve_pos_kg_s, setpoint_c, x2_c or aux:<name>;
    ``unit`` None: from the CSV header; engineering value = raw * scale + offset; ``range``:
    valid range in OUR unit.
    """

    column: str
    signal: str
    unit: str | None
    scale: float = 1.0
    offset: float = 0.0
    range: tuple[float, float] | None = None


@dataclass(frozen=True)
class DcsTagMap:
    """config/dcs_tags.yaml, validated (keys and units: that file's comments)."""

    tags: dict[str, TagSpec]
    time_column: str = "Timestamp"
    time_format: str | None = None
    utc_offset_h: float = 0.0
    dt_s: float = 1.0
    method: str = "linear"
    max_gap_s: float = 10.0
    d6_window_s: float = 10.0
    u_cmd_shift_samples: int = 1
    max_samples: int = 2_000_000
    constants: dict[str, float] = field(default_factory=dict)
    quality_markers: tuple[str, ...] = DEFAULT_QUALITY_MARKERS
    u_max_kg_s: float = 8.0
    source: str = "<in code>"


def _number(sec: Mapping[str, Any], key: str, file: Path, path: str, lo: float, hi: float,
            default: float) -> float:
    return default if key not in sec else check_number(sec[key], file, f"{path}.{key}", lo, hi)


def _section(raw: Mapping[str, Any], key: str, file: Path, allowed: Sequence[str]
             ) -> Mapping[str, Any]:
    value = raw.get(key)
    return {} if value is None else check_mapping(value, file, key, allowed)


def _tag(file: Path, column: str, spec: Any, seen: dict[str, str], u_max: float) -> TagSpec:
    key = f"tags.{column}"
    spec = check_mapping(spec, file, key, _TAG_KEYS)
    signal = str(spec.get("signal", ""))
    if signal not in SIGNALS and not (signal.startswith("aux:") and len(signal) > 4):
        raise ConfigError(file, f"{key}.signal",
                          f"{signal!r}: allowed {list(SIGNALS)} or aux:<name>")
    if signal[4:] in SIGNALS and signal.startswith("aux:"):
        raise ConfigError(file, f"{key}.signal", f"{signal!r}: {signal[4:]} is a signal of its "
                          f"own, map it as signal: {signal[4:]}")
    if signal in seen:
        raise ConfigError(file, f"{key}.signal", f"{signal} already mapped from {seen[signal]}")
    seen[signal] = column
    unit = spec.get("unit")
    if unit is not None:
        try:
            unit_conversion(str(unit), signal, u_max)
        except ValueError as exc:
            raise ConfigError(file, f"{key}.unit", str(exc)) from None
    rng = spec.get("range")
    if rng is not None:
        if (not isinstance(rng, Sequence) or isinstance(rng, str) or len(rng) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in rng)
                or not rng[0] < rng[1]):
            raise ConfigError(file, f"{key}.range", f"must be [lo, hi] with lo < hi, got {rng!r}")
        rng = (float(rng[0]), float(rng[1]))
    return TagSpec(column=column, signal=signal, unit=None if unit is None else str(unit),
                   scale=_number(spec, "scale", file, key, -_BIG, _BIG, 1.0),
                   offset=_number(spec, "offset", file, key, -_BIG, _BIG, 0.0), range=rng)


def load_tag_map(path: str | Path | None = None,
                 plant_yaml: str | Path | None = None) -> DcsTagMap:
    """Read and validate a tag map (default config/dcs_tags.yaml; ``u_max_kg_s`` from
    config/plant.yaml). Raises ConfigError (one line, naming the file and the key)."""
    file = Path(path) if path is not None else config_path("dcs_tags.yaml")
    try:
        return _load(file, plant_yaml)
    except ConfigError as exc:
        raise ConfigError(exc.file, exc.key, " ".join(exc.problem.split())) from None


def _load(file: Path, plant_yaml: str | Path | None) -> DcsTagMap:
    raw = read_yaml_file(file)
    if not isinstance(raw, Mapping):
        raise ConfigError(file, "(file)", f"must be a mapping with keys from {list(_TOP_KEYS)}, "
                          f"got {type(raw).__name__} (is this a tag map?)")
    check_mapping(raw, file, "", _TOP_KEYS)
    ts = _section(raw, "timestamp", file, ("column", "format", "utc_offset_h"))
    rs = _section(raw, "resample", file, ("dt_s", "method", "max_gap_s", "d6_window_s",
                                          "u_cmd_shift_samples"))
    lim = _section(raw, "limits", file, ("max_samples",))
    method = str(rs.get("method", "linear"))
    if method not in RESAMPLE_METHODS:
        raise ConfigError(file, "resample.method", f"{method!r}: allowed {list(RESAMPLE_METHODS)}")
    tags_raw = raw.get("tags")
    if not isinstance(tags_raw, Mapping) or not tags_raw:
        raise ConfigError(file, "tags", "missing or empty mapping column -> {signal, unit, ...}")
    plant = load_model_config(plant_yaml)
    u_max = plant.valve.u_max_kg_s
    seen: dict[str, str] = {}
    tags = {str(c): _tag(file, str(c), spec, seen, u_max) for c, spec in tags_raw.items()}
    consts_raw = raw.get("constants") or {}
    check_mapping(consts_raw, file, "constants", REQUIRED_SIGNALS)
    constants: dict[str, float] = {}
    for sig, val in consts_raw.items():
        if sig in seen:
            raise ConfigError(file, f"constants.{sig}", f"also mapped from tag {seen[sig]}")
        constants[str(sig)] = check_number(val, file, f"constants.{sig}", -_BIG, _BIG)
    markers = raw.get("quality_markers", list(DEFAULT_QUALITY_MARKERS))
    if not isinstance(markers, list) or not all(isinstance(m, str) for m in markers):
        raise ConfigError(file, "quality_markers", "must be a list of strings")
    fmt = ts.get("format")
    dt_s = check_sample_period(rs["dt_s"], file, "resample.dt_s") if "dt_s" in rs else 1.0
    return DcsTagMap(
        tags=tags, time_column=str(ts.get("column", "Timestamp")),
        time_format=None if fmt in (None, "auto") else str(fmt),
        utc_offset_h=_number(ts, "utc_offset_h", file, "timestamp", -14, 14, 0.0),
        dt_s=dt_s, method=method,
        max_gap_s=_number(rs, "max_gap_s", file, "resample", 0.0, 86400.0, 10.0),
        d6_window_s=_number(rs, "d6_window_s", file, "resample", 1e-3, 3600.0, 10.0),
        u_cmd_shift_samples=int(_number(rs, "u_cmd_shift_samples", file, "resample", 0, 1, 1)),
        max_samples=int(_number(lim, "max_samples", file, "limits", 1, 1e8, 2_000_000)),
        constants=constants, quality_markers=tuple(m.strip().lower() for m in markers),
        u_max_kg_s=u_max, source=str(file))
