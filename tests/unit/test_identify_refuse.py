"""hrsg identify refuses bad records with a one-line reason and writes no plant.yaml."""
from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hrsg_bringup.commands import identify as cmd
from hrsg_bringup.tools.make_commissioning import CSV_NAME, write_dataset
from hrsg_core.paths import config_path


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("commissioning")
    write_dataset(out, seed=11, duration_s=3600.0, readme=False)
    return out


def _run(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return cmd.main(p.parse_args(argv))


def _refused(capsys: pytest.CaptureFixture[str], out: Path, argv: list[str]) -> str:
    assert _run([*argv, "--out", str(out)]) == 2
    assert not (out / "plant.yaml").exists()
    err = capsys.readouterr().err.strip()
    assert err.startswith("hrsg identify: error:") and "\n" not in err, err
    return err


def _edit_csv(src: Path, dst: Path, column: str, fn: object) -> None:
    """Copy the export with ``fn(k, value) -> str`` applied to one column's cells."""
    lines = src.read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    cols = lines[head].split(",")
    j = next(i for i, c in enumerate(cols) if c.split(" ")[0] == column)
    out = lines[:head + 1]
    for k, ln in enumerate(lines[head + 1:]):
        cells = ln.split(",")
        cells[j] = fn(k, cells[j])  # type: ignore[operator]
        out.append(",".join(cells))
    dst.write_text("\n".join(out) + "\n")


def _no_ranges(dataset: Path, dst: Path) -> Path:
    doc = yaml.safe_load((dataset / "dcs_tags.yaml").read_text())
    for spec in doc["tags"].values():
        spec.pop("range", None)
    dst.write_text(yaml.safe_dump(doc))
    return dst


def test_too_short(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _refused(capsys, tmp_path / "o", [str(dataset / CSV_NAME), "--tags",
                                            str(dataset / "dcs_tags.yaml"), "--window", "0..1500"])
    assert "record too short" in err and "t = 0..1500 s" in err


def test_no_excitation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(0)
    rows = ["Timestamp,TI-501 [degC],FI-101 [t/h],FI-201 [kg/s],TI-401 [degC],TI-402 [degC],"
            "FI-202 [kg/s],FC-601.OUT [%],ZI-601 [%],PI-301 [bar]"]
    for k in range(5400):
        rows.append(f"{1_700_000_000 + k},{540 + 0.1 * rng.standard_normal():.3f},36.0,60.0,"
                    f"505.0,170.0,62.0,25.0,{25 + 0.5 * rng.standard_normal():.3f},104.0")
    csv = tmp_path / "flat.csv"
    csv.write_text("\n".join(rows) + "\n")
    err = _refused(capsys, tmp_path / "o", [str(csv), "--tags", str(config_path("dcs_tags.yaml"))])
    assert "no excitation over t = " in err
    assert "FI-101 (d1)" in err and "FC-601.OUT (u_cmd_kg_s)" in err and "TI-401 (d4)" in err


def test_missing_tag(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = (dataset / CSV_NAME).read_text().replace("FI-201 [kg/s]", "FI-299 [kg/s]")
    csv = tmp_path / "missing.csv"
    csv.write_text(lines)
    err = _refused(capsys, tmp_path / "o", [str(csv), "--tags", str(dataset / "dcs_tags.yaml")])
    assert "'FI-201'" in err and "missing" in err


def test_negative_flow(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "neg.csv"
    _edit_csv(dataset / CSV_NAME, csv, "FI-202",
              lambda k, v: f"{-float(v):.4f}" if 1000 <= k < 1300 else v)
    tags = _no_ranges(dataset, tmp_path / "tags.yaml")
    err = _refused(capsys, tmp_path / "o", [str(csv), "--tags", str(tags)])
    assert "FI-202 (d7)" in err and "negative flow" in err and "t = 1000..1299 s" in err
    # with the tag's range in the map, the same cells are counted out of range, with lines
    err = _refused(capsys, tmp_path / "o2", [str(csv), "--tags", str(dataset / "dcs_tags.yaml")])
    assert "FI-202 (d7)" in err and "outside its range" in err


def test_steam_cooler_than_spray(dataset: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "cold.csv"
    _edit_csv(dataset / CSV_NAME, csv, "TI-402",
              lambda k, v: "520.000" if 2000 <= k < 2100 else v)
    tags = _no_ranges(dataset, tmp_path / "tags.yaml")
    err = _refused(capsys, tmp_path / "o", [str(csv), "--tags", str(tags)])
    assert "steam cooler than spray water" in err and "TI-402 (d5)" in err
    assert "t = 2000..2099 s" in err


def test_bad_window(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _refused(capsys, tmp_path / "o", [str(dataset / CSV_NAME), "--tags",
                                            str(dataset / "dcs_tags.yaml"), "--window", "soon"])
    assert "START..END" in err


def test_window_bounds_must_be_finite(dataset: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    for window in ("nan..inf", "0..inf", "-inf.."):
        args = [str(dataset / CSV_NAME), "--tags", str(dataset / "dcs_tags.yaml")]
        err = _refused(capsys, tmp_path / "o", [*args, f"--window={window}"])
        assert "finite" in err and "START and END" in err, err


def test_bad_band_and_check_plan(dataset: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    args = [str(dataset / CSV_NAME), "--tags", str(dataset / "dcs_tags.yaml")]
    for band in ("nan", "0.1", "50"):
        err = _refused(capsys, tmp_path / "o", [*args, "--band", band])
        assert "--band" in err and "0.5..20" in err
    bad = tmp_path / "old.json"
    bad.write_text('{"test_plan": {"targets": []}}')
    err = _refused(capsys, tmp_path / "o", [*args, "--check-plan", str(bad)])
    assert "--check-plan" in err and "no test plan targets" in err
    bad.write_text("{not json")
    err = _refused(capsys, tmp_path / "o", [*args, "--check-plan", str(bad)])
    assert "not a readable identify.json" in err
    assert not (tmp_path / "o").exists()


def test_sigint_while_writing_leaves_nothing_and_exits_130(tmp_path: Path) -> None:
    dataset = tmp_path / "rec"
    write_dataset(dataset, seed=12, duration_s=5400.0, readme=False)
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hrsg_bringup.cli", "identify", str(dataset / CSV_NAME),
         "--tags", str(dataset / "dcs_tags.yaml"), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline and proc.poll() is None:
        if out.is_dir() and any(p.name.startswith(".identify-staging-") for p in out.iterdir()):
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted; nothing written" in err, err
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())


def test_sigint_after_the_outputs_are_complete_exits_130_without_traceback() -> None:
    code = ("import os, signal, time\n"
            "from hrsg_bringup.commands.identify import _late_interrupt\n"
            "signal.signal(signal.SIGINT, _late_interrupt)\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"
            "time.sleep(30)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 130
    assert "Traceback" not in res.stderr
    assert "interrupted after the outputs were complete" in res.stderr
