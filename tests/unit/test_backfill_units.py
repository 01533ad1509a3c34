"""hrsg backfill (hrsg_sweep.backfill): units, chunk plan, stitched replay vs one whole replay,
on a real Dask LocalCluster (127.0.0.1). Exports are SYNTHETIC (hrsg_sweep.synthetic)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hrsg_sweep.synthetic import write_export


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    """A 40-min SYNTHETIC export (phi ramps 0 -> 0.4 from minute 10) and its tag map."""
    return write_export(tmp_path_factory.mktemp("bf"), "unitA", duration_s=2400.0)


def test_units_are_named_and_missing_files_refused(export: Path, tmp_path: Path) -> None:
    from hrsg_core.config import ConfigError
    from hrsg_sweep.backfill import parse_inputs

    assert parse_inputs([str(export), f"u2={export}"]) == {"unitA": [export], "u2": [export]}
    with pytest.raises(ConfigError, match="not found"):
        parse_inputs([str(tmp_path / "nope.csv")])
    with pytest.raises(ConfigError, match="unit name"):
        parse_inputs([f"a b={export}"])


def test_chunk_plan_keeps_every_sample_once_with_warm_up(export: Path) -> None:
    from hrsg_sweep.backfill import load_units, plan_chunks

    src = load_units({"u": [export]}, export.parent / "tags.yaml")["u"]
    chunks = plan_chunks("u", src, 800.0, 300.0)
    kept = [i for c in chunks for i in range(c.start, c.end)]
    assert kept == list(range(src.n_samples)) and len(chunks) == 3
    t = [s.meas.t_s for s in src.all_samples()]
    for c in chunks[1:]:
        assert t[c.start] - t[c.warm] == pytest.approx(300.0, abs=1.0)
    assert chunks[0].warm == 0


def _split(export: Path, at: int) -> tuple[Path, Path]:
    lines = export.read_text().splitlines()
    head, body = lines[:2], lines[2:]
    a, b = export.parent / "part1.csv", export.parent / "part2.csv"
    a.write_text("\n".join(head + body[:at]) + "\n")
    b.write_text("\n".join(head + body[at:]) + "\n")
    return a, b


def test_two_exports_of_one_unit_join_and_overlaps_are_refused(export: Path) -> None:
    from hrsg_core.config import ConfigError
    from hrsg_sweep.backfill import load_units

    tags = export.parent / "tags.yaml"
    whole = load_units({"u": [export]}, tags)["u"]
    a, b = _split(export, 1200)
    joined = load_units({"u": [b, a]}, tags)["u"]            # order of the files does not matter
    assert abs(joined.n_samples - whole.n_samples) <= 2
    tw = [s.meas.t_s for s in whole.all_samples()]
    tj = [s.meas.t_s for s in joined.all_samples()]
    assert tj[0] == tw[0] and tj[-1] == tw[-1]
    with pytest.raises(ConfigError, match="overlaps"):
        load_units({"u": [export, a]}, tags)


def test_stitched_backfill_matches_one_whole_replay(export: Path, tmp_path: Path) -> None:
    """Chunk 0 is the whole replay bit for bit; after a 400-s warm-up every later chunk follows
    it to within 0.03 in phi_hat (without the warm-up the last chunk is off by > 0.05)."""
    from hrsg_bringup.commands.backfill import run
    from hrsg_replay.inprocess import replay_inprocess
    from hrsg_sweep.backfill import (
        chunk_task,
        load_units,
        plan_chunks,
        replay_config,
        run_chunk,
    )

    tags = export.parent / "tags.yaml"
    out = tmp_path / "bf"
    assert run([f"unitA={export}", "--tags", str(tags), "--out", str(out), "--chunk-h",
                str(800 / 3600), "--overlap-min", str(400 / 60), "--workers", "2",
                "--no-plots"]) == 0
    doc = json.loads((out / "backfill.json").read_text())
    entry = doc["units"]["unitA"]
    assert entry["chunks"] == 3 and len(entry["seams"]) == 2 and entry["synthetic"] is True
    trace = np.genfromtxt(out / "unitA" / "trace.csv", delimiter=",", names=True)
    metrics = json.loads((out / "unitA" / "metrics.json").read_text())
    assert metrics["backfill"]["chunks"] == 3 and "SYNTHETIC" in metrics["data"].upper()
    diag = json.loads((out / "unitA" / "diagnosis" / "diagnosis.json").read_text())
    assert entry["diagnosis"]["class"] in {"healthy", "loss_of_effectiveness", "passing_valve",
                                           "stuck", "sensor_fault_x1", "unknown"}
    assert diag and not (out / "unitA" / "diagnosis" / "diagnosis.png").exists()

    src = load_units({"unitA": [export]}, tags)["unitA"]
    cfg = replay_config()
    whole = np.array([f.phi_hat for f in replay_inprocess(src, cfg).faults])
    assert len(trace) == src.n_samples
    chunks = plan_chunks("unitA", src, 800.0, 400.0)
    diff = np.abs(trace["phi_hat"] - whole)
    c0 = chunks[0]
    assert np.array_equal(trace["phi_hat"][c0.start:c0.end], whole[c0.start:c0.end])
    assert float(diff.max()) < 0.03
    cold = plan_chunks("unitA", src, 800.0, 0.0)[-1]
    part = run_chunk(chunk_task(cold, src, cfg))
    cold_diff = np.abs(np.array([f.phi_hat for f in part["faults"]]) - whole[cold.start:])
    assert float(cold_diff.max()) > 0.05
    assert math.isfinite(doc["recording_h_per_wall_h"])


def test_backfill_command_refuses_bad_input(export: Path, tmp_path: Path, capsys) -> None:
    from hrsg_bringup.commands.backfill import run

    tags = export.parent / "tags.yaml"
    assert run([str(tmp_path / "none.csv"), "--tags", str(tags), "--out", str(tmp_path / "o")]) == 2
    assert run([str(export), "--tags", str(tags), "--out", str(tmp_path / "o"),
                "--chunk-h", "0.001"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not found" in err[0] and "--chunk-h" in err[1]
    assert not (tmp_path / "o").exists()
