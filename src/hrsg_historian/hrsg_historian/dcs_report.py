"""The DCS reader's result and its report: what was wrong with an export, counted, by line."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from hrsg_core.signals import Measurement
from hrsg_historian.dcs_tags import SIGNALS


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
            more = len(issues) - max_lines
            return shown + (f", ... (+{more})" if more > 0 else "")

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


def empty_result(report: DcsLogReport) -> DcsLogResult:
    """A result without samples (the report says why)."""
    return DcsLogResult(measurements=[], valid=[], signal_valid={s: [] for s in SIGNALS}, aux={},
                        report=report)
