"""Long runs in bounded memory: streamed trace.csv, online metrics, decimated plot copy."""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hrsg_core import metrics as M
from hrsg_core.trace import (
    COLUMNS,
    DecimatedTrace,
    Trace,
    TraceBuilder,
    TraceStream,
    trace_from_columns,
    write_trace_csv,
)
from hrsg_harness import closed_loop as cl
from hrsg_plant_sim.scenario import load_scenario

#: Metrics that are sums (integrals, RMS): equal up to the order of summation when chunked.
SUMMED = {"iae_c_s", "ise_c2_s", "spray_kg", "valve_travel_kg_s", "phi_rmse", "x2_rmse_c"}


def _chunks(trace: Trace, size: int) -> list[Trace]:
    return [Trace({c: trace[c][s:s + size] for c in trace.columns}, trace.columns)
            for s in range(0, len(trace), size)]


def _assert_same_metrics(online: dict, reference: dict) -> None:
    assert online.keys() == reference.keys()
    for key, ref in reference.items():
        got = online[key]
        if key in SUMMED and ref is not None:
            assert got == pytest.approx(ref, rel=1e-12, abs=1e-12), key
        else:
            assert got == ref, key


@pytest.fixture(scope="module")
def short_run():
    sc = load_scenario("short_test")
    return sc, cl.ClosedLoop(sc, "smc").run()


@pytest.mark.parametrize("size", [1, 7, 64, 399, 400])
def test_online_metrics_equal_the_in_memory_metrics(short_run, size: int) -> None:
    sc, res = short_run
    acc = M.MetricsAccumulator(sc)
    for chunk in _chunks(res.trace, size):
        acc.update(chunk)
    _assert_same_metrics(acc.result(wall_s=2.0), M.compute_metrics(res.trace, sc, wall_s=2.0))


def _synthetic_trace(n: int, seed: int) -> Trace:
    rng = np.random.default_rng(seed)
    u = rng.uniform(0.0, 2.0, n)
    for start in rng.integers(0, n - 5, 12):        # closed-valve runs, some at the ends
        u[start:start + rng.integers(1, 30)] = 0.0
    u[:3] = 0.0
    u[-4:] = 0.0
    phi = np.where(np.arange(n) >= n // 3, 0.4, 0.0)
    phi_hat = phi + rng.normal(0.0, 0.03, n)
    phi_hat[rng.integers(0, n, 3)] = math.nan
    return trace_from_columns({
        "t_s": np.arange(n, dtype=float), "x1_c": 500 + rng.normal(0, 1.0, n),
        "x1_ref_c": np.full(n, 500.0), "x2_c": np.full(n, 400.0),
        "x2_hat_c": 400 + rng.normal(0, 0.3, n), "phi": phi, "phi_hat": phi_hat,
        "u_cmd_kg_s": u, "u_eff_kg_s": u * 0.9})


@pytest.mark.parametrize("size", [1, 5, 33, 1000])
def test_online_metrics_across_closed_runs_jumps_and_nans(size: int) -> None:
    n = 600
    tr = _synthetic_trace(n, seed=size)
    sc = SimpleNamespace(dt_s=1.0, warmup_s=20.0, converge_window_s=30.0,
                         jumps=[(float(n // 3), 0.0, 0.4)])
    acc = M.MetricsAccumulator(sc)
    for chunk in _chunks(tr, size):
        acc.update(chunk)
    ref = M.compute_metrics(tr, sc)
    assert ref["phi_drift_closed"] is not None
    _assert_same_metrics(acc.result(), ref)


@pytest.mark.parametrize("block", [1, 3, 64, 4096])
def test_trace_stream_blocks_make_the_same_trace(short_run, block: int) -> None:
    sc, res = short_run
    n = len(res.trace)
    parts: list[Trace] = []
    stream = TraceStream(n, [parts.append], block=block)
    full = TraceBuilder(n)
    sig: list[tuple] = []
    loop = cl.ClosedLoop(sc, "smc")
    loop.run(on_sample=lambda *s: sig.append(s))
    for s in sig:
        stream.add(*s)
        full.add(*s)
    stream.finish(loop.plant.u_eff_kg_s)
    full.record_final_u_eff(loop.plant.u_eff_kg_s)
    ref = full.build()
    assert [len(p) for p in parts] == [min(block, n - s) for s in range(0, n, block)]
    for c in COLUMNS:
        got = np.concatenate([p[c] for p in parts])
        if got.dtype.kind == "f":
            assert np.array_equal(got, ref[c], equal_nan=True), c
        else:
            assert list(got) == list(ref[c]), c
    with pytest.raises(IndexError):
        TraceStream(3, []).add(*sig[1])


def test_decimated_copy_is_bounded() -> None:
    n = 100_003
    keep = DecimatedTrace(n, max_rows=20_000)
    idx = np.arange(n)
    for s in range(0, n, 4096):
        keep(trace_from_columns({"t_s": idx[s:s + 4096] * 1.0, "sample_index": idx[s:s + 4096]}))
    tr = keep.build()
    assert keep.step == 6 and len(tr) <= 20_000
    assert list(tr["sample_index"][:3]) == [0, 6, 12]


def test_streamed_run_writes_the_same_trace_csv(short_run, tmp_path: Path, monkeypatch) -> None:
    sc, res = short_run
    monkeypatch.setattr(cl, "PROGRESS_BLOCK", 64)
    done: list[int] = []
    streamed = cl.ClosedLoop(sc, "smc").run(trace_csv=tmp_path / "s.csv", progress=done.append,
                                            plot_rows=100)
    write_trace_csv(res.trace, tmp_path / "m.csv")
    assert (tmp_path / "s.csv").read_bytes() == (tmp_path / "m.csv").read_bytes()
    assert done == list(range(64, len(res.trace) + 1, 64))
    assert streamed.trace_step == 4 and len(streamed.trace) == 100
    ref = dict(res.metrics)
    got = dict(streamed.metrics)
    for key in ("wall_s", "rtf"):
        ref.pop(key)
        got.pop(key)
    _assert_same_metrics(got, ref)


def test_hrsg_sim_streams_long_runs_and_reports_progress(tmp_path: Path, monkeypatch,
                                                         capsys) -> None:
    from hrsg_bringup.commands import sim

    common = ["--scenario", "short_test", "--controller", "smc", "--no-compare", "--no-plots"]
    assert sim.run(common + ["--out", str(tmp_path / "mem")]) == 0
    monkeypatch.setattr(sim, "STREAM_MIN_SAMPLES", 100)
    monkeypatch.setattr(sim, "PROGRESS_AFTER_S", 0.0)
    monkeypatch.setattr(sim, "PROGRESS_EVERY_S", 0.0)
    monkeypatch.setattr(cl, "PROGRESS_BLOCK", 100)
    capsys.readouterr()
    assert sim.run(common + ["--out", str(tmp_path / "stream")]) == 0
    err = capsys.readouterr().err
    assert "hrsg sim: smc: 100/400 samples (25 %" in err and "min left" in err
    assert ((tmp_path / "mem" / "trace.csv").read_bytes()
            == (tmp_path / "stream" / "trace.csv").read_bytes())
    a = json.loads((tmp_path / "mem" / "metrics.json").read_text())
    b = json.loads((tmp_path / "stream" / "metrics.json").read_text())
    for key in ("wall_s", "rtf"):
        a.pop(key)
        b.pop(key)
    _assert_same_metrics(b, a)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mem", "stream"]   # no staging left
