"""A diagnosis run as arrays: per-sample verdicts, class episodes, unjudged stretches, summary.

:class:`Timeline` collects :class:`hrsg_core.signals.ValveHealth` records (plus the
command and the measured outlet for the plot) and derives what ``hrsg diagnose`` and the study
report: the episodes (maximal runs of one published class), the stretches where the diagnosis
could not judge (start-up, gaps, bad samples), and a JSON-ready summary.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hrsg_core.health import Level
from hrsg_core.signals import ValveHealth

_NUMERIC = tuple(f.name for f in fields(ValveHealth)
                 if f.name not in ("fault_class", "message", "judged"))


@dataclass(frozen=True)
class Episode:
    """A maximal run of one published class: class, worst level, first and last sample time (s),
    and the message of its last sample."""

    fault_class: str
    level: int
    t_start_s: float
    t_end_s: float
    message: str


class Timeline:
    """Collected verdicts (module docstring)."""

    def __init__(self) -> None:
        self.records: list[ValveHealth] = []
        self.x1_c: list[float] = []
        self.x1_ref_c: list[float] = []
        self.u_kg_s: list[float] = []

    def add(self, h: ValveHealth, x1_c: float, x1_ref_c: float, u_kg_s: float) -> None:
        """One sample's verdict with its measured outlet, setpoint and command."""
        self.records.append(h)
        self.x1_c.append(x1_c)
        self.x1_ref_c.append(x1_ref_c)
        self.u_kg_s.append(u_kg_s)

    def __len__(self) -> int:
        return len(self.records)

    def column(self, name: str) -> np.ndarray:
        """A numeric field of every record (float64 array)."""
        return np.array([getattr(r, name) for r in self.records], dtype=float)

    def classes(self) -> list[str]:
        return [r.fault_class for r in self.records]

    def judged(self) -> np.ndarray:
        return np.array([r.judged for r in self.records], dtype=bool)

    def episodes(self) -> list[Episode]:
        """Runs of one class among the judged samples (an unjudged sample does not end one)."""
        out: list[Episode] = []
        cur: list[Any] | None = None
        for r in self.records:
            if not r.judged:
                continue
            if cur is None or cur[0] != r.fault_class:
                if cur is not None:
                    out.append(Episode(*cur))
                cur = [r.fault_class, r.level, r.t_s, r.t_s, r.message]
            else:
                cur[1] = max(cur[1], r.level)
                cur[3] = r.t_s
                cur[4] = r.message
        if cur is not None:
            out.append(Episode(*cur))
        return out

    def unjudged_spans(self, dt_s: float) -> list[tuple[float, float, str]]:
        """(first, last, kind) of each stretch the diagnosis could not judge: ``gap`` = a jump
        in time longer than 1.5 ``dt_s`` between consecutive samples (times of the samples
        around it), ``unjudged`` = a run of unjudged samples (start-up, restart after a gap or
        a bad sample)."""
        spans: list[tuple[float, float, str]] = []
        start: float | None = None
        prev_t: float | None = None
        for r in self.records:
            if prev_t is not None and r.t_s - prev_t > 1.5 * dt_s:
                spans.append((prev_t, r.t_s, "gap"))
            if not r.judged and start is None:
                start = r.t_s
            elif r.judged and start is not None:
                spans.append((start, prev_t if prev_t is not None else start, "unjudged"))
                start = None
            prev_t = r.t_s
        if start is not None and prev_t is not None:
            spans.append((start, prev_t, "unjudged"))
        return sorted(spans)

    def first_time(self, fault_class: str, after_s: float = -math.inf) -> float:
        """First sample time at or after ``after_s`` with that published class (NaN if none)."""
        for r in self.records:
            if r.t_s >= after_s and r.judged and r.fault_class == fault_class:
                return r.t_s
        return math.nan

    def alarms(self, after_s: float = -math.inf) -> tuple[int, int]:
        """(samples, episodes) at level WARN or ERROR at or after ``after_s``."""
        n = 0
        ep = 0
        prev = False
        for r in self.records:
            bad = r.t_s >= after_s and r.judged and r.level >= Level.WARN
            n += bad
            ep += bad and not prev
            prev = bad
        return n, ep

    def summary(self, dt_s: float) -> dict[str, Any]:
        """JSON-ready summary: last verdict, episodes, unjudged stretches, counts per class."""
        if not self.records:
            return {"samples": 0}
        last = self.records[-1]
        counts: dict[str, int] = {}
        for r in self.records:
            if r.judged:
                counts[r.fault_class] = counts.get(r.fault_class, 0) + 1
        return {
            "samples": len(self.records),
            "t_first_s": self.records[0].t_s, "t_last_s": last.t_s,
            "last": {k: json_value(getattr(last, k)) for k in
                     ("fault_class", "class_confidence", "level", "judged", "message",
                      *_NUMERIC)},
            "episodes": [{"class": e.fault_class, "level": Level(e.level).name,
                          "t_start_s": e.t_start_s, "t_end_s": e.t_end_s, "message": e.message}
                         for e in self.episodes()],
            "unjudged": [{"t_start_s": a, "t_end_s": b, "kind": kind}
                         for a, b, kind in self.unjudged_spans(dt_s)],
            "judged_samples_per_class": counts,
            "stiction": self.stiction_summary(),
        }

    def stiction_summary(self) -> dict[str, Any]:
        """Over the samples where stiction was seen (confidence > 0): how many, from when, and
        the median S, its standard deviation and J, % of range (None where never seen)."""
        seen = [r for r in self.records if r.stiction_confidence > 0.0]
        if not seen:
            return {"samples_seen": 0, "t_first_s": None, "s_pct": None, "s_std_pct": None,
                    "j_pct": None, "confidence": None}

        def med(name: str) -> float:
            return float(np.median([getattr(r, name) for r in seen]))

        return {"samples_seen": len(seen), "t_first_s": seen[0].t_s, "s_pct": med("stiction_s_pct"),
                "s_std_pct": med("stiction_s_std_pct"), "j_pct": med("stiction_j_pct"),
                "confidence": med("stiction_confidence")}


def json_value(v: Any) -> Any:
    """NaN and inf as None / strings so the JSON stays standard."""
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v
