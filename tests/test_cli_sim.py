"""``hrsg sim`` end to end, as a user runs it (subprocess ``python -m hrsg_bringup.cli``)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hrsg_bringup.plots import FIGURE_FILES
from hrsg_core.paths import config_path
from hrsg_core.trace import COLUMNS, CORE_COLUMNS

SHORT = config_path("scenarios/short_test.yaml")


def hrsg(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_sim_writes_metrics_trace_and_plots(tmp_path) -> None:
    out = tmp_path / "run"
    r = hrsg("sim", "--scenario", str(SHORT), "--controller", "smc", "--out", str(out),
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "synthetic" in r.stdout and "IAE" in r.stdout
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["data"] == "synthetic (hrsg_plant_sim)"
    assert ((doc["scenario"], doc["controller"], doc["formulation"])
            == ("short_test", "smc", "default"))
    assert doc["n_samples"] == 400 and doc["dt_s"] == 1.0 and doc["seed"] == 1
    for key in ("iae_c_s", "ise_c2_s", "max_abs_err_c", "frac_within_1c", "overshoot_c",
                "spray_kg", "valve_travel_kg_s", "phi_rmse", "phi_converge_s", "x2_rmse_c",
                "wall_s", "rtf"):
        assert key in doc, key
    with (out / "trace.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:len(CORE_COLUMNS)] == list(CORE_COLUMNS)
    assert rows[0] == list(COLUMNS)
    assert len(rows) == 1 + 400
    for name in FIGURE_FILES:
        assert (out / name).stat().st_size > 1000, name
    pid = json.loads((out / "comparison_pid" / "metrics.json").read_text())
    assert pid["controller"] == "pid"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.tmp")]


def test_sim_with_diagnosis_feeds_the_observer_and_writes_the_report(tmp_path) -> None:
    """``--diagnosis``: the passing valve is found, its leak reaches the observer (x2 RMSE below
    the paper observer's on the same run), diagnosis.png/.md/.json are written."""
    runs = {}
    for label, extra in (("paper", ()), ("diag", ("--diagnosis",))):
        out = tmp_path / label
        r = hrsg("sim", "--scenario", "leak_15_shutdown", "--controller", "smc", "--set",
                 "duration_s=900", "--no-compare", "--no-plots", *extra, "--out", str(out),
                 cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        runs[label] = json.loads((out / "metrics.json").read_text())
    diag = json.loads((tmp_path / "diag" / "diagnosis.json").read_text())
    assert diag["last"]["fault_class"] == "passing_valve"
    assert "synthetic" in diag["source"]
    assert (tmp_path / "diag" / "diagnosis.png").stat().st_size > 1000
    assert "passing_valve" in (tmp_path / "diag" / "diagnosis.md").read_text()
    assert runs["diag"]["x2_rmse_c"] < runs["paper"]["x2_rmse_c"] - 0.3
    assert not (tmp_path / "paper" / "diagnosis.json").exists()


def test_bad_scenario_exits_2_names_file_and_key_writes_nothing(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT.read_text().replace("dt_s: 1.0", "dt_s: -1.0"))
    out = tmp_path / "run"
    r = hrsg("sim", "--scenario", str(bad), "--controller", "smc", "--out", str(out),
             cwd=tmp_path)
    assert r.returncode == 2
    assert str(bad) in r.stderr and "dt_s: -1.0" in r.stderr and "allowed range" in r.stderr
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def test_bad_override_exits_2_writes_nothing(tmp_path) -> None:
    out = tmp_path / "run"
    r = hrsg("sim", "--scenario", "short_test", "--controller", "pi", "--set", "noise.x1_c=50",
             "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    assert "short_test.yaml" in r.stderr and "noise.x1_c" in r.stderr and "[0.0, 10.0]" in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("name", ["no_such_scenario"])
def test_unknown_scenario_name(tmp_path, name: str) -> None:
    r = hrsg("sim", "--scenario", name, "--controller", "smc", "--out", str(tmp_path / "o"),
             cwd=tmp_path)
    assert r.returncode == 2 and name in r.stderr and "short_test" in r.stderr
    assert not (tmp_path / "o").exists()
