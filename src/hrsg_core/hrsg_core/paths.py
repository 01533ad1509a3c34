"""Where the workspace's config/ directory is (one lookup for every package).

Order: ``$HRSG_CONFIG_DIR`` (set by env.sh), the colcon install share of hrsg_bringup
(``share/hrsg_bringup/config``, for a ROS apt + colcon user), then the source tree's config/.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

try:
    from ament_index_python.packages import get_package_share_directory
    _share_directory: Callable[[str], str] | None = get_package_share_directory
except ImportError:  # a source tree without the ROS wheels
    _share_directory = None


def config_dir() -> Path:
    env = os.environ.get("HRSG_CONFIG_DIR")
    if env:
        return Path(env)
    if _share_directory is not None:
        try:
            share = Path(_share_directory("hrsg_bringup")) / "config"
            if share.is_dir():
                return share
        except Exception:  # hrsg_bringup not installed with colcon
            pass
    return Path(__file__).resolve().parents[3] / "config"


#: Names a plant model file used instead of config/plant.yaml (``--plant FILE`` of the hrsg
#: commands sets it before anything is loaded; node processes inherit it).
PLANT_FILE_ENV = "HRSG_PLANT_FILE"


def config_path(name: str) -> Path:
    """Path of a file under config/ (e.g. ``plant.yaml``, ``scenarios/healthy.yaml``);
    ``plant.yaml`` is ``$HRSG_PLANT_FILE`` when that is set."""
    if name == "plant.yaml" and os.environ.get(PLANT_FILE_ENV):
        return Path(os.environ[PLANT_FILE_ENV])
    return config_dir() / name
