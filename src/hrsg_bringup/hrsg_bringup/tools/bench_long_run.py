"""``hrsg bench --long-run``: peak memory of ``hrsg sim`` over run durations (opt-in section).

``long_run_memory`` runs ``hrsg sim --scenario S --controller C --set duration_s=D --no-compare
--no-plots --out TMP`` as a child process for each duration of :data:`DURATIONS_S` (1 h and
24 h) and reports its peak resident set size (``ru_maxrss`` of that child, from ``wait4``),
wall time and trace.csv size, plus the ratio of the largest to the smallest peak (memory is
independent of duration when it is close to 1).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: Simulated durations of the runs compared, s.
DURATIONS_S: tuple[int, ...] = (3600, 86400)


def peak_rss_run(argv: list[str]) -> tuple[int, float, int]:
    """Run ``argv``; returns (exit status, wall s, the child's peak RSS in MB)."""
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, time.monotonic() - t0, int(usage.ru_maxrss // 1024)


def section_long_run_memory(opt: Any) -> dict[str, Any]:
    """Peak RSS, wall time and trace size of ``hrsg sim`` for each of :data:`DURATIONS_S`."""
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="hrsg-bench-long-") as tmp:
        for duration in DURATIONS_S:
            out = Path(tmp) / f"d{duration}"
            argv = [sys.executable, "-m", "hrsg_bringup.cli", "sim", "--scenario", opt.scenario,
                    "--controller", opt.controller, "--formulation", opt.formulation,
                    "--set", f"duration_s={duration}", "--no-compare", "--no-plots",
                    "--out", str(out)]
            status, wall, peak = peak_rss_run(argv)
            trace = out / "trace.csv"
            runs.append({"duration_s": duration, "exit_status": status, "wall_s": wall,
                         "peak_rss_mb": peak,
                         "trace_csv_mb": trace.stat().st_size / 1e6 if trace.exists() else None})
    peaks = [r["peak_rss_mb"] for r in runs if r["exit_status"] == 0]
    return {"scenario": opt.scenario, "controller": opt.controller, "runs": runs,
            "peak_ratio_max_over_min": max(peaks) / min(peaks) if len(peaks) > 1 else None}


SECTIONS = {"long_run_memory": section_long_run_memory}
