"""Read a DCS historian CSV export into Measurements on a regular grid (ROS-free).

:func:`read_dcs_csv` / :func:`read_dcs_csv_text` parse the export (``#`` comments; ``,``, ``;`` or
tab; a decimal comma with ``;`` or tab), map columns through the tag map
(:mod:`hrsg_historian.dcs_tags`), convert to our units, drop rows whose timestamp is unreadable or
not after the previous row's, mask bad-quality and bad cells, resample to ``dt_s`` (``linear`` or
``hold``, never across more than ``max_gap_s``), derive ``d6`` from ``d4`` when it is not a tag,
and give sample k the command of ``t_{k-1}``. A column mapped to ``setpoint_c`` (optional)
gives each sample's ``setpoint_c`` (NaN where invalid; without one, every sample's is NaN and
the report says so); a column mapped to ``x2_c`` (optional, resampled like the process
values) each sample's measured attemperator-outlet temperature ``x2_c`` (NaN where invalid;
without one, NaN throughout and the report says the record has no x2 transmitter). Bad DATA
never raises: it is counted in the
:class:`~hrsg_historian.dcs_report.DcsLogReport` (errors make ``ok`` False and leave no valid
sample). ``python -m hrsg_historian.dcs_csv FILE`` prints that report.
"""
from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from hrsg_core.config import SAMPLE_PERIOD_RANGE_S, ConfigError, check_sample_period
from hrsg_core.names import SIGNAL_SETPOINT, SIGNAL_X2
from hrsg_core.signals import SOURCE_DCS_LOG, Disturbances, Measurement
from hrsg_historian.dcs_report import DcsLogReport, DcsLogResult, Gap, LineIssue, empty_result
from hrsg_historian.dcs_tags import (
    REQUIRED_SIGNALS,
    RESAMPLE_METHODS,
    SIGNALS,
    DcsTagMap,
    TagSpec,
    load_tag_map,
    normalize_unit,
    unit_conversion,
)

_EPOCH_MIN_S = 0.0
_EPOCH_MAX_S = 4102444800.0          # 2100-01-01T00:00:00Z
_UNIT_IN_HEADER = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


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
            if re.fullmatch(r"[+-]?\d+([.,]\d*)?", s):
                value = float(s.replace(",", "."))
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


def _has_utc_offset(text: str) -> bool:
    """True if an ISO timestamp carries its zone (``Z`` or ``+hh:mm``/``-hhmm``)."""
    return re.search(r"(Z|[+-]\d{2}:?\d{2})\s*$", text.strip()) is not None and ":" in text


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


def decode_export(raw: bytes) -> tuple[str | None, str | None]:
    """``(text, None)`` for UTF-8 bytes (a BOM is dropped), else ``(None, why)``: where the first
    non-UTF-8 byte is, which encoding the file looks like and how to convert it."""
    try:
        return raw.decode("utf-8-sig"), None
    except UnicodeDecodeError as exc:
        pos = exc.start
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        enc, iconv = "UTF-16", "UTF-16"
    else:
        try:
            raw.decode("cp1252")
            enc, iconv = "Windows-1252 (Latin-1)", "CP1252"
        except UnicodeDecodeError:
            enc, iconv = "ISO-8859-1 (Latin-1)", "LATIN1"
    line = raw.count(b"\n", 0, pos) + 1
    col = pos - (raw.rfind(b"\n", 0, pos) + 1) + 1
    shown = raw[pos:pos + 1].decode("latin-1") if iconv != "UTF-16" else ""
    return None, (f"not UTF-8 text: byte 0x{raw[pos]:02X} at line {line}, column {col}"
                  + (f" ({shown!r} in Latin-1)" if shown.isprintable() and shown else "")
                  + f"; the file looks like {enc}: convert it with "
                  f"`iconv -f {iconv} -t UTF-8 FILE > FILE.utf8` (or export it as UTF-8)")


def read_dcs_csv(path: str | Path, tag_map: DcsTagMap | None = None, *,
                 dt_s: float | None = None, method: str | None = None) -> DcsLogResult:
    """Read an export file; an unreadable or non-UTF-8 file is an error in the report."""
    tmap = tag_map if tag_map is not None else load_tag_map()
    p = Path(path)
    report = DcsLogReport(source=str(p))
    try:
        raw = p.read_bytes()
    except OSError as exc:
        report.errors.append(f"cannot read {p}: {exc.strerror or exc}")
        return empty_result(report)
    text, problem = decode_export(raw)
    if text is None:
        report.errors.append(f"{p}: {problem}")
        return empty_result(report)
    return read_dcs_csv_text(text, tmap, source=str(p), dt_s=dt_s, method=method)


@dataclass(frozen=True)
class _Header:
    index: int                       # 0-based line index
    delim: str
    names: list[str]
    units: list[str | None]
    t_col: int


def _read_header(lines: Sequence[str], tag_map: DcsTagMap,
                 report: DcsLogReport) -> _Header | None:
    idx = next((i for i, ln in enumerate(lines)
                if ln.strip() and not ln.lstrip().startswith("#")), None)
    if idx is None:
        report.errors.append("no header line (file empty or only comments)")
        return None
    report.header_line = idx + 1
    delim = _detect_delimiter(lines[idx])
    try:
        cells = next(csv.reader([lines[idx]], delimiter=delim))
    except csv.Error as exc:
        report.errors.append(f"line {idx + 1}: unreadable header ({exc})")
        return None
    names, units = [], []
    for cell in cells:
        n, u = split_header(cell)
        names.append(n)
        units.append(u)
    lowered = [n.lower() for n in names]
    if tag_map.time_column.lower() not in lowered:
        report.errors.append(
            f"{tag_map.source}: timestamp.column: {tag_map.time_column!r} is not a column of "
            f"{report.source} (header line {idx + 1}); columns found: {names[:12]}"
            + (" ..." if len(names) > 12 else "") + "; set timestamp.column to the time column")
        return None
    return _Header(idx, delim, names, units, lowered.index(tag_map.time_column.lower()))


def _usable_tags(h: _Header, tag_map: DcsTagMap, report: DcsLogReport
                 ) -> tuple[dict[str, int], dict[str, tuple[float, float]]]:
    """Column index and (factor, offset) to our unit of every mapped tag that can be used."""
    col_of_tag: dict[str, int] = {}
    for j, n in enumerate(h.names):
        if j == h.t_col:
            continue
        if n in tag_map.tags:
            if n in col_of_tag:
                report.errors.append(f"line {h.index + 1}: column {n!r} appears twice "
                                     f"(columns {col_of_tag[n] + 1} and {j + 1}): which one is "
                                     "the tag is ambiguous; remove or rename one in the export")
                continue
            col_of_tag[n] = j
        elif n:
            report.unknown_columns.append(n)
    if report.unknown_columns:
        report.warnings.append(f"columns not in the tag map (ignored): {report.unknown_columns}")
    conv: dict[str, tuple[float, float]] = {}
    for tag, spec in tag_map.tags.items():
        if tag not in col_of_tag:
            report.missing_tags.append(tag)
            report.errors.append(f"mapped tag {tag!r} ({spec.signal}) is missing from the file")
            continue
        hu = h.units[col_of_tag[tag]]
        unit = spec.unit
        if unit is not None and hu is not None and normalize_unit(hu) != normalize_unit(unit):
            report.errors.append(f"tag {tag!r}: header unit {hu!r} contradicts the tag map's "
                                 f"{unit!r}; tag not used")
            continue
        unit = unit if unit is not None else hu
        if unit is None:
            report.errors.append(f"tag {tag!r}: no unit in the header or the tag map; tag not used")
            continue
        try:
            conv[tag] = unit_conversion(unit, spec.signal, tag_map.u_max_kg_s)
        except ValueError as exc:
            report.errors.append(f"tag {tag!r}: {exc}; tag not used")
    return {t: col_of_tag[t] for t in conv}, conv


def _cell_value(cell: str, lineno: int, tag: str, spec: TagSpec, conv: tuple[float, float],
                markers: set[str], decimal_comma: bool, report: DcsLogReport) -> float:
    """The cell in our unit, or NaN with the problem counted in the report."""
    key = cell.strip().lower()
    if key == "" or key in markers:
        report.bad_quality.setdefault(tag, []).append(
            LineIssue(lineno, "bad quality", tag, cell.strip()[:40] or "<empty>"))
        return math.nan
    v = _parse_number(cell, decimal_comma)
    problem = None
    value = math.nan
    if v is None or not math.isfinite(v):
        problem = "not a finite number"
        if not decimal_comma and re.fullmatch(r"\s*[+-]?\d+,\d+\s*", cell):
            problem = ("a decimal comma in a comma-separated file: export with '.' decimals or "
                       "';' as the separator")
    else:
        with np.errstate(all="ignore"):
            value = float((v * spec.scale + spec.offset) * conv[0] + conv[1])
        raw = v * spec.scale + spec.offset
        if not math.isfinite(value):
            problem = "overflow in conversion"
        elif spec.range is not None and not (spec.range[0] <= value <= spec.range[1]):
            problem = f"outside range {list(spec.range)}"
            if conv != (1.0, 0.0) and spec.range[0] <= raw <= spec.range[1]:
                problem += (" after the unit conversion, inside it without: is the unit in "
                            "the header (or tag map) the data's?")
    if problem is not None:
        report.bad_values.setdefault(tag, []).append(LineIssue(lineno, problem, tag,
                                                               cell.strip()[:40]))
        return math.nan
    return value


def _read_rows(lines: Sequence[str], h: _Header, tag_map: DcsTagMap, cols: dict[str, int],
               conv: dict[str, tuple[float, float]], report: DcsLogReport
               ) -> tuple[list[float], list[int], dict[str, list[float]]]:
    """Epoch times, line numbers and per-tag values (our units, NaN if bad) of the kept rows."""
    tz = timezone(timedelta(hours=tag_map.utc_offset_h))
    times: list[float] = []
    row_lines: list[int] = []
    cells: dict[str, list[float]] = {t: [] for t in cols}
    markers = set(tag_map.quality_markers)
    last_t, last_line = -math.inf, 0
    zone_of_first: tuple[bool, int, str] | None = None      # (has a UTC offset, line, text)
    for i in range(h.index + 1, len(lines)):
        line, lineno = lines[i], i + 1
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        report.data_rows += 1
        try:
            row = next(csv.reader([line], delimiter=h.delim))
        except (csv.Error, StopIteration) as exc:
            report.bad_rows.append(LineIssue(lineno, f"unparseable CSV ({exc})"))
            continue
        if len(row) <= h.t_col:
            report.bad_rows.append(LineIssue(lineno, f"{len(row)} columns, no timestamp"))
            continue
        t = _parse_time(row[h.t_col], tag_map.time_format, tz)
        if t is None:
            report.bad_rows.append(LineIssue(lineno, "unreadable or out-of-range timestamp",
                                             h.names[h.t_col], row[h.t_col][:40]))
            continue
        zoned = _has_utc_offset(row[h.t_col])
        if zone_of_first is None:
            zone_of_first = (zoned, lineno, row[h.t_col].strip()[:40])
        elif zoned != zone_of_first[0] and zone_of_first[1] >= 0:
            report.warnings.append(
                f"line {lineno}: timestamp {row[h.t_col].strip()[:40]!r} "
                f"{'has' if zoned else 'has no'} UTC offset, line {zone_of_first[1]}'s "
                f"{zone_of_first[2]!r} {'has none' if zoned else 'has one'}: the file mixes "
                f"UTC and local times (unmarked ones read at utc_offset_h="
                f"{tag_map.utc_offset_h:g}); rows out of time order for that are dropped as "
                "not increasing")
            zone_of_first = (zone_of_first[0], -1, zone_of_first[2])   # warn once
        if t <= last_t:
            report.non_monotonic.append(LineIssue(
                lineno, f"timestamp not after line {last_line}'s", h.names[h.t_col],
                row[h.t_col][:40]))
            continue
        if len(row) != len(h.names):
            report.warnings.append(f"line {lineno}: {len(row)} columns, header has "
                                   f"{len(h.names)}")
        last_t, last_line = t, lineno
        times.append(t)
        row_lines.append(lineno)
        for tag, j in cols.items():
            cells[tag].append(_cell_value(row[j] if j < len(row) else "", lineno, tag,
                                          tag_map.tags[tag], conv[tag], markers, h.delim != ",",
                                          report))
    return times, row_lines, cells


def _too_few_rows(report: DcsLogReport) -> str:
    """Why fewer than 2 rows are usable (the replay needs 2 rows increasing in time)."""
    n = report.rows_used
    why = [f"{n} data row{'' if n == 1 else 's'} with a readable timestamp increasing in time: "
           "need at least 2"]
    if report.non_monotonic:
        first = report.non_monotonic[0]
        why.append(f"rows are not increasing in time from line {first.line} ({first.text!r}, "
                   f"{first.reason}); {len(report.non_monotonic)} rows dropped for that (rows "
                   "in reverse time order? sort the export by time)")
    if report.bad_rows:
        nb = len(report.bad_rows)
        why.append(f"{nb} row{'' if nb == 1 else 's'} with an unreadable timestamp, first at "
                   f"line {report.bad_rows[0].line}")
    return "; ".join(why)


def read_dcs_csv_text(text: str, tag_map: DcsTagMap, *, source: str = "<text>",
                      dt_s: float | None = None, method: str | None = None) -> DcsLogResult:
    """Read export text (module docstring). Never raises on bad data; see the report."""
    report = DcsLogReport(source=source)
    dt = tag_map.dt_s if dt_s is None else dt_s
    meth = tag_map.method if method is None else method
    try:
        dt = check_sample_period(dt, source, "dt_s")
    except ConfigError as exc:
        report.errors.append(f"dt_s: {exc.problem} (the sample periods the estimators are "
                             f"built for, {list(SAMPLE_PERIOD_RANGE_S)} s)")
        return empty_result(report)
    if meth not in RESAMPLE_METHODS:
        report.errors.append(f"method {method!r} is not one of {list(RESAMPLE_METHODS)}")
        return empty_result(report)
    lines = text.replace("\x00", "").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    header = _read_header(lines, tag_map, report)
    if header is None:
        return empty_result(report)
    cols, conv = _usable_tags(header, tag_map, report)
    times, row_lines, cells = _read_rows(lines, header, tag_map, cols, conv, report)
    report.rows_used = len(times)
    if times:
        report.t0_epoch_s = times[0]
    if len(times) < 2:
        report.errors.append(_too_few_rows(report))
        return empty_result(report)
    return _resample_all(times, row_lines, cells, tag_map, dt, meth, report)


def _resample_all(times: list[float], row_lines: list[int], cells: dict[str, list[float]],
                  tag_map: DcsTagMap, dt: float, meth: str, report: DcsLogReport) -> DcsLogResult:
    t0 = times[0]
    span = times[-1] - t0
    n = int(math.floor(span / dt + 1e-9)) + 1
    if n > tag_map.max_samples:
        report.errors.append(f"time span {span:.0f} s at dt_s={dt} gives {n} samples, more than "
                             f"limits.max_samples={tag_map.max_samples}; check the timestamps")
        return empty_result(report)
    grid_rel = np.arange(n, dtype=float) * dt
    t_arr = np.asarray(times) - t0
    line_arr = np.asarray(row_lines)
    resampled: dict[str, np.ndarray] = {}
    for tag in cells:
        spec = tag_map.tags[tag]
        v = np.asarray(cells[tag], dtype=float)
        ok = np.isfinite(v)
        ts, vs, ls = t_arr[ok], v[ok], line_arr[ok]
        # a setpoint is a set value, not a sampled process value: a step stays a step
        how = "hold" if spec.signal == SIGNAL_SETPOINT else meth
        out = _resample(ts, vs, grid_rel, how, tag_map.max_gap_s)
        if ts.size == 0:
            bad = report.bad_values.get(tag) or report.bad_quality.get(tag) or []
            first = (f"; first at line {bad[0].line}: {bad[0].text!r}: {bad[0].reason}"
                     if bad else "")
            report.errors.append(f"tag {tag!r} ({spec.signal}) has no valid value in the "
                                 f"file{first}")
        else:
            _record_gaps(report, tag, spec.signal, ts, ls, grid_rel, out, tag_map.max_gap_s)
        resampled[spec.signal] = out
    signals = _complete_signals(resampled, tag_map, n, dt, report)
    valve = signals.get("valve_pos_kg_s", np.full(n, math.nan))
    setpoint = signals.get(SIGNAL_SETPOINT, np.full(n, math.nan))
    x2 = signals.get(SIGNAL_X2, np.full(n, math.nan))
    sig_valid = {s: np.isfinite(signals[s]) for s in REQUIRED_SIGNALS}
    sig_valid["valve_pos_kg_s"] = np.isfinite(valve)
    sig_valid[SIGNAL_SETPOINT] = np.isfinite(setpoint)
    sig_valid[SIGNAL_X2] = np.isfinite(x2)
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
            valve_pos_valid=bool(math.isfinite(vp)), source=SOURCE_DCS_LOG,
            setpoint_c=float(setpoint[k]), x2_c=float(x2[k])))
    aux = {sig[4:]: vals.tolist() for sig, vals in resampled.items() if sig.startswith("aux:")}
    return DcsLogResult(measurements=measurements, valid=[bool(x) for x in valid],
                        signal_valid={s: [bool(x) for x in m] for s, m in sig_valid.items()},
                        aux=aux, report=report)


def _complete_signals(resampled: dict[str, np.ndarray], tag_map: DcsTagMap, n: int, dt: float,
                      report: DcsLogReport) -> dict[str, np.ndarray]:
    """Every signal on the grid: tags, constants, d6 from d4, NaN for the missing; u_cmd shifted."""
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
            report.warnings.append(f"{sig} not a tag: constant {tag_map.constants[sig]:g} from "
                                   "the tag map")
    if not any(s.signal == SIGNAL_SETPOINT for s in tag_map.tags.values()):
        report.warnings.append(f"no setpoint column (signal {SIGNAL_SETPOINT} in the tag map): "
                               "the controller follows --setpoint-c or the scenario")
    if not any(s.signal == SIGNAL_X2 for s in tag_map.tags.values()):
        report.warnings.append(f"no x2 transmitter (no column with signal {SIGNAL_X2} in the tag "
                               "map): x2_c is NaN, the observer estimates x2")
    for sig in REQUIRED_SIGNALS:
        if sig not in signals:
            if not any(s.signal == sig for s in tag_map.tags.values()):
                report.errors.append(f"signal {sig} has no tag and no constant in the tag map")
            signals[sig] = np.full(n, math.nan)
    if tag_map.u_cmd_shift_samples == 1 and n > 1:
        u = signals["u_cmd_kg_s"]
        signals["u_cmd_kg_s"] = np.concatenate([u[:1], u[:-1]])
    return signals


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
    """``python -m hrsg_historian.dcs_csv FILE [--tags FILE] [--dt-s S] [--method linear|hold]``:
    print the report; exit 0 without errors, 1 with, 2 on a bad tag map."""
    parser = argparse.ArgumentParser(prog="python -m hrsg_historian.dcs_csv",
                                     description="read a DCS historian CSV export and report")
    parser.add_argument("csv")
    parser.add_argument("--tags", default=None, help="tag map (default config/dcs_tags.yaml)")
    parser.add_argument("--dt-s", type=float, default=None)
    parser.add_argument("--method", choices=RESAMPLE_METHODS, default=None)
    args = parser.parse_args(argv)
    try:
        tmap = load_tag_map(args.tags)
    except ConfigError as exc:
        print(f"dcs_csv: config error: {exc}", file=sys.stderr)
        return 2
    result = read_dcs_csv(args.csv, tmap, dt_s=args.dt_s, method=args.method)
    print(result.report.text())
    return 0 if result.report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
