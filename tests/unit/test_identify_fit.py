"""hrsg identify on synthetic records from plants with known coefficients (SYNTHETIC data)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import yaml

from hrsg_bringup.commands import identify as cmd
from hrsg_bringup.tools.make_commissioning import CSV_NAME, write_dataset
from hrsg_identify.fit import PARAMS
from hrsg_identify.pipeline import holdout, identify, split_stretches
from hrsg_plant_sim.model import load_model_config

FACTORS = {"K1": 1.06, "K2": 0.93, "K3": 0.95, "m_in_kg": 1.08}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("commissioning")
    write_dataset(out, seed=3, duration_s=7200.0, factors=FACTORS, readme=False)
    return out


def _run(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return cmd.main(p.parse_args(argv))


def test_recovers_known_coefficients_within_their_intervals(dataset: Path, tmp_path: Path) -> None:
    base = load_model_config()
    truth = yaml.safe_load((dataset / "truth.yaml").read_text())["true"]
    out = tmp_path / "id"
    assert _run([str(dataset / CSV_NAME), "--tags", str(dataset / "dcs_tags.yaml"),
                 "--out", str(out)]) == 0
    written = load_model_config(out / "plant.yaml")
    doc = yaml.safe_load((out / "identify.json").read_text())
    for k in PARAMS:
        c = doc["coefficients"][k]
        assert c["identified"], k
        lo, hi = c["ci95"]
        # within 3 standard deviations (99.7 % interval) of the truth ...
        assert abs(c["value"] - truth[k]) <= 3.0 * c["std"], (k, c, truth[k])
        # ... and the record moved the value: the base value lies outside the 95 % interval
        b = getattr(base.params, k)
        assert not lo <= b <= hi, (k, c, b)
        assert getattr(written.params, k) == pytest.approx(c["value"], rel=1e-12)
    text = (out / "plant.yaml").read_text()
    assert CSV_NAME in text and "simulation-error" in text
    assert doc["validation"]["rmse_x1_c"] < 0.5 * doc["validation"]["rmse_x1_base_c"]
    assert (out / "identify_fit.png").stat().st_size > 10_000
    assert "Held-back validation" in (out / "identify.md").read_text()


def test_unhealthy_valve_stretch_is_left_out(dataset: Path) -> None:
    ident = identify([dataset / CSV_NAME], dataset / "dcs_tags.yaml", load_model_config())
    scen = yaml.safe_load((dataset / "scenario.yaml").read_text())
    stuck = [t for t, phi in scen["fault"]["phi"] if phi > 0]
    t = ident.record.t_s
    for a, b in ident.fit_ranges + ident.validation_ranges:
        assert t[b - 1] < min(stuck) or t[a] > max(stuck)
    assert "phi" in ident.valve.summary and "left out" in ident.valve.summary
    assert np.nanmax(ident.valve.phi) == pytest.approx(0.3, abs=0.03)


def test_without_step_test_or_x2_the_attemperator_lag_is_not_identified(tmp_path: Path) -> None:
    write_dataset(tmp_path, seed=5, duration_s=5400.0, factors=FACTORS, step_test=False,
                  sticking=False, readme=False)
    tags = yaml.safe_load((tmp_path / "dcs_tags.yaml").read_text())
    del tags["tags"]["TI-403"]
    (tmp_path / "no_x2.yaml").write_text(yaml.safe_dump(tags))
    ident = identify([tmp_path / CSV_NAME], tmp_path / "no_x2.yaml", load_model_config())
    assert "K3" not in ident.fit.free
    assert "no spray step" in ident.not_identified["K3"]
    assert "x2_c" in ident.not_identified["K3"]
    assert ident.params.K3 == load_model_config().params.K3
    assert "K2" in ident.fit.free


def test_stretches_split_at_breaks_and_hold_back_the_end() -> None:
    usable = np.array([1, 1, 1, 0, 1, 1, 1, 1, 1, 1], dtype=bool)
    brk = np.zeros(10, dtype=bool)
    brk[0] = brk[7] = True
    kept, dropped = split_stretches(usable, brk, 3)
    assert kept == [(0, 3), (4, 7), (7, 10)] and dropped == []
    kept, dropped = split_stretches(usable, brk, 4)
    assert kept == [] and dropped == [(0, 3), (4, 7), (7, 10)]
    fit, val = holdout([(0, 100), (200, 300)], 0.25, 10)
    assert fit == [(0, 100), (200, 250)] and val == [(250, 300)]


def _cells_agree(shipped: str, made: str) -> bool:
    """One CSV cell: text exactly; a number within one unit of its last printed digit (the
    export's resolution: another CPU's last bits may round the other way)."""
    if shipped == made:
        return True
    try:
        a, b = float(shipped), float(made)
    except ValueError:
        return False
    decimals = len(shipped.split(".", 1)[1]) if "." in shipped else 0
    return abs(a - b) <= 1.0001 * 10.0 ** -decimals


def test_shipped_commissioning_data_set_regenerates(tmp_path: Path) -> None:
    """Regenerated: the text files byte for byte; the export's lines, timestamps, flags and
    gaps exactly, its numbers within the last printed digit (docs/CONTRACTS.md)."""
    shipped = Path(__file__).resolve().parents[2] / "bags" / "commissioning"
    write_dataset(tmp_path)
    for name in ("dcs_tags.yaml", "truth.yaml", "scenario.yaml", "README.md"):
        assert (tmp_path / name).read_bytes() == (shipped / name).read_bytes(), name
    old = (shipped / CSV_NAME).read_text().splitlines()
    new = (tmp_path / CSV_NAME).read_text().splitlines()
    assert len(new) == len(old)
    for i, (a, b) in enumerate(zip(old, new)):
        ca, cb = a.split(","), b.split(",")
        assert len(ca) == len(cb) and all(map(_cells_agree, ca, cb)), (i + 1, a, b)
    assert "SYNTHETIC" in (shipped / CSV_NAME).read_text()[:200]
