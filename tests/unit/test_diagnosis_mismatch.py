"""Model mismatch is not a valve fault (issue 26): the position test of hrsg_diagnosis, and
``hrsg diagnose`` on the shipped SYNTHETIC commissioning export (a unit ~4 % off
config/plant.yaml, one real valve episode) with and without its identified plant (``--plant``);
a directory or binary file as ``csv:`` and an interrupted bag are named."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hrsg_diagnosis.config import load_diagnosis_config
from hrsg_diagnosis.estimate import ParamEstimate

ROOT = Path(__file__).resolve().parents[2]
EXPORT = ROOT / "bags" / "commissioning" / "commissioning_export_synthetic.csv"
TAGS = ROOT / "bags" / "commissioning" / "dcs_tags.yaml"
#: The export's real valve episode (bags/commissioning/scenario.yaml: phi 0 -> 0.3 from 5616 s,
#: back to 0 at 6318 s) and the slack after it the diagnosis may take to clear (its 120-s
#: windows and the 0.7x hysteresis).
EPISODE_S = (5616.0, 6318.0)
CLEAR_SLACK_S = 200.0
VALVE_CLASSES = {"loss_of_effectiveness", "passing_valve", "stuck", "unknown"}


def _estimate(phi: float) -> ParamEstimate:
    return ParamEstimate(phi=phi, phi_std=0.005, phi_confidence=0.99, leak_kg_s=0.0,
                         leak_std_kg_s=0.01, leak_confidence=0.99, updated=True,
                         excess_kg_s=0.0, excess_std_kg_s=math.inf)


@pytest.mark.parametrize(("position_ok", "expected"), [
    (True, "model_mismatch"), (False, "loss_of_effectiveness"),
    (None, "loss_of_effectiveness")])
def test_a_valve_class_with_the_position_following_the_command_is_model_mismatch(
        position_ok: bool | None, expected: str) -> None:
    from hrsg_core.health import Level
    from hrsg_diagnosis.isolation import Isolator

    cfg = load_diagnosis_config()
    iso = Isolator(cfg, 8.0)
    v = None
    for k in range(int(cfg.isolation.warmup_s + cfg.isolation.confirm_s) + 5):
        v = iso.step(float(k), 1.0, _estimate(0.13), False, 560.0, 560.0, 3.0, position_ok)
    assert v is not None and v.fault_class == expected and v.level == Level.WARN
    if position_ok:                     # no position verdict afterwards: the mismatch stands
        for k in range(200, 230):
            v = iso.step(float(k), 1.0, _estimate(0.13), False, 560.0, 560.0, 3.0, None)
        assert v.fault_class == "model_mismatch"


def test_position_test_judges_mean_deviation_against_the_tolerance() -> None:
    from hrsg_diagnosis.isolation import PositionTest

    t = PositionTest(120.0, 0.8, 0.05, 0.12)
    assert t.ok() is None
    for k in range(130):
        t.push(float(k), 1.0, 3.0, 3.0 + (0.04 if k % 2 else -0.04))
    assert t.ok() is True
    for k in range(130, 260):
        t.push(float(k), 1.0, 3.0, 0.7 * 3.0)              # phi = 0.3 in the position
    assert t.ok() is False
    for k in range(260, 400):
        t.push(float(k), 1.0, 3.0, None)                   # position invalid: no verdict
    assert t.ok() is None


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    e = {k: v for k, v in os.environ.items() if k != "HRSG_PLANT_FILE"}
    return subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", *args], text=True,
                          capture_output=True, env={**e, **(env or {})}, timeout=400,
                          check=False)


def _episodes(out: Path) -> list[dict]:
    return json.loads((out / "diagnosis.json").read_text())["episodes"]


def _inside_episode(e: dict) -> bool:
    return e["t_start_s"] >= EPISODE_S[0] and e["t_end_s"] <= EPISODE_S[1] + CLEAR_SLACK_S


@pytest.mark.slow
def test_commissioning_export_mismatch_without_plant_healthy_with_identified_plant(
        tmp_path: Path) -> None:
    """With x1 the only temperature (the export's map without its x2 tag TI-403) and no
    --plant: WARN model_mismatch, never a valve class outside the real episode; with the plant
    ``hrsg identify`` finds in the same export: healthy outside it. With the x2 tag mapped and
    no --plant the valve evidence comes from the x2 line, which the heat-model error does not
    reach: healthy outside the episode as well. Every run finds the episode as
    loss_of_effectiveness."""
    import yaml

    r = _cli("identify", str(EXPORT), "--tags", str(TAGS), "--out", str(tmp_path / "id"))
    assert r.returncode == 0, r.stderr
    plant = tmp_path / "id" / "plant.yaml"
    doc = yaml.safe_load(TAGS.read_text())
    assert doc["tags"].pop("TI-403")["signal"] == "x2_c"
    x1_only = tmp_path / "tags_x1_only.yaml"
    x1_only.write_text(yaml.safe_dump(doc))
    runs = {}
    for name, tags, extra in (("base", x1_only, []), ("identified", TAGS, ["--plant", str(plant)]),
                              ("x2", TAGS, [])):
        r = _cli("diagnose", f"csv:{EXPORT}", "--tags", str(tags), "--out",
                 str(tmp_path / name), *extra)
        assert r.returncode == 0, r.stderr
        runs[name] = (_episodes(tmp_path / name), r.stdout)
    base, base_out = runs["base"]
    assert all(_inside_episode(e) for e in base if e["class"] in VALVE_CLASSES), base
    mism = [e for e in base if e["class"] == "model_mismatch"]
    assert mism and all(e["level"] == "WARN" for e in mism)
    assert sum(e["t_end_s"] - e["t_start_s"] for e in mism) > 0.8 * 10800 * 0.8
    assert base_out.startswith("model_mismatch") and "model mismatch, not a valve fault" in base_out
    for name in ("identified", "x2"):
        eps, out = runs[name]
        assert all(e["class"] == "loss_of_effectiveness" and _inside_episode(e)
                   for e in eps if e["class"] != "healthy"), (name, eps)
        assert out.startswith("healthy"), (name, out[:300])
    for eps, _ in runs.values():
        found = [e for e in eps if e["class"] == "loss_of_effectiveness"]
        assert found and found[0]["t_start_s"] < EPISODE_S[0] + 150.0
        assert found[0]["t_start_s"] > EPISODE_S[0]


def test_diagnose_refuses_a_directory_or_binary_file_as_csv(tmp_path: Path) -> None:
    (tmp_path / "blob.csv").write_bytes(bytes(range(256)) * 64)
    for src in (f"csv:{tmp_path}", f"csv:{tmp_path / 'blob.csv'}"):
        r = _cli("diagnose", src, "--out", str(tmp_path / "out"))
        err = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(err) == 1, r.stderr
        assert "not a readable historian CSV" in err[0]
        assert not (tmp_path / "out").exists()


def test_diagnose_plant_option_is_checked(tmp_path: Path) -> None:
    import yaml

    plant = yaml.safe_load((ROOT / "config" / "plant.yaml").read_text())
    plant["model"]["K1"] *= 3.0                      # the setpoint needs 26 kg/s of spray
    (tmp_path / "plant.yaml").write_text(yaml.safe_dump(plant))
    r = _cli("diagnose", f"csv:{EXPORT}", "--tags", str(TAGS), "--out", str(tmp_path / "o"),
             "--plant", str(tmp_path / "plant.yaml"))
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "model.K1" in err[0], r.stderr
    assert not (tmp_path / "o").exists()


def test_an_interrupted_bag_is_named_in_the_report(tmp_path: Path) -> None:
    import yaml

    bag = tmp_path / "cut"
    shutil.copytree(ROOT / "bags" / "abrupt_571", bag)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["custom_data"].update({
        "hrsg_interrupted": "true",
        "hrsg_interrupted_by": "writer killed or file cut short (recovered)"})
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    r = _cli("diagnose", f"bag:{bag}", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "INTERRUPTED recording" in r.stderr
    assert "INTERRUPTED recording" in (tmp_path / "out" / "diagnosis.md").read_text()
    assert "INTERRUPTED" in json.loads((tmp_path / "out" / "diagnosis.json").read_text())["source"]
