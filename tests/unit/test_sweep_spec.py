"""hrsg sweep specs (hrsg_sweep.spec): validation before anything runs, seeded expansion.

No Dask here: the campaign tests are in test_sweep_campaign.py.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from hrsg_core.config import ConfigError
from hrsg_sweep.spec import (
    expand_runs,
    load_sweep_spec,
    parse_sweep_spec,
    set_item,
    spec_digest,
    validate_runs,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "config" / "sweeps" / "mc_short.yaml"

BASE = {
    "name": "t", "scenario": "short_test", "runs": 3, "master_seed": 5,
    "variants": [{"controller": "pi"}, {"controller": "smc", "formulation": "paper"}],
    "variables": {"size": {"grid": [0.2, 0.4]}, "k1": {"uniform": [0.98, 1.02]},
                  "gain": {"normal": [4.0, 0.2], "clip": [3.5, 4.5]}},
    "set": {"duration_s": 120, "fault.phi": [[0, 0.0], [50, 0.0], [50, "$size"]],
            "plant_mismatch.K1": "$k1", "hrsg_controller.smc.paper.k_kg_s": "$gain"},
    "limits": [{"metric": "max_abs_err_c", "max": 1.0, "fraction": 0.99}],
}


def spec(**changes):
    raw = yaml.safe_load(yaml.safe_dump(BASE))
    raw.update(changes)
    return parse_sweep_spec(raw, "spec.yaml")


def test_example_spec_is_valid_and_small() -> None:
    s = load_sweep_spec(EXAMPLE)
    assert s.n_runs == s.n_cells * s.runs * len(s.variants) == len(expand_runs(s))
    assert validate_runs(s) >= 2 * len(s.variants)


def test_expansion_is_seeded_and_common_to_variants() -> None:
    s = spec()
    runs = expand_runs(s)
    assert runs == expand_runs(spec())                      # same spec, same numbers
    assert [r.run_id for r in runs] == list(range(s.n_runs)) and s.n_runs == 2 * 3 * 2
    by_draw: dict[tuple[int, int], list] = {}
    for r in runs:
        by_draw.setdefault((r.cell, r.draw), []).append(r)
    for pair in by_draw.values():                           # every variant runs the same draw
        assert len(pair) == 2 and pair[0].values == pair[1].values and pair[0].seed == pair[1].seed
    seeds = {r.seed for r in runs}
    assert len(seeds) == 6                                  # one per draw, all different
    assert {dict(r.values)["size"] for r in runs} == {0.2, 0.4}
    assert all(3.5 <= dict(r.values)["gain"] <= 4.5 for r in runs)
    other = expand_runs(spec(master_seed=6))
    assert [r.seed for r in other] != [r.seed for r in runs]
    assert spec_digest(spec()) == spec_digest(s) != spec_digest(spec(master_seed=6))


def test_set_items_round_trip_the_drawn_floats_exactly() -> None:
    r = expand_runs(spec())[0]
    items = dict(i.split("=", 1) for i in r.set_items)
    assert yaml.safe_load(items["plant_mismatch.K1"]) == dict(r.values)["k1"]
    assert yaml.safe_load(items["fault.phi"]) == [[0, 0.0], [50, 0.0], [50, dict(r.values)["size"]]]
    assert int(items["seed"]) == r.seed
    assert set_item("x", 0.1 + 0.2) == f"x={0.1 + 0.2!r}"


@pytest.mark.parametrize(("changes", "key"), [
    ({"bogus": 1}, "bogus"),
    ({"variables": {"size": {"uniform": [1.0, 1.0]}}}, "variables.size.uniform"),
    ({"variables": {"size": {"grid": []}}}, "variables.size.grid"),
    ({"variables": {"size": {"choice": []}}}, "variables.size.choice"),
    ({"variables": {"size": {"normal": [1, 0.1]}}}, "variables.size.clip"),
    ({"variables": {**BASE["variables"], "extra": {"grid": [1]}}}, "variables.extra"),
    ({"set": {**BASE["set"], "noise.x1_c": "$nope"}}, "set.noise.x1_c"),
    ({"variants": [{"controller": "mpc"}]}, "variants[0].controller"),
    ({"variants": []}, "variants"),
    ({"limits": [{"metric": "nope", "max": 1}]}, "limits[0].metric"),
    ({"runs": 0}, "runs"),
])
def test_structural_errors_name_the_key(changes, key) -> None:
    with pytest.raises(ConfigError) as info:
        spec(**changes)
    assert info.value.key == key and info.value.file == "spec.yaml"


@pytest.mark.parametrize(("changes", "needle"), [
    ({"variables": {**BASE["variables"], "k1": {"uniform": [0.98, 2.5]}}},
     "variables.k1 = 2.5"),
    ({"set": {**BASE["set"], "duratio_s": 120}}, "duratio_s: unknown key"),
    ({"set": {**BASE["set"], "hrsg_controller.smc.paper.kk": 1}}, "smc.paper.kk: unknown key"),
])
def test_values_are_checked_at_the_extremes_before_running(changes, needle) -> None:
    s = spec(**changes)
    with pytest.raises(ConfigError) as info:
        validate_runs(s)
    assert needle in str(info.value) and str(info.value).startswith("spec.yaml")


def test_command_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    from hrsg_bringup.commands.sweep import run

    raw = yaml.safe_load(yaml.safe_dump(BASE))
    raw["variables"]["k1"] = {"uniform": [1.02, 0.98]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(raw))
    assert run([str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "variables.k1.uniform" in err[0] and "empty range" in err[0]
    assert not (tmp_path / "o").exists()
    assert run([str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"),
                "--scheduler", "localhost"]) == 2
    assert "tcp://HOST:PORT" in capsys.readouterr().err


def test_normal_draws_respect_clip() -> None:
    s = spec(runs=50)
    gains = [dict(r.values)["gain"] for r in expand_runs(s)]
    assert min(gains) >= 3.5 and max(gains) <= 4.5 and not all(math.isclose(g, 4.0) for g in gains)
