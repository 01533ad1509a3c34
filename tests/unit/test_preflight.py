"""hrsg_harness.preflight: everything a run needs is checked before any process starts."""
from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_harness.preflight import PreflightFiles, preflight
from hrsg_plant_sim.scenario import list_scenarios

SCENARIO = "short_test"


@pytest.fixture
def files(tmp_path: Path) -> PreflightFiles:
    """Copies of the shipped parameter files, to be broken one at a time."""
    for name in ("plant.yaml", "nodes.yaml", "graph.yaml", "safety.yaml"):
        shutil.copy(config_path(name), tmp_path / name)
    return PreflightFiles(plant=tmp_path / "plant.yaml", nodes=tmp_path / "nodes.yaml",
                          graph=tmp_path / "graph.yaml", safety=tmp_path / "safety.yaml")


def edit(path: Path, change: Callable[[dict[str, Any]], None]) -> None:
    doc = yaml.safe_load(path.read_text())
    change(doc)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def params(doc: dict[str, Any], node: str) -> dict[str, Any]:
    return doc[node]["ros__parameters"]


def expect(match: str, files: PreflightFiles, **kw: Any) -> ConfigError:
    with pytest.raises(ConfigError, match=match) as info:
        preflight(kw.pop("scenario", SCENARIO), files=files, **kw)
    return info.value


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_configuration_passes_for_every_shipped_scenario(name: str) -> None:
    result = preflight(name)
    assert result.scenario.name == name
    assert result.node_params["hrsg_controller"]["safety.safe_action"] == "fallback-pi"
    assert result.model_cfg.valve.u_max_kg_s > 0


def test_run_parameters_of_hrsg_run_pass() -> None:
    from hrsg_bringup.orchestrator import GraphRunConfig, run_parameters
    from hrsg_plant_sim.scenario import resolve_scenario

    run = run_parameters(GraphRunConfig(scenario=SCENARIO, controller="pid"),
                         resolve_scenario(SCENARIO), ["duration_s=100"], {})
    result = preflight(SCENARIO, ["duration_s=100"], run)
    assert result.scenario.n_samples == 100
    assert result.node_params["hrsg_controller"]["controller"] == "pid"


def test_missing_file(files: PreflightFiles) -> None:
    files.safety.unlink()
    err = expect("not found", files)
    assert err.file == str(files.safety)


def test_invalid_yaml(files: PreflightFiles) -> None:
    files.nodes.write_text("hrsg_observer: [unclosed\n")
    err = expect("invalid YAML", files)
    assert err.file == str(files.nodes) and err.key == "(file)"


def test_unknown_node_section_is_a_typo(files: PreflightFiles) -> None:
    edit(files.safety, lambda d: d.__setitem__("hrsg_controler", d.pop("hrsg_controller")))
    err = expect("unknown node section", files)
    assert err.key == "hrsg_controler"


def test_unknown_key(files: PreflightFiles) -> None:
    edit(files.safety,
         lambda d: params(d, "hrsg_controller")["safety"].__setitem__("safe_actoin", "hold"))
    err = expect("unknown key", files)
    assert err.key == "hrsg_controller.safety.safe_actoin" and err.file == str(files.safety)


def test_out_of_range_value_names_file_key_and_range(files: PreflightFiles) -> None:
    edit(files.nodes, lambda d: params(d, "hrsg_observer").__setitem__("lam1_c_s", -1.0))
    err = expect(r"outside the allowed range \[0\.0001, 100\.0\]", files)
    assert err.key == "hrsg_observer.lam1_c_s" and err.file == str(files.nodes)


def test_bad_choice(files: PreflightFiles) -> None:
    edit(files.safety,
         lambda d: params(d, "hrsg_controller")["safety"].__setitem__("safe_action", "panic"))
    err = expect("safe_action", files)
    assert "fallback-pi" in err.problem


def test_missing_key(files: PreflightFiles) -> None:
    edit(files.safety, lambda d: params(d, "hrsg_pinn")["safety"].pop("phi_max"))
    err = expect("missing", files)
    assert err.key == "hrsg_pinn.safety.phi_max" and err.file == str(files.safety)


def test_missing_node_section_reports_its_first_key(files: PreflightFiles) -> None:
    edit(files.nodes, lambda d: d.pop("hrsg_observer"))
    err = expect("missing", files)
    assert err.key.startswith("hrsg_observer.")


def test_wildcard_outside_graph_yaml(files: PreflightFiles) -> None:
    edit(files.safety, lambda d: d.__setitem__("/**", {"ros__parameters": {"use_sim_time": True}}))
    err = expect("graph.yaml only", files)
    assert err.key == "/**"


def test_cross_field_check_of_a_core(files: PreflightFiles) -> None:
    edit(files.nodes, lambda d: params(d, "hrsg_pinn")["default"].__setitem__("sg_window_s", 20.0))
    expect("sg_window_s", files)


def test_safe_opening_outside_the_valve_range(files: PreflightFiles) -> None:
    edit(files.safety, lambda d: params(d, "hrsg_controller")["safety"].__setitem__(
        "fixed_opening_kg_s", 9.0))
    err = expect(r"valve range \[0, 8\.0\]", files)
    assert err.key == "hrsg_controller.safety.fixed_opening_kg_s"


def test_plant_yaml_is_checked(files: PreflightFiles) -> None:
    edit(files.plant, lambda d: d["valve"].__setitem__("u_max_kg_s", -1.0))
    err = expect("u_max_kg_s", files)
    assert err.file == str(files.plant)


def test_scenario_errors(files: PreflightFiles, tmp_path: Path) -> None:
    expect("no scenario named", files, scenario="no_such_scenario")
    expect("dt_s", files, scenario_overrides=["dt_s=-1"])
    bad = tmp_path / "hot.yaml"
    raw = yaml.safe_load(config_path("scenarios/short_test.yaml").read_text())
    raw["disturbances"] = {"d2": {"scale": 0.0}}            # d2 = 0: outside [0.1, 1000]
    bad.write_text(yaml.safe_dump(raw))
    err = expect("resulting signal", files, scenario=str(bad))
    assert err.key == "disturbances.d2"


def test_scenario_dt_outside_the_validated_range(files: PreflightFiles) -> None:
    for node in ("hrsg_observer", "hrsg_pinn", "hrsg_controller", "hrsg_plant_sim"):
        edit(files.safety, lambda d, n=node: params(d, n)["validation"].__setitem__("dt_max_s",
                                                                                    0.5))
    err = expect("every sample would be rejected", files)
    assert err.key.endswith("validation.dt_min_s")


def test_run_parameters_are_checked(files: PreflightFiles) -> None:
    run = {"hrsg_controller": {"ros__parameters": {"controller": "bang-bang"}}}
    err = expect("controller", files, run_params=run)
    assert err.file == "(run parameters)"
    run = {"hrsg_pinn": {"ros__parameters": {"safety": {"phi_max": 3.0}}}}
    err = expect(r"\[0\.0, 1\.0\]", files, run_params=run)
    assert err.key == "hrsg_pinn.safety.phi_max"
    run = {"hrsg_plant_sim": {"ros__parameters": {"scenario_overrides": "duration_s=5"}}}
    expect("list of strings", files, run_params=run)


def test_noise_free_scenario_with_frozen_check_warns(files: PreflightFiles) -> None:
    result = preflight(SCENARIO, ["noise.x1_c=0"], files=files)
    assert len(result.warnings) == 4 and all("frozen_samples" in w for w in result.warnings)
    for node in ("hrsg_observer", "hrsg_pinn", "hrsg_controller", "hrsg_plant_sim"):
        edit(files.safety,
             lambda d, n=node: params(d, n)["validation"].__setitem__("frozen_samples", 0))
    assert preflight(SCENARIO, ["noise.x1_c=0"], files=files).warnings == []


def test_module_entry_point(capsys) -> None:
    from hrsg_harness.preflight import _main

    assert _main([SCENARIO]) == 0
    assert "preflight: ok" in capsys.readouterr().out
    assert _main(["no_such_scenario"]) == 2
    assert "configuration error" in capsys.readouterr().err


def test_hostile_content_only_raises_config_error(files: PreflightFiles, tmp_path: Path) -> None:
    edit(files.safety, lambda d: params(d, "hrsg_controller")["safety"].__setitem__(
        "hold_timeout_s", 10 ** 400))
    err = expect(r"must be a float in \[0\.0, 86400\.0\]", files)
    assert err.key == "hrsg_controller.safety.hold_timeout_s"
    shutil.copy(config_path("safety.yaml"), files.safety)
    bad = tmp_path / "bytes.yaml"
    bad.write_bytes(b"name: \x80\xff\n")
    err = expect("(not found|unreadable|invalid)", files, scenario=str(bad))
    assert err.file == str(bad)
    files.graph.write_bytes(b"\xff\xfe")
    expect("unreadable", files)


def test_diagnosis_run_parameters_pass_and_are_checked(capsys: pytest.CaptureFixture) -> None:
    """``hrsg run --diagnosis``: the diagnosis node's section (shell parameters + a ``--set
    hrsg_diagnosis.*`` item over config/diagnosis.yaml) is checked before anything starts."""
    from hrsg_bringup.commands import run as cmd_run
    from hrsg_bringup.orchestrator import GraphRunConfig, run_parameters
    from hrsg_plant_sim.scenario import resolve_scenario

    cfg = GraphRunConfig(scenario=SCENARIO, diagnosis=True)
    run = run_parameters(cfg, resolve_scenario(SCENARIO), [], {})
    result = preflight(SCENARIO, [], run)
    assert result.node_params["hrsg_diagnosis"]["publish_every_sample"] is True
    assert result.node_params["hrsg_diagnosis"]["isolation.phi_warn"] == 0.1
    assert result.node_params["hrsg_observer"]["diagnosis_leak"] is True
    bad = run_parameters(cfg, resolve_scenario(SCENARIO), [],
                         {"hrsg_diagnosis": {"isolation.phi_warn": 5.0}})
    with pytest.raises(ConfigError, match=r"\[0\.0, 1\.0\]") as info:
        preflight(SCENARIO, [], bad)
    assert info.value.key == "hrsg_diagnosis.isolation.phi_warn"
    assert cmd_run.run(["--scenario", SCENARIO, "--diagnosis", "--set",
                        "hrsg_diagnosis.isolation.phi_warn=5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hrsg_diagnosis.isolation.phi_warn" in err[0]
