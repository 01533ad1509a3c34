"""Identifiability verdicts, intervals under correlated residuals, the x2 tag's value, the test
plan and its check (SYNTHETIC records)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hrsg_bringup.commands import identify as cmd
from hrsg_bringup.tools.make_commissioning import CSV_NAME, Bumps, write_dataset
from hrsg_identify.fit import PARAMS
from hrsg_identify.identifiability import (
    IDENT_HALF_WIDTH,
    PRIOR_SD,
    Residuals,
    covariance,
    integrated_time,
    select,
)
from hrsg_plant_sim.model import load_model_config

#: A historian-style record like the one of the issue: load and inlet moves, no step test.
FACTORS = {"K1": 1.04, "K2": 0.95, "K3": 1.08, "m_in_kg": 0.92}


def _run(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return cmd.main(p.parse_args(argv))


@pytest.fixture(scope="module")
def no_step(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("nostep")
    write_dataset(out, seed=21, duration_s=14400.0, factors=FACTORS, step_test=False,
                  readme=False)
    doc = yaml.safe_load((out / "dcs_tags.yaml").read_text())
    del doc["tags"]["TI-403"]
    (out / "x1_only.yaml").write_text(yaml.safe_dump(doc))
    return out


def _truth(d: Path) -> dict[str, float]:
    return {k: float(v) for k, v in yaml.safe_load((d / "truth.yaml").read_text())["true"].items()}


def test_linear_covariance_matches_theory_and_inflates_for_correlated_residuals() -> None:
    rng = np.random.default_rng(4)
    n = 20000
    J = rng.standard_normal((n, 4)) * np.array([1.0, 2.0, 0.5, 1.5])
    block = np.arange(n) // 200
    white = rng.standard_normal(n)
    res = Residuals(r=white, block=block, x1_rows=np.ones(n, dtype=bool))
    c = covariance(J, res, PARAMS)
    theory = np.linalg.inv(J.T @ J)
    assert np.allclose(np.diag(c.cov), np.diag(theory), rtol=0.15)
    assert c.inflation == pytest.approx(1.0, abs=0.15)
    # AR(1) residuals with rho = 0.8: integrated time (1 + rho) / (1 - rho) = 9
    ar = np.empty(n)
    ar[0] = white[0]
    for k in range(1, n):
        ar[k] = 0.8 * ar[k - 1] + 0.6 * white[k]
    assert integrated_time(ar) == pytest.approx(9.0, rel=0.25)
    c_ar = covariance(J, Residuals(r=ar, block=block, x1_rows=res.x1_rows), PARAMS)
    assert c_ar.inflation > 6.0


def test_collinear_pair_is_not_identifiable_and_the_rest_carries_the_prior() -> None:
    rng = np.random.default_rng(5)
    n = 5000
    a = rng.standard_normal(n)
    J = np.stack([50.0 * rng.standard_normal(n), 50.0 * rng.standard_normal(n),
                  a, -a + 1e-3 * rng.standard_normal(n)], axis=1)
    J[:, 1] += 2.0 * a          # K2 leans on the weak direction through its correlation
    res = Residuals(r=rng.standard_normal(n), block=np.arange(n) // 100,
                    x1_rows=np.ones(n, dtype=bool))
    v = select(J, res, PARAMS)
    # one of the pair goes first; the other then carries its prior in full (sd PRIOR_SD,
    # half-width > threshold) and goes too
    assert v.identified == ("K1", "K2")
    assert all("not identifiable from this record" in v.reasons[k] for k in ("K3", "m_in_kg"))
    assert "K3" in v.directions[0] and "m_in_kg" in v.directions[0]
    assert 1.96 * PRIOR_SD > IDENT_HALF_WIDTH
    c = covariance(J, res, v.identified)
    assert all(c.half_width(k) <= IDENT_HALF_WIDTH for k in v.identified)
    assert np.all(np.diag(c.cov) >= np.diag(c.cov_data))
    # with only m_in held, K3 takes its prior: the total variance exceeds the data part
    c3 = covariance(J, res, ("K1", "K2", "K3"))
    assert c3.cov[2, 2] > 0.9 * PRIOR_SD ** 2 > 10.0 * c3.cov_data[2, 2]


@pytest.mark.slow
def test_issue_record_x1_only_flags_what_the_old_interval_got_wrong(
        no_step: Path, tmp_path: Path) -> None:
    out = tmp_path / "id"
    assert _run([str(no_step / CSV_NAME), "--tags", str(no_step / "x1_only.yaml"),
                 "--out", str(out)]) == 0
    truth = _truth(no_step)
    doc = json.loads((out / "identify.json").read_text())
    base = load_model_config().params
    for k, c in doc["coefficients"].items():
        if c["identified"]:
            assert c["ci95"][0] <= truth[k] <= c["ci95"][1], (k, c, truth[k])
        else:
            assert c["verdict"] == "not identifiable from this record"
            assert c["value"] == getattr(base, k)
    assert not doc["coefficients"]["K3"]["identified"]
    assert not doc["coefficients"]["m_in_kg"]["identified"]
    plant = (out / "plant.yaml").read_text()
    assert plant.count("NOT IDENTIFIABLE from this record") == 2
    md = (out / "identify.md").read_text()
    assert "**not identifiable from this record**" in md and "## Test plan" in md
    # the interval of the fit without the analysis misses the truth here
    from hrsg_identify.pipeline import identify
    ident = identify([no_step / CSV_NAME], no_step / "x1_only.yaml", load_model_config())
    lo, hi = ident.old_ci95["m_in_kg"]
    assert not lo <= truth["m_in_kg"] <= hi


@pytest.mark.slow
def test_x2_tag_makes_k3_identifiable_and_the_plan_is_checked_on_a_bump_record(
        no_step: Path, tmp_path: Path) -> None:
    out = tmp_path / "id"
    assert _run([str(no_step / CSV_NAME), "--tags", str(no_step / "dcs_tags.yaml"),
                 "--out", str(out)]) == 0
    truth = _truth(no_step)
    doc = json.loads((out / "identify.json").read_text())
    k3 = doc["coefficients"]["K3"]
    assert k3["identified"] and k3["ci95"][0] <= truth["K3"] <= k3["ci95"][1]
    assert "x1 alone: not identifiable" in k3["x2_tag"]
    assert "TI-403" in (out / "identify.md").read_text()
    plan = doc["test_plan"]
    assert plan["targets"] == ["m_in_kg"] and plan["feasible"]
    assert abs(plan["x1_excursion_c"]) <= plan["band_c"] + 1e-9
    assert plan["count"] >= 1 and plan["dur_s"] > 0
    # a record made with the plan: the target is determined and the check says so
    rec = tmp_path / "bumps"
    write_dataset(rec, seed=22, duration_s=14400.0, factors=FACTORS, step_test=False,
                  readme=False, bumps=Bumps(start_s=600.0, count=int(plan["count"]),
                                            amp_kg_s=float(plan["amp_kg_s"]),
                                            dur_s=float(plan["dur_s"])))
    out2 = tmp_path / "id2"
    rc = _run([str(rec / CSV_NAME), "--tags", str(rec / "dcs_tags.yaml"), "--out", str(out2),
               "--check-plan", str(out / "identify.json")])
    doc2 = json.loads((out2 / "identify.json").read_text())
    assert rc == 0, doc2["coefficients"]["m_in_kg"]
    m = doc2["coefficients"]["m_in_kg"]
    assert m["ci95"][0] <= truth["m_in_kg"] <= m["ci95"][1]
    assert "m_in_kg identified" in doc2["plan_check"][0]
