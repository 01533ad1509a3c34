"""hrsg_core (layer 1) imports no hrsg package above it, not even inside a function."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[2] / "src" / "hrsg_core" / "hrsg_core"


def hrsg_imports(path: Path) -> list[str]:
    """Top-level package names ``hrsg_*`` of every import statement in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [alias.name.split(".")[0] for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append(node.module.split(".")[0])
    return [name for name in found if name.startswith("hrsg_")]


@pytest.mark.parametrize("path", sorted(CORE.glob("*.py")), ids=lambda p: p.name)
def test_core_module_imports_only_hrsg_core(path: Path) -> None:
    upward = sorted({name for name in hrsg_imports(path) if name != "hrsg_core"})
    assert upward == [], f"{path.name} imports {', '.join(upward)} (layer 1 imports downward only)"


def test_the_walker_sees_a_lazy_import(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from hrsg_plant_sim.model import load_model_config\n")
    assert hrsg_imports(probe) == ["hrsg_plant_sim"]
