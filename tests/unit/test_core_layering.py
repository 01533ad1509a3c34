"""The layer table of docs/architecture.md, checked on every import (also inside a function).

Every package imports only from its own layer or below; sideways imports happen only in
layer 3, between the pairs listed (a ROS-free module one package takes from another); no other
layer has two packages that import each other (in particular none of layer 5); ``hrsg_core``
imports no other hrsg package and ``hrsg_bags`` no rclpy.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

#: Package -> layer (docs/architecture.md).
LAYERS: dict[str, int] = {
    "hrsg_msgs": 0,
    "hrsg_core": 1,
    "hrsg_ros": 2, "hrsg_bags": 2,
    "hrsg_plant_sim": 3, "hrsg_observer": 3, "hrsg_pinn": 3, "hrsg_controller": 3,
    "hrsg_recorder": 3, "hrsg_historian": 3, "hrsg_dcs_gateway": 3, "hrsg_diagnosis": 3,
    "hrsg_harness": 4, "hrsg_virtual_dcs": 4, "hrsg_live": 4,
    "hrsg_replay": 5, "hrsg_identify": 5,
    "hrsg_sweep": 6,
    "hrsg_bringup": 7,
}

#: The sideways imports of layer 3: importer -> the peers it reads a ROS-free module of.
LAYER3_SIDEWAYS: dict[str, set[str]] = {
    "hrsg_observer": {"hrsg_plant_sim"},
    "hrsg_pinn": {"hrsg_plant_sim"},
    "hrsg_controller": {"hrsg_plant_sim", "hrsg_diagnosis"},
    "hrsg_diagnosis": {"hrsg_plant_sim", "hrsg_pinn"},
    "hrsg_dcs_gateway": {"hrsg_plant_sim", "hrsg_diagnosis"},
    "hrsg_historian": {"hrsg_plant_sim"},
}


def imported_packages(path: Path) -> list[str]:
    """Top-level package names of every import statement in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [alias.name.split(".")[0] for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append(node.module.split(".")[0])
    return found


def hrsg_imports(path: Path) -> list[str]:
    """Top-level package names ``hrsg_*`` of every import statement in ``path``."""
    return [name for name in imported_packages(path) if name.startswith("hrsg_")]


def package_imports(package: str) -> dict[str, set[str]]:
    """Each other hrsg package ``package`` imports -> the files that import it."""
    out: dict[str, set[str]] = {}
    for path in sorted((SRC / package / package).rglob("*.py")):
        for name in hrsg_imports(path):
            if name != package:
                out.setdefault(name, set()).add(path.name)
    return out


def test_every_package_of_src_has_a_layer() -> None:
    packages = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
    assert sorted(LAYERS) == packages


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_package_imports_only_downward(package: str) -> None:
    upward = {name: files for name, files in package_imports(package).items()
              if LAYERS.get(name, -1) > LAYERS[package]}
    assert upward == {}, f"{package} (layer {LAYERS[package]}) imports upward: {upward}"


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_no_sideways_import_but_the_listed_ones(package: str) -> None:
    sideways = {name for name in package_imports(package)
                if LAYERS.get(name) == LAYERS[package]}
    allowed = LAYER3_SIDEWAYS.get(package, set())
    assert sideways <= allowed, (f"{package} (layer {LAYERS[package]}) imports its peers "
                                 f"{sorted(sideways - allowed)}")


def test_no_layer_5_package_imports_another() -> None:
    layer5 = sorted(p for p, layer in LAYERS.items() if layer == 5)
    found = {p: sorted(set(package_imports(p)) & set(layer5)) for p in layer5}
    assert all(not v for v in found.values()), found


@pytest.mark.parametrize("path", sorted((SRC / "hrsg_core" / "hrsg_core").glob("*.py")),
                         ids=lambda p: p.name)
def test_core_module_imports_only_hrsg_core(path: Path) -> None:
    upward = sorted({name for name in hrsg_imports(path) if name != "hrsg_core"})
    assert upward == [], f"{path.name} imports {', '.join(upward)} (layer 1 imports downward only)"


@pytest.mark.parametrize("path", sorted((SRC / "hrsg_bags" / "hrsg_bags").glob("*.py")),
                         ids=lambda p: p.name)
def test_bags_module_imports_no_rclpy(path: Path) -> None:
    ros = sorted({name for name in imported_packages(path)
                  if name in ("rclpy", "hrsg_ros", "hrsg_msgs")})
    assert ros == [], f"hrsg_bags/{path.name} imports {', '.join(ros)} (hrsg_bags is pure I/O)"


def test_the_walker_sees_a_lazy_import(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from hrsg_plant_sim.model import load_model_config\n")
    assert hrsg_imports(probe) == ["hrsg_plant_sim"]


def test_the_sideways_check_sees_a_layer_5_peer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                ) -> None:
    pkg = tmp_path / "hrsg_identify" / "hrsg_identify"
    pkg.mkdir(parents=True)
    (pkg / "x.py").write_text("from hrsg_replay.plan import ReplayConfig\n")
    monkeypatch.setitem(globals(), "SRC", tmp_path)
    with pytest.raises(AssertionError, match="hrsg_replay"):
        test_no_sideways_import_but_the_listed_ones("hrsg_identify")
