"""A historian record prepared for identification: DCS CSV exports -> one checked time series.

:func:`load_record` reads each export through the DCS CSV reader (:mod:`hrsg_historian.dcs_csv`:
same units, quality markers, gaps and resampling as ``hrsg replay-csv``), joins the files in
time order (a file boundary is a break: every stretch is simulated from its own start), cuts
the optional window and checks that the values make physical sense (:func:`check_physics`).
The attemperator outlet temperature is optional: a tag mapped to signal ``x2_c`` (degC).

Every refusal raises :class:`IdentifyError` with a one-line message naming the file or tag and
the stretch (seconds from the record start and local time of the tag map's UTC offset).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from hrsg_core.names import SIGNAL_X2
from hrsg_historian.dcs_csv import read_dcs_csv
from hrsg_historian.dcs_report import DcsLogReport
from hrsg_historian.dcs_tags import DcsTagMap

#: Flow signals that cannot be negative.
FLOW_SIGNALS: tuple[str, ...] = ("d1", "d2", "d7", "u_cmd_kg_s", "valve_pos_kg_s")
#: A flow below -(this share of its largest magnitude) is negative (transmitter noise is not).
NEGATIVE_FLOW_SHARE = 0.05
#: Share of a required tag's rows that may be out of its range before the record is refused.
MAX_OUT_OF_RANGE_SHARE = 0.01
#: Steam must be at least this much hotter than the spray water, degC.
MIN_STEAM_OVER_SPRAY_C = 10.0
_REQUIRED = ("x1_c", "d1", "d2", "d3", "d4", "d5", "d6", "d7", "u_cmd_kg_s")


class IdentifyError(Exception):
    """A record (or option) identification refuses; ``str()`` is the one-line reason."""


@dataclass
class Record:
    """Resampled signals on one grid, ``t_s`` seconds from the first sample, units of eq. 2.

    ``valid``: every required signal finite; ``brk[k]``: sample k starts a new stretch (first
    sample, a new file). ``x2_c`` is None without an ``x2_c`` tag. ``tags`` maps a signal
    to its column name (for messages).
    """

    files: list[str]
    dt_s: float
    t0_epoch_s: float
    utc_offset_h: float
    t_s: np.ndarray
    x1_c: np.ndarray
    d: dict[str, np.ndarray]
    u_cmd_kg_s: np.ndarray
    valve_pos_kg_s: np.ndarray
    x2_c: np.ndarray | None
    valid: np.ndarray
    brk: np.ndarray
    tags: dict[str, str]
    reader_reports: list[str] = field(default_factory=list)
    window: str = "whole record"

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    def tag(self, signal: str) -> str:
        """``"FI-201 (d2)"``; a signal without a tag (a constant) is named alone."""
        column = self.tags.get(signal)
        return f"{column} ({signal})" if column else signal

    def local_time(self, t_s: float) -> str:
        tz = timezone(timedelta(hours=self.utc_offset_h))
        return datetime.fromtimestamp(self.t0_epoch_s + t_s, tz).strftime("%Y-%m-%d %H:%M:%S")

    def stretch(self, i0: int, i1: int) -> str:
        """Samples i0..i1 (inclusive) as ``t = a..b s (local a..b)``."""
        a, b = float(self.t_s[i0]), float(self.t_s[i1])
        return f"t = {a:.0f}..{b:.0f} s ({self.local_time(a)}..{self.local_time(b)})"


def parse_window(text: str, t0_epoch_s: float, utc_offset_h: float) -> tuple[float, float]:
    """``START..END`` -> seconds from the record start; each side ISO time or seconds, or empty.

    Naive ISO times are in the tag map's UTC offset. Raises :class:`IdentifyError`.
    """
    if ".." not in text:
        raise IdentifyError(f"--window {text!r}: expected START..END (ISO time or seconds from "
                            "the record start; either side may be empty)")
    parts = text.split("..", 1)
    tz = timezone(timedelta(hours=utc_offset_h))
    out: list[float] = []
    for part, default in zip(parts, (-math.inf, math.inf)):
        s = part.strip()
        if not s:
            out.append(default)
            continue
        try:
            value = float(s)
        except ValueError:
            value = None
        if value is not None:
            if not math.isfinite(value):
                raise IdentifyError(f"--window {text!r}: {s!r} is not allowed; START and END "
                                    "are finite seconds from the record start or ISO times "
                                    "(either side may be empty)")
            out.append(value)
            continue
        try:
            dt = datetime.fromisoformat(s)
        except ValueError:
            raise IdentifyError(f"--window {text!r}: {s!r} is neither seconds nor an ISO "
                                "time") from None
        if dt.tzinfo is None:
            dt = dt.replace(tzinfo=tz)
        out.append(dt.timestamp() - t0_epoch_s)
    if not out[0] < out[1]:
        raise IdentifyError(f"--window {text!r}: START must be before END (finite seconds "
                            "from the record start or ISO times; either side may be empty)")
    return out[0], out[1]


def _read_one(path: Path, tag_map: DcsTagMap
              ) -> tuple[float, dict[str, np.ndarray], str, DcsLogReport]:
    res = read_dcs_csv(path, tag_map)
    rep = res.report
    if not rep.ok or rep.t0_epoch_s is None:
        missing = f" (missing tags: {', '.join(rep.missing_tags)})" if rep.missing_tags else ""
        first = rep.errors[0] if rep.errors else "no data"
        raise IdentifyError(f"{path}: {first}{missing}; nothing identified, no plant.yaml written")
    m = res.measurements
    sig: dict[str, np.ndarray] = {
        "x1_c": np.array([s.x1_c for s in m]),
        "u_cmd_kg_s": np.array([s.u_cmd_kg_s for s in m]),
        "valve_pos_kg_s": np.array([s.valve_pos_kg_s for s in m]),
        "valid": np.asarray(res.valid, dtype=bool),
    }
    for i in range(1, 8):
        sig[f"d{i}"] = np.array([getattr(s.d, f"d{i}") for s in m])
    if any(s.signal == SIGNAL_X2 for s in tag_map.tags.values()):
        sig[SIGNAL_X2] = np.array([s.x2_c for s in m])
    return float(rep.t0_epoch_s), sig, rep.text(max_lines=5), rep


def _check_out_of_range(path: Path, rep: DcsLogReport, tag_map: DcsTagMap) -> None:
    """Refuse a required tag whose values fall outside its range on more than 1 % of rows."""
    rows = max(1, rep.data_rows)
    for tag, issues in rep.bad_values.items():
        spec = tag_map.tags.get(tag)
        if spec is None or spec.signal not in _REQUIRED:
            continue
        out = [i for i in issues if i.reason.startswith("outside range")]
        if len(out) > MAX_OUT_OF_RANGE_SHARE * rows:
            raise IdentifyError(
                f"{path}: tag {tag} ({spec.signal}): {len(out)} of {rows} rows outside its range "
                f"{list(spec.range or ())} (lines {out[0].line}..{out[-1].line}, first value "
                f"{out[0].text!r}); check the unit, scale and sign of the tag")


def load_record(paths: Sequence[str | Path], tag_map: DcsTagMap,
                window: str | None = None) -> Record:
    """Read, join, window and check the exports. Raises :class:`IdentifyError`."""
    if not paths:
        raise IdentifyError("no CSV file given")
    parts = []
    for p in paths:
        path = Path(p)
        t0, sig, text, rep = _read_one(path, tag_map)
        _check_out_of_range(path, rep, tag_map)
        parts.append((t0, path, sig, text))
    parts.sort(key=lambda x: x[0])
    dt = tag_map.dt_s
    for (ta, pa, sa, _), (tb, pb, _, _) in zip(parts, parts[1:]):
        end_a = ta + (sa["x1_c"].size - 1) * dt
        if tb <= end_a:
            raise IdentifyError(f"{pb} starts before {pa} ends (overlapping exports); give "
                                "each stretch once")
    has_x2 = all(SIGNAL_X2 in s for _, _, s, _ in parts)
    t0_all = parts[0][0]
    keys = [*_REQUIRED, "valve_pos_kg_s", "valid"] + ([SIGNAL_X2] if has_x2 else [])
    cat: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    t_list, brk_list = [], []
    for t0, _, sig, _ in parts:
        n = sig["x1_c"].size
        t_list.append(t0 - t0_all + np.arange(n) * dt)
        b = np.zeros(n, dtype=bool)
        b[0] = True
        brk_list.append(b)
        for k in keys:
            cat[k].append(sig[k])
    arr = {k: np.concatenate(v) for k, v in cat.items()}
    t_s = np.concatenate(t_list)
    brk = np.concatenate(brk_list)
    tags = {spec.signal: col for col, spec in tag_map.tags.items()}
    label = "whole record"
    if window:
        lo, hi = parse_window(window, t0_all, tag_map.utc_offset_h)
        keep = (t_s >= lo) & (t_s <= hi)
        if not keep.any():
            raise IdentifyError(f"--window {window!r} holds no sample of the record "
                                f"(0..{t_s[-1]:.0f} s)")
        idx = np.flatnonzero(keep)
        brk = brk[idx]
        brk[0] = True
        brk[1:] |= np.diff(idx) > 1
        t_s = t_s[idx]
        arr = {k: v[idx] for k, v in arr.items()}
        label = f"window {window}"
    rec = Record(files=[str(p) for _, p, _, _ in parts], dt_s=dt, t0_epoch_s=t0_all,
                 utc_offset_h=tag_map.utc_offset_h, t_s=t_s, x1_c=arr["x1_c"],
                 d={f"d{i}": arr[f"d{i}"] for i in range(1, 8)}, u_cmd_kg_s=arr["u_cmd_kg_s"],
                 valve_pos_kg_s=arr["valve_pos_kg_s"], x2_c=arr.get(SIGNAL_X2),
                 valid=arr["valid"], brk=brk, tags=tags,
                 reader_reports=[t for _, _, _, t in parts], window=label)
    check_physics(rec)
    return rec


def first_run(mask: np.ndarray) -> tuple[int, int] | None:
    """(first, last) index of the first contiguous run of True in ``mask``, or None."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    i0 = int(idx[0])
    breaks = np.flatnonzero(np.diff(idx) > 1)
    i1 = int(idx[breaks[0]]) if breaks.size else int(idx[-1])
    return i0, i1


def _physics_violation(rec: Record, mask: np.ndarray, what: str) -> None:
    run = first_run(mask)
    if run is not None:
        n_bad = int(mask.sum())
        raise IdentifyError(f"{what} over {rec.stretch(*run)} ({n_bad} samples in all); "
                            "check the tags' units; no plant.yaml written")


def check_physics(rec: Record) -> None:
    """Refuse values no superheater can have: a negative flow, steam not hotter than spray."""
    with np.errstate(invalid="ignore"):
        for sig in FLOW_SIGNALS:
            x = rec.valve_pos_kg_s if sig == "valve_pos_kg_s" else (
                rec.u_cmd_kg_s if sig == "u_cmd_kg_s" else rec.d[sig])
            finite = np.isfinite(x)
            if not finite.any():
                continue
            neg = finite & (x < -NEGATIVE_FLOW_SHARE * float(np.max(np.abs(x[finite]))))
            if neg.any():
                k = int(np.flatnonzero(neg)[0])
                _physics_violation(rec, neg, f"tag {rec.tag(sig)}: negative flow {x[k]:.4g} kg/s")
        d5 = rec.d["d5"]
        temps = [("d4", rec.d["d4"]), ("x1_c", rec.x1_c)]
        if rec.x2_c is not None:
            temps.append((SIGNAL_X2, rec.x2_c))
        for sig, x in temps:
            cold = np.isfinite(x) & np.isfinite(d5) & (x < d5 + MIN_STEAM_OVER_SPRAY_C)
            if cold.any():
                k = int(np.flatnonzero(cold)[0])
                name = rec.tag(sig)
                _physics_violation(rec, cold, f"steam cooler than spray water: tag {name} "
                                   f"{x[k]:.1f} degC vs {rec.tag('d5')} {d5[k]:.1f} degC")
