"""One path for configuration: an in-process run's node parameters (file + ``--set``) are checked
once against their declaration and built; errors name the source (file or ``--set``) and key."""
from __future__ import annotations

import subprocess
import sys

import pytest

from hrsg_controller.factory import PARAMETER_SPECS as CONTROLLER_SPECS
from hrsg_controller.factory import ControllerConfig, make_controller
from hrsg_core import schema
from hrsg_core.config import ConfigError
from hrsg_core.params import split_set_items
from hrsg_harness.closed_loop import ClosedLoop
from hrsg_harness.run_inputs import NODE_SECTIONS, NodeConfigs, resolve_run_inputs
from hrsg_observer.smo import PARAMETER_SPECS as SMO_SPECS
from hrsg_pinn.config import PARAMETER_SPECS as PINN_SPECS
from hrsg_plant_sim.model import load_model_config

SCENARIO = "short_test"


def test_set_items_reach_the_built_configs() -> None:
    _, cfgs = resolve_run_inputs(SCENARIO, ["hrsg_controller.smc.default.k_kg_s=3",
                                            "hrsg_pinn.default.lr=0.02", "seed=3"])
    assert isinstance(cfgs, NodeConfigs) and isinstance(cfgs.controller, ControllerConfig)
    assert cfgs.controller.smc.default.k_kg_s == 3.0
    assert isinstance(cfgs.controller.smc.default.k_kg_s, float)     # int widened once
    assert cfgs.pinn.default.lr == 0.02


@pytest.mark.parametrize(("item", "key", "words"), [
    ("hrsg_controller.smc.default.k_kg_s=5000", "hrsg_controller.smc.default.k_kg_s",
     "outside the allowed range [0.0, 1000.0]"),
    ("hrsg_pinn.default.lr=-1", "hrsg_pinn.default.lr", "[0.0, 10.0]"),
    ("hrsg_observer.lam1_c_s=fast", "hrsg_observer.lam1_c_s", "must be a float"),
    ("hrsg_controller.smc.default.kk=1", "hrsg_controller.smc.default.kk", "unknown key"),
    ("hrsg_controller.smc.default=1", "hrsg_controller.smc.default", "must be a mapping"),
])
def test_a_bad_set_item_is_one_error_naming_set_and_the_key(item: str, key: str,
                                                            words: str) -> None:
    with pytest.raises(ConfigError) as info:
        resolve_run_inputs(SCENARIO, [item])
    assert info.value.file == "--set" and info.value.key == key
    assert words in info.value.problem and "\n" not in str(info.value)


def test_a_bad_file_value_names_the_file(tmp_path) -> None:
    from hrsg_core.paths import config_path

    text = config_path("nodes.yaml").read_text()
    bad = tmp_path / "nodes.yaml"
    bad.write_text(text.replace("ki_kg_s2_per_c:", "ki_kg_s2_per_c: 1000.0 #", 1))
    with pytest.raises(ConfigError) as info:
        resolve_run_inputs(SCENARIO, [], bad)
    assert info.value.file == str(bad)
    assert info.value.key == "hrsg_controller.smc.default.ki_kg_s2_per_c"


def test_each_node_section_is_checked_exactly_once(monkeypatch) -> None:
    """resolve_run_inputs + ClosedLoop (the path of hrsg sim and of a sweep run) validate each
    node's table once; the harness and the factory take the built configs."""
    calls: dict[str, int] = {}
    tables = {id(CONTROLLER_SPECS): "controller", id(PINN_SPECS): "pinn", id(SMO_SPECS): "smo"}
    real = schema.validate

    def counting(table, *args, **kwargs):   # noqa: ANN001, ANN002, ANN003, ANN202
        name = tables.get(id(table))
        if name is not None:
            calls[name] = calls.get(name, 0) + 1
        return real(table, *args, **kwargs)

    monkeypatch.setattr(schema, "validate", counting)
    sc, cfgs = resolve_run_inputs(SCENARIO, ["hrsg_controller.smc.default.k_kg_s=3"])
    ClosedLoop(sc, "smc", "default", model_cfg=load_model_config(), node_params=cfgs)
    assert calls == {"controller": 1, "pinn": 1, "smo": 1}


def test_make_controller_takes_the_built_config_as_it_is() -> None:
    _, cfgs = resolve_run_inputs(SCENARIO, ["hrsg_controller.smc.default.k_kg_s=3"])
    ctrl = make_controller("smc", "default", cfgs.controller, load_model_config())
    assert ctrl.default is cfgs.controller.smc.default    # type: ignore[attr-defined]


def test_split_set_items_only_parses() -> None:
    scen, nodes = split_set_items(["seed=3", "hrsg_pinn.default.lr=0.5", "nope.k=1"],
                                  NODE_SECTIONS)
    assert scen == ["seed=3", "nope.k=1"] and nodes == {"hrsg_pinn": {"default.lr": 0.5}}
    with pytest.raises(ConfigError) as info:
        split_set_items(["hrsg_controller.smc.default.k_kg_s=[1"], NODE_SECTIONS)
    assert info.value.file == "--set" and "not valid YAML" in info.value.problem


def test_overrides_name_their_own_file() -> None:
    specs = (schema.ParamSpec("a.k", "gain", float, 0.0, 1.0),
             schema.ParamSpec("a.j", "gain", float, 0.0, 1.0))
    base = {"a": {"k": 0.5, "j": 0.5}}
    assert schema.validate(specs, base, "f.yaml", "n", overrides={"a.k": 1}) == {
        "a.k": 1.0, "a.j": 0.5}
    with pytest.raises(ConfigError) as info:
        schema.validate(specs, base, "f.yaml", "n", overrides={"a.k": 2}, overrides_file="--set")
    assert (info.value.file, info.value.key) == ("--set", "n.a.k")
    with pytest.raises(ConfigError) as info:
        schema.validate(specs, {"a": {"k": 2, "j": 0.5}}, "f.yaml", "n",
                        overrides={"a.j": 0.1}, overrides_file="--set")
    assert (info.value.file, info.value.key) == ("f.yaml", "n.a.k")


def test_hrsg_sim_does_not_import_hrsg_sweep() -> None:
    code = ("import sys, hrsg_bringup.commands.sim; "
            "print(sorted(m for m in sys.modules if m.startswith('hrsg_sweep')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
