"""Workspace and setup: the install space works on its own; setup fails fast and is idempotent."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Every package of src/ (a directory with a package.xml).
PACKAGES = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))
PYTHON_PACKAGES = [p for p in PACKAGES if p != "hrsg_msgs"]


def _clean_env() -> dict[str, str]:
    """An environment without our workspace variables (no src/ on PYTHONPATH)."""
    keep = {"HOME", "LANG", "TMPDIR", "ROS_DOMAIN_ID"}
    env = {k: v for k, v in os.environ.items() if k in keep}
    env["PATH"] = "/usr/bin:/bin"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def test_colcon_built_all_packages() -> None:
    assert {"hrsg_msgs", "hrsg_core", "hrsg_ros", "hrsg_bringup"} <= set(PACKAGES)
    for pkg in PACKAGES:
        assert (ROOT / "install" / pkg / "share" / pkg / "package.xml").is_file(), pkg


def test_colcon_install_space_is_importable_on_its_own() -> None:
    """Sourcing install/setup.bash alone (no src/ on the path) gives every package and messages."""
    code = (
        "import importlib\n"
        f"for name in {PYTHON_PACKAGES!r}:\n"
        "    mod = importlib.import_module(name)\n"
        "    assert '/install/' in mod.__file__, mod.__file__\n"
        "import hrsg_msgs.msg as m, hrsg_plant_sim.model as pm\n"
        "assert '/install/' in pm.__file__, pm.__file__\n"
        "assert '/install/hrsg_msgs/' in m.__file__, m.__file__\n"
        "msg = m.PlantMeasurement(x1_c=541.5)\n"
        "from rclpy.serialization import serialize_message, deserialize_message\n"
        "back = deserialize_message(serialize_message(msg), m.PlantMeasurement)\n"
        "assert back.x1_c == 541.5\n"
        "from hrsg_core.paths import config_dir\n"
        "print(config_dir())\n"
    )
    script = (f"source '{ROOT}/install/setup.bash' && "
              f"exec '{ROOT}/.venv/bin/python' -c \"$CODE\"")
    env = _clean_env()
    env["CODE"] = code
    out = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    # Without HRSG_CONFIG_DIR the config comes from the install share of hrsg_bringup.
    assert out.stdout.strip().endswith("share/hrsg_bringup/config"), out.stdout


def test_second_setup_is_a_no_op() -> None:
    out = subprocess.run(["bash", str(ROOT / "scripts" / "setup.sh")], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "venv up to date" in out.stdout
    assert "colcon workspace up to date" in out.stdout


def _toolchain(tmp_path: Path, python: str, tools: list[str]) -> subprocess.CompletedProcess[str]:
    """Run the toolchain check with a PATH holding only ``tools`` (symlinks to the real ones)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in tools:
        real = subprocess.run(["bash", "-c", f"command -v {tool}"], capture_output=True,
                              text=True).stdout.strip()
        assert real, tool
        (bindir / tool).symlink_to(real)
    return subprocess.run(["/bin/bash", str(ROOT / "scripts" / "check-toolchain.sh"), python],
                          env={"PATH": str(bindir)}, capture_output=True, text=True, timeout=60)


def test_toolchain_ok(tmp_path: Path) -> None:
    out = _toolchain(tmp_path, sys.executable, ["cmake", "g++"])
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("missing, words",
                         [("cmake", "cmake not found"), ("g++", "no C++ compiler")])
def test_toolchain_names_missing_tool(tmp_path: Path, missing: str, words: str) -> None:
    tools = [t for t in ["cmake", "g++"] if t != missing]
    out = _toolchain(tmp_path, sys.executable, tools)
    assert out.returncode != 0
    assert words in out.stderr and "apt-get install" in out.stderr


def test_toolchain_rejects_wrong_python(tmp_path: Path) -> None:
    fake = tmp_path / "python3.10"
    fake.write_text("#!/bin/bash\n"
                    'if [ "$1" = -c ]; then case "$2" in *version_info*) echo 3.10;; esac; fi\n')
    fake.chmod(0o755)
    out = _toolchain(tmp_path, str(fake), ["cmake", "g++"])
    assert out.returncode != 0
    assert "Python 3.10" in out.stderr and "3.11 is required" in out.stderr


def test_toolchain_reports_absent_python(tmp_path: Path) -> None:
    out = _toolchain(tmp_path, "python3.11-does-not-exist", ["cmake", "g++"])
    assert out.returncode != 0
    assert "Python 3.11 not found" in out.stderr


def test_incomplete_venv_is_not_reused(tmp_path: Path) -> None:
    """The venv stamp is written last; setup.sh rebuilds a venv whose stamp is missing or stale."""
    text = (ROOT / "scripts" / "setup.sh").read_text()
    stamp_write = text.index('echo "$DEPS_HASH" > "$DEPS_STAMP"')
    assert text.index("pip install -q -r requirements.in") < stamp_write
    assert text.index("rewrote build-host include paths") < stamp_write
    assert 'rm -rf "$VENV"' in text


def test_dds_stays_on_loopback_in_env_script() -> None:
    out = subprocess.run(["bash", "-c", f"unset ROS_AUTOMATIC_DISCOVERY_RANGE; . '{ROOT}/env.sh'; "
                          "echo $ROS_AUTOMATIC_DISCOVERY_RANGE"], capture_output=True, text=True)
    assert out.stdout.strip() == "LOCALHOST"
