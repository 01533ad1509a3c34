"""The single ``hrsg`` command: ``hrsg <subcommand> ...`` (``python -m hrsg_bringup.cli``).

Each subcommand lives in its own module ``hrsg_bringup.commands.<name>`` listed in
:data:`COMMAND_MODULES`, which exports:

* ``COMMAND: str`` — the subcommand name (``replay_csv`` -> ``replay-csv``),
* ``HELP: str`` — one-line help,
* ``add_arguments(parser: argparse.ArgumentParser) -> None``,
* ``main(args: argparse.Namespace) -> int`` — the exit code.

Any error raised while importing a listed module (including an ImportError of one of its own
dependencies) propagates, so a broken subcommand is never silently missing.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

#: Subcommand modules, in help order.
COMMAND_MODULES: tuple[str, ...] = (
    "hrsg_bringup.commands.sim",
    "hrsg_bringup.commands.run",
    "hrsg_bringup.commands.replay",
    "hrsg_bringup.commands.replay_csv",
    "hrsg_bringup.commands.report",
    "hrsg_bringup.commands.bench",
    "hrsg_bringup.commands.dcs_sim",
    "hrsg_bringup.commands.dcs_pki",
    "hrsg_bringup.commands.gateway",
    "hrsg_bringup.commands.sweep",
    "hrsg_bringup.commands.backfill",
    "hrsg_bringup.commands.identify",
    "hrsg_bringup.commands.diagnose",
    "hrsg_bringup.commands.view",
)

_REQUIRED = ("COMMAND", "HELP", "add_arguments", "main")


def load_command_modules(names: Sequence[str] = COMMAND_MODULES) -> list[ModuleType]:
    """Import the command modules; raises AttributeError for one that lacks an export."""
    mods: list[ModuleType] = []
    for name in names:
        mod = importlib.import_module(name)  # real errors inside the module propagate
        missing = [a for a in _REQUIRED if not hasattr(mod, a)]
        if missing:
            raise AttributeError(f"{name} does not define {', '.join(missing)}")
        mods.append(mod)
    return mods


def build_parser(modules: Sequence[ModuleType] | None = None) -> argparse.ArgumentParser:
    """The argparse parser with one subparser per available command module."""
    parser = argparse.ArgumentParser(
        prog="hrsg",
        description="hrsg-ftc: fault-tolerant HRSG superheater steam-temperature control "
                    "(SMO + PINN + one-sided SMC). Simulator results are synthetic data.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for mod in load_command_modules() if modules is None else modules:
        p = sub.add_parser(mod.COMMAND, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_command_main=mod.main)
    return parser


def command_module(argv: Sequence[str]) -> str | None:
    """The module of the subcommand ``argv`` names first (``replay-csv`` ->
    ``hrsg_bringup.commands.replay_csv``), or None (no subcommand, an option, an unknown name)."""
    if not argv or argv[0].startswith("-"):
        return None
    name = "hrsg_bringup.commands." + argv[0].replace("-", "_")
    return name if name in COMMAND_MODULES else None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hrsg`` console script; returns the exit code.

    A named subcommand loads its own module only (start-up); ``hrsg --help`` and an unknown
    name load every module, so the help and argparse's error list every command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    one = command_module(argv)
    parser = build_parser(load_command_modules((one,)) if one else None)
    args = parser.parse_args(argv)
    try:
        return int(args._command_main(args))
    except KeyboardInterrupt:
        print("hrsg: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
