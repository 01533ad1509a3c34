"""Read a DCS historian CSV export into Measurements (ROS-free).

A plant historian exports tags as CSV: a timestamp column, one column per tag, irregular
sampling, gaps, and bad-quality markers ("Bad", "I/O Timeout", "#N/A", empty cells...).
Units stand in the header (``TI-501 [degF]``, ``FI-101 (t/h)``) and/or in the tag map
``config/dcs_tags.yaml``, which maps a column to one of our signals (``x1_c``, ``d1``..``d7``,
``u_cmd_kg_s``, ``valve_pos_kg_s``, or ``aux:<name>`` for a tag kept only for reference, e.g. a
pressure) with unit, scale and offset.

Pipeline (:func:`read_dcs_csv`, :func:`read_dcs_csv_text`)
-----------------------------------------------------------
1. Lines are parsed one by one (``#`` lines are comments; delimiter ``,``, ``;`` or tab, taken
   from the header line; with ``;`` or tab a decimal comma is accepted). Line numbers in the
   report are 1-based physical lines of the file.
2. Timestamps: ISO 8601 / ``YYYY-mm-dd HH:MM:SS[.fff]`` (naive ones are in
   ``timestamp.utc_offset_h``), a configured ``strptime`` format, or epoch seconds (numbers).
   A row whose timestamp cannot be read or lies outside 1970..2100 is a *bad row* (dropped).
3. Time must increase: a row whose timestamp is not after the last kept row's (a historian
   clock step back, a DST fold, overlapping exports, duplicates) is dropped and reported with
   its line number (decision: drop and report, never reorder — reordering would silently merge
   two histories; the report makes the problem visible and the rest stays usable).
4. Cells: empty or a quality marker (case-insensitive, ``quality_markers`` in the tag map) is a
   *bad-quality* cell; text that is not a number, a non-finite number, or a value outside the
   tag's ``range`` is a *bad cell*. Each is counted per tag with line numbers. Bad cells are
   missing data, never zeros.
5. Conversion: ``engineering = raw * scale + offset`` in the tag's unit, then to our units:
   degF/K -> degC, t/h, kg/h, lb/h -> kg/s, bar/kPa/MPa/psi -> bar, ``%`` of valve range ->
   kg/s via ``valve.u_max_kg_s`` of config/plant.yaml (valve signals only), degF/s, K/s -> degC/s.
6. Resampling to ``dt_s`` on the grid ``t_k = t0 + k dt_s`` (``t0`` = first kept timestamp):
   ``linear`` interpolates between the two valid raw samples around ``t_k`` if they are at most
   ``max_gap_s`` apart; ``hold`` takes the last valid raw sample if it is at most ``max_gap_s``
   old. Anything else is NaN: gaps (also before a tag's first and after its last valid value)
   are reported with their time span and the bracketing line numbers.
7. ``d6`` (dd4/dt) is derived from the resampled ``d4`` when it is not a tag: the causal
   least-squares slope of ``d4`` over the last ``d6_window_s`` (at least 2 valid samples in the
   window, all of them valid), so a replay sees only what an online DCS would. ``d3`` (metal
   heat-storage term) is rarely a tag: ``constants: {d3: 0.0}`` supplies it (reported).
8. ``u_cmd_kg_s`` of sample k is the command tag at ``t_{k-1}`` (docs/CONTRACTS.md: the
   command the valve received over [t_{k-1}, t_k)); at k = 0 the value at ``t_0``.

Output: :class:`DcsLogResult` with one :class:`~hrsg_core.signals.Measurement` per grid
point (``source = SOURCE_DCS_LOG``), ``valid[k]`` (every required signal finite: x1_c, d1..d7,
u_cmd_kg_s; valve position is optional and carried with ``valve_pos_valid``), per-signal
masks, aux signals, and a :class:`DcsLogReport`. The reader never raises on bad *data*: a
missing mapped tag, a unit conflict or an empty file is an error in the report (``ok`` False)
with all-invalid samples. A malformed *tag map* raises
:class:`~hrsg_plant_sim.model.ConfigError`.
"""
from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_core.signals import SOURCE_DCS_LOG, Disturbances, Measurement
from hrsg_plant_sim.model import load_model_config

REQUIRED_SIGNALS: tuple[str, ...] = ("x1_c", "d1", "d2", "d3", "d4", "d5", "d6", "d7", "u_cmd_kg_s")
OPTIONAL_SIGNALS: tuple[str, ...] = ("valve_pos_kg_s",)
SIGNALS: tuple[str, ...] = REQUIRED_SIGNALS + OPTIONAL_SIGNALS
DEFAULT_QUALITY_MARKERS: tuple[str, ...] = (
    "bad", "bad input", "bad quality", "i/o timeout", "io timeout", "#n/a", "n/a", "na", "nan",
    "null", "none", "comm fail", "no data", "shutdown", "calc failed", "scan off", "pt created",
    "over range", "under range", "configure", "out of serv", "---", "?")
_EPOCH_MIN_S = 0.0
_EPOCH_MAX_S = 4102444800.0          # 2100-01-01T00:00:00Z
_UNIT_IN_HEADER = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")

# unit -> (quantity, factor, offset): value_in_our_unit = raw * factor + offset
_UNITS: dict[str, tuple[str, float, float]] = {
    "degc": ("temperature", 1.0, 0.0), "c": ("temperature", 1.0, 0.0),
    "°c": ("temperature", 1.0, 0.0), "deg c": ("temperature", 1.0, 0.0),
    "degf": ("temperature", 5.0 / 9.0, -32.0 * 5.0 / 9.0), "f": ("temperature", 5.0 / 9.0, -32.0 * 5.0 / 9.0),
    "°f": ("temperature", 5.0 / 9.0, -32.0 * 5.0 / 9.0), "deg f": ("temperature", 5.0 / 9.0, -32.0 * 5.0 / 9.0),
    "k": ("temperature", 1.0, -273.15),
    "kg/s": ("mass_flow", 1.0, 0.0), "t/h": ("mass_flow", 1000.0 / 3600.0, 0.0),
    "t/hr": ("mass_flow", 1000.0 / 3600.0, 0.0), "tph": ("mass_flow", 1000.0 / 3600.0, 0.0),
    "kg/h": ("mass_flow", 1.0 / 3600.0, 0.0), "kg/hr": ("mass_flow", 1.0 / 3600.0, 0.0),
    "lb/h": ("mass_flow", 0.45359237 / 3600.0, 0.0), "lb/hr": ("mass_flow", 0.45359237 / 3600.0, 0.0),
    "klb/h": ("mass_flow", 453.59237 / 3600.0, 0.0),
    "bar": ("pressure", 1.0, 0.0), "kpa": ("pressure", 0.01, 0.0), "mpa": ("pressure", 10.0, 0.0),
    "psi": ("pressure", 0.0689475729, 0.0), "pa": ("pressure", 1e-5, 0.0),
    "%": ("percent_valve", 1.0, 0.0), "pct": ("percent_valve", 1.0, 0.0),
    "degc/s": ("temperature_rate", 1.0, 0.0), "k/s": ("temperature_rate", 1.0, 0.0),
    "degf/s": ("temperature_rate", 5.0 / 9.0, 0.0), "degc/min": ("temperature_rate", 1.0 / 60.0, 0.0),
    "k*kg/s": ("heat_storage", 1.0, 0.0), "k kg/s": ("heat_storage", 1.0, 0.0),
}
_SIGNAL_QUANTITY: dict[str, str] = {
    "x1_c": "temperature", "d4": "temperature", "d5": "temperature",
    "d1": "mass_flow", "d2": "mass_flow", "d7": "mass_flow",
    "u_cmd_kg_s": "mass_flow", "valve_pos_kg_s": "mass_flow",
    "d3": "heat_storage", "d6": "temperature_rate",
}
_QUANTITY_UNIT = {"temperature": "degC", "mass_flow": "kg/s", "pressure": "bar",
                  "percent_valve": "%", "temperature_rate": "degC/s", "heat_storage": "K*kg/s"}
_VALVE_SIGNALS = ("u_cmd_kg_s", "valve_pos_kg_s")


def normalize_unit(unit: str) -> str:
    """Lower-case, no spaces around ``/`` and ``*``; ``deg F`` -> ``degf``."""
    u = unit.strip().lower()
    u = re.sub(r"\s*/\s*", "/", u)
    u = re.sub(r"\s*\*\s*", "*", u)
    u = re.sub(r"^deg\s+", "deg", u)
    return u


@dataclass(frozen=True)
class TagSpec:
    """One column of the export: which signal it carries and how to convert it."""

    column: str
    signal: str                    # x1_c, d1..d7, u_cmd_kg_s, valve_pos_kg_s or aux:<name>
    unit: str | None               # None: from the CSV header
    scale: float = 1.0
    offset: float = 0.0
    range: tuple[float, float] | None = None   # valid range in OUR unit of the signal


@dataclass(frozen=True)
class DcsTagMap:
    """config/dcs_tags.yaml, validated."""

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


def _cfg_number(sec: Mapping[str, Any], key: str, file: str, lo: float, hi: float,
                default: float | None = None) -> float:
    if key not in sec:
        if default is None:
            raise ConfigError(file, key, "missing")
        return default
    v = sec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= float(v) <= hi):
        raise ConfigError(file, key, f"must be a number in [{lo}, {hi}], got {v!r}")
    return float(v)


def _check_unit_for_signal(unit: str, signal: str, file: str, key: str) -> None:
    q = _UNITS.get(normalize_unit(unit))
    if q is None:
        raise ConfigError(file, key, f"unknown unit {unit!r} (known: {sorted(_UNITS)})")
    if signal.startswith("aux:"):
        return
    want = _SIGNAL_QUANTITY[signal]
    ok = q[0] == want or (q[0] == "percent_valve" and signal in _VALVE_SIGNALS)
    if not ok:
        raise ConfigError(file, key, f"unit {unit!r} ({q[0]}) does not fit signal {signal} ({want})")


def load_tag_map(path: str | Path | None = None, plant_yaml: str | Path | None = None) -> DcsTagMap:
    """Read and validate config/dcs_tags.yaml (``u_max_kg_s`` from config/plant.yaml)."""
    file = Path(path) if path is not None else config_path("dcs_tags.yaml")
    fname = str(file)
    try:
        raw = yaml.safe_load(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(file, "(file)", "not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(file, "(file)", f"invalid YAML: {exc}") from None
    if not isinstance(raw, Mapping):
        raise ConfigError(file, "(file)", "top level must be a mapping")
    allowed = {"timestamp", "resample", "tags", "constants", "quality_markers", "limits"}
    unknown = set(raw) - allowed
    if unknown:
        raise ConfigError(file, sorted(unknown)[0], f"unknown key (allowed: {sorted(allowed)})")
    ts = raw.get("timestamp") or {}
    rs = raw.get("resample") or {}
    lim = raw.get("limits") or {}
    if not isinstance(ts, Mapping) or not isinstance(rs, Mapping) or not isinstance(lim, Mapping):
        raise ConfigError(file, "timestamp/resample/limits", "must be mappings")
    method = str(rs.get("method", "linear"))
    if method not in ("linear", "hold"):
        raise ConfigError(file, "resample.method", f"{method!r}: allowed linear, hold")
    tags_raw = raw.get("tags")
    if not isinstance(tags_raw, Mapping) or not tags_raw:
        raise ConfigError(file, "tags", "missing or empty mapping column -> {signal, unit, ...}")
    tags: dict[str, TagSpec] = {}
    seen_signals: dict[str, str] = {}
    for column, spec in tags_raw.items():
        key = f"tags.{column}"
        if not isinstance(spec, Mapping):
            raise ConfigError(file, key, "must be a mapping {signal, unit, scale, offset, range}")
        extra = set(spec) - {"signal", "unit", "scale", "offset", "range", "description"}
        if extra:
            raise ConfigError(file, f"{key}.{sorted(extra)[0]}", "unknown key")
        signal = str(spec.get("signal", ""))
        if signal not in SIGNALS and not (signal.startswith("aux:") and len(signal) > 4):
            raise ConfigError(file, f"{key}.signal", f"{signal!r}: allowed {list(SIGNALS)} or aux:<name>")
        if signal in seen_signals:
            raise ConfigError(file, f"{key}.signal", f"{signal} already mapped from {seen_signals[signal]}")
        seen_signals[signal] = str(column)
        unit = spec.get("unit")
        if unit is not None:
            _check_unit_for_signal(str(unit), signal, fname, f"{key}.unit")
        rng = spec.get("range")
        if rng is not None:
            if (not isinstance(rng, Sequence) or len(rng) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in rng)
                    or not rng[0] < rng[1]):
                raise ConfigError(file, f"{key}.range", f"must be [lo, hi] with lo < hi, got {rng!r}")
            rng = (float(rng[0]), float(rng[1]))
        tags[str(column)] = TagSpec(
            column=str(column), signal=signal, unit=None if unit is None else str(unit),
            scale=_cfg_number(spec, "scale", fname, -1e9, 1e9, 1.0),
            offset=_cfg_number(spec, "offset", fname, -1e9, 1e9, 0.0), range=rng)
    consts_raw = raw.get("constants") or {}
    if not isinstance(consts_raw, Mapping):
        raise ConfigError(file, "constants", "must be a mapping signal -> value")
    constants: dict[str, float] = {}
    for sig, val in consts_raw.items():
        if sig not in REQUIRED_SIGNALS:
            raise ConfigError(file, f"constants.{sig}", f"not a signal; allowed {list(REQUIRED_SIGNALS)}")
        if sig in seen_signals:
            raise ConfigError(file, f"constants.{sig}", f"also mapped from tag {seen_signals[sig]}")
        constants[str(sig)] = _cfg_number(consts_raw, sig, fname, -1e9, 1e9)
    markers = raw.get("quality_markers", list(DEFAULT_QUALITY_MARKERS))
    if not isinstance(markers, list) or not all(isinstance(m, str) for m in markers):
        raise ConfigError(file, "quality_markers", "must be a list of strings")
    plant = load_model_config(plant_yaml)
    fmt = ts.get("format")
    return DcsTagMap(
        tags=tags, time_column=str(ts.get("column", "Timestamp")),
        time_format=None if fmt in (None, "auto") else str(fmt),
        utc_offset_h=_cfg_number(ts, "utc_offset_h", fname, -14, 14, 0.0),
        dt_s=_cfg_number(rs, "dt_s", fname, 1e-3, 3600.0, 1.0), method=method,
        max_gap_s=_cfg_number(rs, "max_gap_s", fname, 0.0, 86400.0, 10.0),
        d6_window_s=_cfg_number(rs, "d6_window_s", fname, 1e-3, 3600.0, 10.0),
        u_cmd_shift_samples=int(_cfg_number(rs, "u_cmd_shift_samples", fname, 0, 1, 1)),
        max_samples=int(_cfg_number(lim, "max_samples", fname, 1, 1e8, 2_000_000)),
        constants=constants, quality_markers=tuple(m.strip().lower() for m in markers),
        u_max_kg_s=plant.valve.u_max_kg_s, source=str(file))


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LineIssue:
    """A problem at one line (1-based physical line of the file)."""

    line: int
    reason: str
    column: str | None = None
    text: str = ""


@dataclass(frozen=True)
class Gap:
    """A stretch where a tag had no valid value for longer than allowed."""

    tag: str
    signal: str
    start_t_s: float              # seconds since t0
    end_t_s: float
    line_before: int | None       # line of the last valid value before the gap (None: start)
    line_after: int | None        # line of the first valid value after it (None: end of file)
    invalid_samples: int          # grid samples it made invalid

    @property
    def duration_s(self) -> float:
        return self.end_t_s - self.start_t_s


@dataclass
class DcsLogReport:
    """Everything that was wrong with an export, counted, with line numbers."""

    source: str
    lines_total: int = 0
    data_rows: int = 0
    rows_used: int = 0
    header_line: int | None = None
    t0_epoch_s: float | None = None
    bad_rows: list[LineIssue] = field(default_factory=list)
    non_monotonic: list[LineIssue] = field(default_factory=list)
    bad_quality: dict[str, list[LineIssue]] = field(default_factory=dict)
    bad_values: dict[str, list[LineIssue]] = field(default_factory=dict)
    unknown_columns: list[str] = field(default_factory=list)
    missing_tags: list[str] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    samples_total: int = 0
    samples_valid: int = 0
    invalid_by_signal: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No errors (warnings and bad cells are allowed: they are counted and masked)."""
        return not self.errors

    def bad_cell_count(self, tag: str | None = None) -> int:
        tags = [tag] if tag is not None else sorted(set(self.bad_quality) | set(self.bad_values))
        return sum(len(self.bad_quality.get(t, [])) + len(self.bad_values.get(t, [])) for t in tags)

    def text(self, max_lines: int = 10) -> str:
        """Human-readable summary (first ``max_lines`` line numbers of each kind)."""
        def lines(issues: Sequence[LineIssue]) -> str:
            shown = ", ".join(str(i.line) for i in issues[:max_lines])
            return shown + (f", ... (+{len(issues) - max_lines})" if len(issues) > max_lines else "")

        out = [f"DCS log {self.source}: {self.data_rows} data rows, {self.rows_used} used; "
               f"{self.samples_valid}/{self.samples_total} samples valid"
               + ("" if self.ok else f"; {len(self.errors)} ERROR(S)")]
        out += [f"  ERROR: {e}" for e in self.errors]
        out += [f"  warning: {w}" for w in self.warnings]
        if self.bad_rows:
            reasons = sorted({i.reason for i in self.bad_rows})
            out.append(f"  bad rows (dropped): {len(self.bad_rows)} at lines {lines(self.bad_rows)}"
                       f" ({'; '.join(reasons[:4])})")
        if self.non_monotonic:
            out.append(f"  non-monotonic timestamps (dropped): {len(self.non_monotonic)} at lines "
                       f"{lines(self.non_monotonic)}")
        for tag in sorted(set(self.bad_quality) | set(self.bad_values)):
            q, v = self.bad_quality.get(tag, []), self.bad_values.get(tag, [])
            if q:
                markers = sorted({i.text for i in q})
                out.append(f"  {tag}: {len(q)} bad-quality cells {markers[:5]} at lines {lines(q)}")
            if v:
                out.append(f"  {tag}: {len(v)} bad values at lines {lines(v)}")
        for g in self.gaps[:max_lines]:
            out.append(f"  gap {g.tag} ({g.signal}): {g.start_t_s:.1f}..{g.end_t_s:.1f} s "
                       f"({g.duration_s:.1f} s, {g.invalid_samples} samples invalid; lines "
                       f"{g.line_before}..{g.line_after})")
        if len(self.gaps) > max_lines:
            out.append(f"  ... {len(self.gaps) - max_lines} more gaps")
        if self.invalid_by_signal:
            out.append("  invalid samples by signal: " + ", ".join(
                f"{s}={n}" for s, n in sorted(self.invalid_by_signal.items()) if n))
        return "\n".join(out)


@dataclass
class DcsLogResult:
    """Resampled measurements with their validity and the report."""

    measurements: list[Measurement]
    valid: list[bool]                       # every required signal finite at this sample
    signal_valid: dict[str, list[bool]]     # per signal (x1_c, d1..d7, u_cmd_kg_s, valve_pos_kg_s)
    aux: dict[str, list[float]]             # aux:<name> signals, NaN where invalid
    report: DcsLogReport


# --------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------
def split_header(name: str) -> tuple[str, str | None]:
    """``"TI-501 [degF]"`` -> ``("TI-501", "degF")``; no unit -> ``(name, None)``."""
    m = _UNIT_IN_HEADER.match(name)
    if m and m.group(1):
        return m.group(1).strip(), (m.group(2).strip() or None)
    return name.strip(), None


def _parse_time(text: str, fmt: str | None, tz: timezone) -> float | None:
    s = text.strip()
    if not s:
        return None
    try:
        if fmt:
            dt = datetime.strptime(s, fmt)
        else:
            try:
                value = float(s.replace(",", ".")) if re.fullmatch(r"[+-]?\d+([.,]\d*)?", s) else None
            except ValueError:
                value = None
            if value is not None:
                return value if _EPOCH_MIN_S <= value <= _EPOCH_MAX_S else None
            dt = datetime.fromisoformat(s.replace("Z", "+00:00") if s.endswith("Z") else s)
        if dt.tzinfo is None:
            dt = dt.replace(tzinfo=tz)
        t = dt.timestamp()
    except (ValueError, OverflowError, OSError, TypeError):
        return None
    if not math.isfinite(t) or not (_EPOCH_MIN_S <= t <= _EPOCH_MAX_S):
        return None
    return t


def _parse_number(text: str, decimal_comma: bool) -> float | None:
    s = text.strip()
    if decimal_comma and "," in s and "." not in s:
        s = s.replace(",", ".")
    if not s or len(s) > 64:
        return None
    try:
        return float(s)
    except ValueError:
        return None


def _detect_delimiter(line: str) -> str:
    counts = {d: line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] > 0 else ","


def _empty_result(report: DcsLogReport) -> DcsLogResult:
    return DcsLogResult(measurements=[], valid=[], signal_valid={s: [] for s in SIGNALS}, aux={},
                        report=report)


def read_dcs_csv(path: str | Path, tag_map: DcsTagMap | None = None, *,
                 dt_s: float | None = None, method: str | None = None) -> DcsLogResult:
    """Read an export file (see the module docstring). Unreadable file -> error in the report."""
    tmap = tag_map if tag_map is not None else load_tag_map()
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        report = DcsLogReport(source=str(p))
        report.errors.append(f"cannot read {p}: {exc.strerror or exc}")
        return _empty_result(report)
    text = raw.decode("utf-8-sig", errors="replace")
    return read_dcs_csv_text(text, tmap, source=str(p), dt_s=dt_s, method=method)


def read_dcs_csv_text(text: str, tag_map: DcsTagMap, *, source: str = "<text>",
                      dt_s: float | None = None, method: str | None = None) -> DcsLogResult:
    """Read export text. Never raises on bad data; see :class:`DcsLogReport`."""
    report = DcsLogReport(source=source)
    dt = tag_map.dt_s if dt_s is None else float(dt_s)
    meth = tag_map.method if method is None else method
    if not (math.isfinite(dt) and dt > 0):
        report.errors.append(f"dt_s={dt_s!r} must be a positive number")
        return _empty_result(report)
    if meth not in ("linear", "hold"):
        report.errors.append(f"method {method!r} is not linear or hold")
        return _empty_result(report)
    tz = timezone(timedelta(hours=tag_map.utc_offset_h))
    lines = text.replace("\x00", "").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    report.lines_total = len(lines)

    # header: first non-comment, non-blank line
    header_idx = next((i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")), None)
    if header_idx is None:
        report.errors.append("no header line (file empty or only comments)")
        return _empty_result(report)
    report.header_line = header_idx + 1
    delim = _detect_delimiter(lines[header_idx])
    decimal_comma = delim != ","
    try:
        header = next(csv.reader([lines[header_idx]], delimiter=delim))
    except csv.Error as exc:
        report.errors.append(f"line {header_idx + 1}: unreadable header ({exc})")
        return _empty_result(report)
    names: list[str] = []
    header_units: list[str | None] = []
    for cell in header:
        n, u = split_header(cell)
        names.append(n)
        header_units.append(u)

    # time column
    lowered = [n.lower() for n in names]
    if tag_map.time_column.lower() in lowered:
        t_col = lowered.index(tag_map.time_column.lower())
    elif names and re.search(r"time|date", names[0], re.IGNORECASE):
        t_col = 0
        report.warnings.append(f"time column {tag_map.time_column!r} not found; using first "
                               f"column {names[0]!r}")
    else:
        report.errors.append(f"line {header_idx + 1}: no time column {tag_map.time_column!r} "
                             f"in header {names[:8]}")
        return _empty_result(report)

    # map columns to tags
    col_of_tag: dict[str, int] = {}
    tag_factor: dict[str, tuple[float, float]] = {}     # raw -> our unit: raw*f + o (after scale/offset)
    for j, n in enumerate(names):
        if j == t_col:
            continue
        if n in tag_map.tags:
            if n in col_of_tag:
                report.errors.append(f"line {header_idx + 1}: column {n!r} appears twice; "
                                     "the second is ignored")
                continue
            col_of_tag[n] = j
        elif n:
            report.unknown_columns.append(n)
    if report.unknown_columns:
        report.warnings.append(f"columns not in the tag map (ignored): {report.unknown_columns}")
    usable_tags: dict[str, TagSpec] = {}
    for tag, spec in tag_map.tags.items():
        if tag not in col_of_tag:
            report.missing_tags.append(tag)
            report.errors.append(f"mapped tag {tag!r} ({spec.signal}) is missing from the file")
            continue
        hu = header_units[col_of_tag[tag]]
        unit = spec.unit
        if unit is not None and hu is not None and normalize_unit(hu) != normalize_unit(unit):
            report.errors.append(f"tag {tag!r}: header unit {hu!r} contradicts the tag map's "
                                 f"{unit!r}; tag not used")
            continue
        unit = unit if unit is not None else hu
        if unit is None:
            report.errors.append(f"tag {tag!r}: no unit in the header or the tag map; tag not used")
            continue
        q = _UNITS.get(normalize_unit(unit))
        want = _SIGNAL_QUANTITY.get(spec.signal)
        if q is None or (want is not None and q[0] != want
                         and not (q[0] == "percent_valve" and spec.signal in _VALVE_SIGNALS)):
            report.errors.append(f"tag {tag!r}: unit {unit!r} cannot be converted for signal "
                                 f"{spec.signal}; tag not used")
            continue
        factor, off = q[1], q[2]
        if q[0] == "percent_valve" and spec.signal in _VALVE_SIGNALS:
            factor, off = tag_map.u_max_kg_s / 100.0, 0.0
        usable_tags[tag] = spec
        tag_factor[tag] = (factor, off)

    # rows
    times: list[float] = []
    row_lines: list[int] = []
    cells: dict[str, list[float]] = {t: [] for t in usable_tags}
    markers = set(tag_map.quality_markers)
    last_t = -math.inf
    ncols = len(names)
    for i in range(header_idx + 1, len(lines)):
        line = lines[i]
        lineno = i + 1
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        report.data_rows += 1
        try:
            row = next(csv.reader([line], delimiter=delim))
        except (csv.Error, StopIteration) as exc:
            report.bad_rows.append(LineIssue(lineno, f"unparseable CSV ({exc})"))
            continue
        if len(row) <= t_col:
            report.bad_rows.append(LineIssue(lineno, f"{len(row)} columns, no timestamp"))
            continue
        t = _parse_time(row[t_col], tag_map.time_format, tz)
        if t is None:
            report.bad_rows.append(LineIssue(lineno, "unreadable or out-of-range timestamp",
                                             names[t_col], row[t_col][:40]))
            continue
        if t <= last_t:
            report.non_monotonic.append(LineIssue(lineno, "timestamp not after the previous row's",
                                                  names[t_col], row[t_col][:40]))
            continue
        if len(row) != ncols:
            report.warnings.append(f"line {lineno}: {len(row)} columns, header has {ncols}")
        last_t = t
        times.append(t)
        row_lines.append(lineno)
        for tag, spec in usable_tags.items():
            j = col_of_tag[tag]
            cell = row[j] if j < len(row) else ""
            key = cell.strip().lower()
            if key == "" or key in markers:
                report.bad_quality.setdefault(tag, []).append(
                    LineIssue(lineno, "bad quality", tag, cell.strip()[:40] or "<empty>"))
                cells[tag].append(math.nan)
                continue
            v = _parse_number(cell, decimal_comma)
            if v is None or not math.isfinite(v):
                report.bad_values.setdefault(tag, []).append(
                    LineIssue(lineno, "not a finite number", tag, cell.strip()[:40]))
                cells[tag].append(math.nan)
                continue
            factor, off = tag_factor[tag]
            with np.errstate(all="ignore"):
                value = float((v * spec.scale + spec.offset) * factor + off)
            if not math.isfinite(value):
                report.bad_values.setdefault(tag, []).append(
                    LineIssue(lineno, "overflow in conversion", tag, cell.strip()[:40]))
                cells[tag].append(math.nan)
                continue
            if spec.range is not None and not (spec.range[0] <= value <= spec.range[1]):
                report.bad_values.setdefault(tag, []).append(
                    LineIssue(lineno, f"outside range {list(spec.range)}", tag, cell.strip()[:40]))
                cells[tag].append(math.nan)
                continue
            cells[tag].append(value)
    report.rows_used = len(times)
    if not times:
        report.errors.append("no data row with a readable timestamp")
        return _empty_result(report)

    t0 = times[0]
    report.t0_epoch_s = t0
    span = times[-1] - t0
    n = int(math.floor(span / dt + 1e-9)) + 1
    if n > tag_map.max_samples:
        report.errors.append(f"time span {span:.0f} s at dt_s={dt} gives {n} samples, more than "
                             f"limits.max_samples={tag_map.max_samples}; check the timestamps")
        return _empty_result(report)
    grid_rel = np.arange(n, dtype=float) * dt
    t_arr = np.asarray(times) - t0
    line_arr = np.asarray(row_lines)

    # resample each tag
    resampled: dict[str, np.ndarray] = {}
    for tag, spec in usable_tags.items():
        v = np.asarray(cells[tag], dtype=float)
        ok = np.isfinite(v)
        ts, vs, ls = t_arr[ok], v[ok], line_arr[ok]
        out = _resample(ts, vs, grid_rel, meth, tag_map.max_gap_s)
        if ts.size == 0:
            report.errors.append(f"tag {tag!r} ({spec.signal}) has no valid value in the file")
        else:
            _record_gaps(report, tag, spec.signal, ts, ls, grid_rel, out, tag_map.max_gap_s)
        resampled[spec.signal] = out

    signals: dict[str, np.ndarray] = {}
    for sig in SIGNALS:
        if sig in resampled:
            signals[sig] = resampled[sig]
        elif sig in tag_map.constants:
            signals[sig] = np.full(n, tag_map.constants[sig])
    if "d6" not in signals and "d4" in signals:
        signals["d6"] = _causal_slope(signals["d4"], dt, tag_map.d6_window_s)
        report.warnings.append(f"d6 derived from d4 (causal least-squares slope over "
                               f"{tag_map.d6_window_s:g} s)")
    for sig in tag_map.constants:
        if sig not in resampled:
            report.warnings.append(f"{sig} not a tag: constant {tag_map.constants[sig]:g} from the tag map")
    for sig in REQUIRED_SIGNALS:
        if sig not in signals:
            if not any(s.signal == sig for s in tag_map.tags.values()):
                report.errors.append(f"signal {sig} has no tag and no constant in the tag map")
            signals[sig] = np.full(n, math.nan)
    if "u_cmd_kg_s" in signals and tag_map.u_cmd_shift_samples == 1 and n > 1:
        u = signals["u_cmd_kg_s"]
        signals["u_cmd_kg_s"] = np.concatenate([u[:1], u[:-1]])
    valve = signals.get("valve_pos_kg_s", np.full(n, math.nan))

    sig_valid = {s: np.isfinite(signals[s]) for s in REQUIRED_SIGNALS}
    sig_valid["valve_pos_kg_s"] = np.isfinite(valve)
    valid = np.logical_and.reduce([sig_valid[s] for s in REQUIRED_SIGNALS])
    report.samples_total = n
    report.samples_valid = int(valid.sum())
    report.invalid_by_signal = {s: int((~m).sum()) for s, m in sig_valid.items()}

    measurements: list[Measurement] = []
    for k in range(n):
        d = Disturbances(*(float(signals[f"d{i}"][k]) for i in range(1, 8)))
        vp = float(valve[k])
        measurements.append(Measurement(
            sample_index=k, t_s=k * dt, dt_s=dt, x1_c=float(signals["x1_c"][k]), d=d,
            u_cmd_kg_s=float(signals["u_cmd_kg_s"][k]), valve_pos_kg_s=vp,
            valve_pos_valid=bool(math.isfinite(vp)), source=SOURCE_DCS_LOG))
    aux = {spec.signal[4:]: resampled[spec.signal].tolist()
           for spec in usable_tags.values() if spec.signal.startswith("aux:")}
    return DcsLogResult(measurements=measurements, valid=[bool(x) for x in valid],
                        signal_valid={s: [bool(x) for x in m] for s, m in sig_valid.items()},
                        aux=aux, report=report)


def _resample(ts: np.ndarray, vs: np.ndarray, grid: np.ndarray, method: str,
              max_gap_s: float) -> np.ndarray:
    """Values on ``grid`` from valid raw samples (strictly increasing ``ts``); NaN in gaps."""
    out = np.full(grid.shape, math.nan)
    if ts.size == 0:
        return out
    a = np.searchsorted(ts, grid, side="right") - 1          # ts[a] <= t
    has_a = a >= 0
    ac = np.clip(a, 0, ts.size - 1)
    if method == "hold":
        ok = has_a & (grid - ts[ac] <= max_gap_s + 1e-9)
        out[ok] = vs[ac[ok]]
        return out
    exact = has_a & (np.abs(grid - ts[ac]) <= 1e-9)
    b = ac + 1
    has_b = has_a & (b < ts.size)
    bc = np.clip(b, 0, ts.size - 1)
    span = ts[bc] - ts[ac]
    inner = has_b & ~exact & (span <= max_gap_s + 1e-9) & (span > 0)
    out[exact] = vs[ac[exact]]
    with np.errstate(all="ignore"):
        w = (grid - ts[ac]) / np.where(span > 0, span, 1.0)
        interp = vs[ac] + w * (vs[bc] - vs[ac])
    interp_ok = inner & np.isfinite(interp)
    out[interp_ok] = interp[interp_ok]
    return out


def _record_gaps(report: DcsLogReport, tag: str, signal: str, ts: np.ndarray, ls: np.ndarray,
                 grid: np.ndarray, out: np.ndarray, max_gap_s: float) -> None:
    """Report every stretch of invalid grid samples of one tag with its bracketing lines."""
    bad = ~np.isfinite(out)
    if not bad.any():
        return
    k = 0
    n = grid.size
    while k < n:
        if not bad[k]:
            k += 1
            continue
        start = k
        while k < n and bad[k]:
            k += 1
        t_start, t_end = float(grid[start]), float(grid[k - 1])
        before = np.searchsorted(ts, t_start, side="right") - 1
        after = np.searchsorted(ts, t_end, side="left")
        report.gaps.append(Gap(
            tag=tag, signal=signal,
            start_t_s=float(ts[before]) if before >= 0 else 0.0,
            end_t_s=float(ts[after]) if after < ts.size else t_end,
            line_before=int(ls[before]) if before >= 0 else None,
            line_after=int(ls[after]) if after < ts.size else None,
            invalid_samples=k - start))


def _causal_slope(x: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    """Least-squares slope of x over the last ``window_s`` (all samples valid), per sample.

    ``m = max(2, round(window_s / dt) + 1)`` samples per window; the first ``m - 1`` samples
    use the shorter window available (>= 2 samples); sample 0 has none and is NaN.
    """
    n = x.size
    m = max(2, int(round(window_s / dt)) + 1)
    out = np.full(n, math.nan)
    bad = (~np.isfinite(x)).astype(float)
    xz = np.where(np.isfinite(x), x, 0.0)
    for k in range(1, min(m - 1, n)):                     # short windows at the start
        seg = x[:k + 1]
        if np.all(np.isfinite(seg)):
            tc = np.arange(seg.size, dtype=float) * dt
            tc -= tc.mean()
            out[k] = float(np.dot(tc, seg) / np.dot(tc, tc))
    if n >= m:
        tc = (np.arange(m, dtype=float) - (m - 1) / 2.0) * dt
        weights = tc / np.dot(tc, tc)
        full = np.convolve(xz, weights[::-1], mode="valid")      # full[j] covers x[j:j+m]
        nbad = np.convolve(bad, np.ones(m), mode="valid")
        idx = np.arange(m - 1, n)
        ok = nbad < 0.5
        out[idx[ok]] = full[ok]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hrsg_replay.dcs_csv FILE [--tags config/dcs_tags.yaml] [--dt-s 1]``."""
    parser = argparse.ArgumentParser(prog="python -m hrsg_replay.dcs_csv",
                                     description="read a DCS historian CSV export and report")
    parser.add_argument("csv")
    parser.add_argument("--tags", default=None, help="tag map (default config/dcs_tags.yaml)")
    parser.add_argument("--dt-s", type=float, default=None)
    parser.add_argument("--method", choices=("linear", "hold"), default=None)
    args = parser.parse_args(argv)
    try:
        tmap = load_tag_map(args.tags)
    except ConfigError as exc:
        print(f"dcs_log: config error: {exc}", file=sys.stderr)
        return 2
    result = read_dcs_csv(args.csv, tmap, dt_s=args.dt_s, method=args.method)
    print(result.report.text())
    return 0 if result.report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
