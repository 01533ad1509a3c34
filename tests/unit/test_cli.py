"""The hrsg command's module loading (hrsg_bringup.cli) and the atomic run directory."""
from __future__ import annotations

import sys

import pytest

from hrsg_bringup import cli
from hrsg_core.rundir import atomic_run_dir


def test_missing_command_module_is_an_error() -> None:
    with pytest.raises(ModuleNotFoundError, match="no_such_command_xyz"):
        cli.load_command_modules(["hrsg_bringup.commands.no_such_command_xyz"])


def test_import_error_inside_existing_module_propagates(tmp_path, monkeypatch) -> None:
    (tmp_path / "hrsg_test_broken_cmd.py").write_text("import hrsg_no_such_dependency_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="hrsg_no_such_dependency_xyz"):
        cli.load_command_modules(["hrsg_test_broken_cmd"])
    sys.modules.pop("hrsg_test_broken_cmd", None)


def test_module_without_interface_is_an_error(tmp_path, monkeypatch) -> None:
    (tmp_path / "hrsg_test_partial_cmd.py").write_text("COMMAND = 'x'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(AttributeError, match="HELP"):
        cli.load_command_modules(["hrsg_test_partial_cmd"])
    sys.modules.pop("hrsg_test_partial_cmd", None)


def test_shipped_commands_register() -> None:
    parser = cli.build_parser()
    names = {m.COMMAND for m in cli.load_command_modules()}
    assert {"sim", "report", "bench"} <= names
    args = parser.parse_args(["sim", "--scenario", "short_test", "--controller", "smc",
                              "--out", "x"])
    assert args.command == "sim" and args.formulation == "default"


def test_atomic_run_dir_leaves_nothing_on_failure(tmp_path) -> None:
    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with atomic_run_dir(out) as tmp:
            (tmp / "metrics.json").write_text("{}")
            raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_run_dir_replaces_files_in_existing_dir(tmp_path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "keep.txt").write_text("mine")
    with atomic_run_dir(out) as tmp:
        (tmp / "metrics.json").write_text("new")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a.csv").write_text("a")
    assert (out / "metrics.json").read_text() == "new"
    assert (out / "keep.txt").read_text() == "mine"
    assert (out / "sub" / "a.csv").read_text() == "a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_named_command_loads_only_its_module_and_parses_as_the_whole_parser() -> None:
    """Every module's COMMAND is its file name with '-' for '_' (what ``main`` relies on to
    load one module), and its one-module parser takes what the full parser takes."""
    for mod in cli.load_command_modules():
        name = mod.__name__
        assert cli.command_module([mod.COMMAND, "--help"]) == name
        assert name.rsplit(".", 1)[1] == mod.COMMAND.replace("-", "_")
    assert cli.command_module([]) is None and cli.command_module(["--help"]) is None
    assert cli.command_module(["no-such-command"]) is None
    argv = ["sim", "--scenario", "short_test", "--controller", "pid", "--out", "x"]
    one = cli.build_parser(cli.load_command_modules([cli.command_module(argv)])).parse_args(argv)
    full = cli.build_parser().parse_args(argv)
    assert {k: v for k, v in vars(one).items() if k != "_command_main"} == \
        {k: v for k, v in vars(full).items() if k != "_command_main"}
