"""``--plant FILE|DIR``: one override of config/plant.yaml for a command and its child processes."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core.paths import PLANT_FILE_ENV, config_path
from hrsg_plant_sim.model import load_model_config


def _plant(tmp_path: Path, k1: float) -> Path:
    text = config_path("plant.yaml").read_text().replace("K1: 284.0", f"K1: {k1}")
    path = tmp_path / "plant.yaml"
    path.write_text(text)
    return path


def _args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_plant_argument(p)
    return p.parse_args(argv)


def test_plant_file_reaches_every_default_lookup_and_child_processes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PLANT_FILE_ENV, raising=False)
    default_k1 = load_model_config().params.K1
    plant = _plant(tmp_path, 300.5)
    monkeypatch.setenv(PLANT_FILE_ENV, "")          # restored by monkeypatch afterwards
    assert apply_plant_argument(_args(["--plant", str(tmp_path)]), "hrsg sim") == 0
    assert os.environ[PLANT_FILE_ENV] == str(plant.resolve())
    assert config_path("plant.yaml") == plant.resolve()
    assert load_model_config().params.K1 == 300.5 != default_k1
    child = subprocess.run(
        [sys.executable, "-c", "from hrsg_plant_sim.model import load_model_config as f; "
                               "print(f().params.K1)"],
        capture_output=True, text=True, check=True, env=dict(os.environ))
    assert float(child.stdout) == 300.5


def test_bad_plant_file_is_refused_before_anything_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv(PLANT_FILE_ENV, raising=False)
    bad = _plant(tmp_path, -1.0)
    assert apply_plant_argument(_args(["--plant", str(bad)]), "hrsg run") == 2
    err = capsys.readouterr().err
    assert err.startswith("hrsg run: error:") and "model.K1" in err
    assert PLANT_FILE_ENV not in os.environ
    assert apply_plant_argument(_args(["--plant", str(tmp_path / "nope")]), "hrsg run") == 2
    assert "--plant" in capsys.readouterr().err
    assert apply_plant_argument(_args([]), "hrsg run") == 0
    assert PLANT_FILE_ENV not in os.environ
