"""hrsg_diagnosis.checkpoint: a diagnoser saved mid-run and loaded goes on bit for bit; a
checkpoint of another setup, a foreign pickle and a cut file are refused with a clear reason."""
from __future__ import annotations

import math
import pickle
from dataclasses import replace
from pathlib import Path

import pytest
from test_diagnosis_core import open_loop, steps

from hrsg_diagnosis import checkpoint
from hrsg_diagnosis.config import load_diagnosis_config
from hrsg_diagnosis.diagnoser import make_diagnoser


def _same(a, b) -> bool:
    return all((x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(vars(a).values(), vars(b).values()))


def test_resumed_diagnoser_goes_on_bit_for_bit(tmp_path: Path) -> None:
    ms = open_loop(steps([0.3, 0.3, 3.0, 2.0], 300.0), 0.0, 0.6, 1500, noise_c=0.05, seed=5)
    ref = make_diagnoser()
    first = [ref.step(m) for m in ms]
    run = make_diagnoser()
    for m in ms[:900]:
        run.step(m)
    path = tmp_path / "diagnosis.ckpt"
    checkpoint.save(path, run, 899)
    assert [p.name for p in tmp_path.iterdir()] == ["diagnosis.ckpt"]   # no temporary left
    resumed, k = checkpoint.load(path, make_diagnoser())
    assert k == 899
    rest = [resumed.step(m) for m in ms[900:]]
    assert all(_same(a, b) for a, b in zip(first[900:], rest))
    assert rest[-1].fault_class == "passing_valve" and rest[-1].judged


def test_checkpoint_of_another_setup_or_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "d.ckpt"
    checkpoint.save(path, make_diagnoser(), 3)
    cfg = load_diagnosis_config()
    other = make_diagnoser(replace(cfg, trend=replace(cfg.trend, phi_threshold=0.31)))
    with pytest.raises(checkpoint.CheckpointError, match="taken with other hrsg_diagnosis "
                                                         "parameters"):
        checkpoint.load(path, other)
    moved = make_diagnoser(replace(cfg, setpoint_c=530.0))
    with pytest.raises(checkpoint.CheckpointError, match="setpoint_c"):
        checkpoint.load(path, moved)
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(path.read_bytes()[:100])
    with pytest.raises(checkpoint.CheckpointError, match="not a readable diagnosis checkpoint"):
        checkpoint.load(cut, make_diagnoser())
    foreign = tmp_path / "foreign.ckpt"
    foreign.write_bytes(pickle.dumps({"format": checkpoint.FORMAT, "x": Path("/")}))
    with pytest.raises(checkpoint.CheckpointError, match="refuses to load pathlib"):
        checkpoint.load(foreign, make_diagnoser())
    other_kind = tmp_path / "other.ckpt"
    other_kind.write_bytes(pickle.dumps({"format": "something else"}))
    with pytest.raises(checkpoint.CheckpointError, match="not a diagnosis checkpoint"):
        checkpoint.load(other_kind, make_diagnoser())
