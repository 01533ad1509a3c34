"""A SYNTHETIC historian export (NOT plant data) written from a simulator run, with its tag map.

For ``hrsg bench`` (backfill section) and the back-fill tests: a closed-loop PI run of the
``short_test`` scenario with ``phi`` ramping from 0 (at a quarter of the run) to ``phi_end``,
written as one CSV row per sample in SI units (the tag map :data:`TAGS_YAML`).
"""
from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from hrsg_harness.closed_loop import ClosedLoop
from hrsg_plant_sim.scenario import load_scenario

TAGS_YAML = """\
# Tag map of the SYNTHETIC exports these tests write (SI units, one column per signal).
timestamp: {column: Timestamp, format: auto, utc_offset_h: 0.0}
resample: {dt_s: 1.0, method: linear, max_gap_s: 10.0, d6_window_s: 10.0, u_cmd_shift_samples: 1}
limits: {max_samples: 2000000}
tags:
  X1: {signal: x1_c, unit: degC, range: [300.0, 650.0]}
  D1: {signal: d1, unit: kg/s, range: [0.0, 100.0]}
  D2: {signal: d2, unit: kg/s, range: [0.0, 200.0]}
  D4: {signal: d4, unit: degC, range: [200.0, 650.0]}
  D5: {signal: d5, unit: degC, range: [20.0, 350.0]}
  D7: {signal: d7, unit: kg/s, range: [0.0, 200.0]}
  UCMD: {signal: u_cmd_kg_s, unit: kg/s, range: [0.0, 8.0]}
  ZPOS: {signal: valve_pos_kg_s, unit: kg/s, range: [0.0, 8.0]}
constants: {d3: 0.0}
"""


def write_export(directory: Path, name: str, *, duration_s: float, start: str = "2024-03-01",
                 phi_end: float = 0.4) -> Path:
    """Write ``directory/name.csv`` and ``directory/tags.yaml``; returns the CSV path."""
    sc = load_scenario("short_test", [f"duration_s={duration_s}", "warmup_s=0",
                                       f"fault.phi=[[0, 0.0], [{duration_s / 4}, 0.0], "
                                       f"[{duration_s}, {phi_end}]]"])
    rows: list[tuple[float, ...]] = []

    def keep(meas: Any, truth: Any, est: Any, fault: Any, cmd: Any) -> None:
        rows.append((meas.t_s, meas.x1_c, meas.d.d1, meas.d.d2, meas.d.d4, meas.d.d5, meas.d.d7,
                     cmd.u_kg_s, meas.valve_pos_kg_s))

    ClosedLoop(sc, "pi").run(on_sample=keep)
    t0 = dt.datetime.fromisoformat(start)
    lines = ["# SYNTHETIC historian export (NOT plant data), written by hrsg_sweep.synthetic",
             "Timestamp,X1,D1,D2,D4,D5,D7,UCMD,ZPOS"]
    for r in rows:
        ts = (t0 + dt.timedelta(seconds=r[0])).strftime("%Y-%m-%d %H:%M:%S")
        lines.append(ts + "," + ",".join(f"{v:.6f}" for v in r[1:]))
    path = directory / f"{name}.csv"
    path.write_text("\n".join(lines) + "\n")
    (directory / "tags.yaml").write_text(TAGS_YAML)
    return path
