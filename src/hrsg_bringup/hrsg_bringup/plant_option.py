"""``--plant FILE|DIR``: the plant model a command (and every node it starts) uses.

:func:`apply_plant_argument` checks the file (:func:`hrsg_plant_sim.model.load_model_config`)
and sets ``$HRSG_PLANT_FILE`` (:data:`hrsg_core.paths.PLANT_FILE_ENV`) before anything is
loaded, so every ``config_path("plant.yaml")`` lookup of this process and of the node processes
it starts (they inherit the environment) reads it. A directory means its ``plant.yaml``.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hrsg_core.config import ConfigError
from hrsg_core.paths import PLANT_FILE_ENV
from hrsg_plant_sim.model import check_feasible, load_model_config

HELP = ("plant model file (e.g. the plant.yaml of hrsg identify), or a config dir holding "
        "plant.yaml, instead of config/plant.yaml")


def add_plant_argument(p: argparse.ArgumentParser) -> None:
    """Add ``--plant`` to a command's parser."""
    p.add_argument("--plant", type=Path, default=None, metavar="FILE", help=HELP)


def plant_file(arg: Path) -> Path:
    """The checked, absolute plant file of ``--plant`` (a dir means DIR/plant.yaml).

    Raises :class:`ConfigError` naming the file and the first bad key, or a model that cannot
    run at its nominal disturbances (:func:`hrsg_plant_sim.model.check_feasible`).
    """
    path = arg / "plant.yaml" if arg.is_dir() else arg
    if not path.is_file():
        raise ConfigError("--plant", str(arg), "is not a plant.yaml file or a dir holding one")
    check_feasible(load_model_config(path), path)
    return path.resolve()


def apply_plant_argument(args: argparse.Namespace, prog: str) -> int:
    """Set ``$HRSG_PLANT_FILE`` from ``args.plant``; 0, or 2 after a one-line error."""
    arg = getattr(args, "plant", None)
    if arg is None:
        return 0
    try:
        os.environ[PLANT_FILE_ENV] = str(plant_file(Path(arg)))
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0
