"""hrsg sweep on a real Dask LocalCluster (127.0.0.1, 2 worker processes): results, reproduce
command, resume, a run that raises, a worker killed mid-campaign. SYNTHETIC data (simulator).

One cluster serves the module (the campaigns reach it through ``scheduler=ADDRESS``, the path
of ``hrsg sweep --scheduler``); the embedded-cluster path is covered by the resume test."""
from __future__ import annotations

import json
import os
import shlex
import signal
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from hrsg_sweep.campaign import run_campaign
from hrsg_sweep.spec import expand_runs, parse_sweep_spec
from hrsg_sweep.store import ResultStore
from hrsg_sweep.work import run_one

SPEC = {
    "name": "tiny", "scenario": "short_test", "runs": 3, "master_seed": 11, "batch_size": 1,
    "variants": [{"controller": "pi"}, {"controller": "pid"}],
    "variables": {"size": {"grid": [0.2, 0.4]}, "k1": {"uniform": [0.98, 1.02]}},
    "set": {"duration_s": 80, "warmup_s": 10, "fault.phi": [[0, 0.0], [30, 0.0], [30, "$size"]],
            "plant_mismatch.K1": "$k1", "hrsg_controller.pid.kp_pct_per_c": 1.6},
    "limits": [{"metric": "max_abs_err_c", "max": 50.0, "fraction": 1.0}],
    "summary": {"worst": 2, "map": {"x": "size", "y": "k1", "bins": 2}},
}
N_RUNS = 2 * 3 * 2


@pytest.fixture(scope="module")
def scheduler():
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", worker_dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        yield cluster.scheduler_address


def make_spec(**changes):
    raw = {**yaml.safe_load(yaml.safe_dump(SPEC)), **changes}
    return parse_sweep_spec(raw, "tiny.yaml", yaml.safe_dump(raw))


def stored(out: Path) -> list[dict]:
    return pq.read_table(out / "results").sort_by("run_id").to_pylist()


def test_campaign_writes_one_row_per_run_and_a_summary(tmp_path: Path, scheduler: str) -> None:
    from hrsg_bringup.commands.sim import run as sim

    spec = make_spec()
    res = run_campaign(spec, tmp_path / "c", scheduler=scheduler, plots=True)
    rows = stored(tmp_path / "c")
    assert res.total == res.ran == len(rows) == N_RUNS and res.failed == 0
    assert [r["run_id"] for r in rows] == list(range(N_RUNS))
    assert {r["status"] for r in rows} == {"ok"} and len({r["worker"] for r in rows}) >= 1
    doc = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert set(doc["variants"]) == {"pi", "pid"} and doc["verdict"]["pass"] is True
    assert doc["variants"]["pi"]["metrics"]["max_abs_err_c"]["n"] == 6
    assert len(doc["map"]["variants"]["pid"]["max"]) == 2
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "synthetic data" in md and "hrsg sim --scenario short_test" in md
    assert (tmp_path / "c" / "map_pi.png").stat().st_size > 0
    # the printed command (scenario keys and a node parameter) reproduces the row exactly
    row = rows[7]
    assert row["controller"] == "pid" and "hrsg_controller.pid.kp_pct_per_c=1.6" in row["reproduce"]
    argv = shlex.split(row["reproduce"])[2:-1] + [str(tmp_path / "repro"), "--no-plots"]
    assert sim(argv) == 0
    m = json.loads((tmp_path / "repro" / "metrics.json").read_text())
    for key in ("iae_c_s", "max_abs_err_c", "frac_within_1c", "valve_travel_kg_s"):
        assert m[key] == row[key], key
    # and so does a second evaluation of the work unit in this process
    again = run_one(expand_runs(spec)[7])
    assert again["iae_c_s"] == row["iae_c_s"]


class Interrupt(Exception):
    pass


def test_resume_runs_only_what_is_missing(tmp_path: Path, scheduler: str) -> None:
    spec = make_spec()

    def stop_after_4(engine, done: int) -> None:
        if done == 4:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_campaign(spec, tmp_path / "c", scheduler=scheduler, plots=False, on_task=stop_after_4)
    first = stored(tmp_path / "c")
    assert len(first) == 4
    with pytest.raises(Exception, match="--resume"):
        run_campaign(spec, tmp_path / "c", workers=1, plots=False)
    with pytest.raises(Exception, match="another campaign"):
        run_campaign(make_spec(master_seed=12), tmp_path / "c", resume=True, plots=False)
    res = run_campaign(spec, tmp_path / "c", workers=1, resume=True, plots=False)
    rows = stored(tmp_path / "c")
    assert res.skipped == 4 and res.ran == N_RUNS - 4
    assert [r["run_id"] for r in rows] == list(range(N_RUNS))
    before = {r["run_id"]: repr(r) for r in first}        # repr: NaN metrics compare equal
    assert all(repr(rows[i]) == before[i] for i in before)


def test_a_run_that_raises_is_recorded_failed_once(tmp_path: Path, scheduler: str) -> None:
    from hrsg_sweep.engine import Engine
    from hrsg_sweep.work import run_batch

    runs = expand_runs(make_spec(runs=1))[:2]
    broken = runs[0].__class__(**{**runs[0].__dict__,
                                  "set_items": (*runs[0].set_items, "noise.x1_c=-1")})
    with Engine(scheduler) as engine:
        out = list(engine.map_unordered(run_batch, [[broken], [runs[1]]]))
    assert len(out) == 2 and all(err is None for _, _, err in out)
    rows = {r["run_id"]: r for _, res, _ in out for r in res}
    assert rows[broken.run_id]["status"] == "failed"
    assert "noise.x1_c" in rows[broken.run_id]["error"]
    assert rows[runs[1].run_id]["status"] == "ok"
    store = ResultStore.open(tmp_path / "s", "d", resume=False, meta={})
    store.write(list(rows.values()))
    assert store.done_ids() == set(rows)


def test_killing_a_worker_mid_campaign_loses_no_run(tmp_path: Path, scheduler: str) -> None:
    spec = make_spec(runs=3)
    killed: list[int] = []

    def kill_one(engine, done: int) -> None:
        if done == 2 and not killed:
            pid = sorted(engine.worker_pids().values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    res = run_campaign(spec, tmp_path / "c", scheduler=scheduler, plots=False, on_task=kill_one)
    rows = stored(tmp_path / "c")
    assert killed and res.failed == 0
    assert len(rows) == spec.n_runs and {r["status"] for r in rows} == {"ok"}
    expected = {r.run_id: run_one(r)["max_abs_err_c"] for r in expand_runs(spec)[-2:]}
    assert all(rows[i]["max_abs_err_c"] == v for i, v in expected.items())
