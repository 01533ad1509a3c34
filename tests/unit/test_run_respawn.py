"""Respawn is on by default in a realtime run; --no-respawn turns it off; lockstep never does."""
from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from hrsg_bringup.commands import run as cmd_run
from hrsg_core.config import ConfigError
from hrsg_harness.preflight import RESPAWNABLE


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    cmd_run.add_arguments(p)
    return p.parse_args(["--scenario", "short_test", "--controller", "smc", *argv])


def test_realtime_respawns_every_node_by_default() -> None:
    assert cmd_run.respawn_nodes(_args("--mode", "realtime")) == tuple(RESPAWNABLE)


def test_no_respawn_and_lockstep_respawn_nothing() -> None:
    assert cmd_run.respawn_nodes(_args("--mode", "realtime", "--no-respawn")) == ()
    assert cmd_run.respawn_nodes(_args("--mode", "lockstep")) == ()


def test_explicit_list_is_kept() -> None:
    got = cmd_run.respawn_nodes(_args("--mode", "realtime", "--respawn", "hrsg_pinn"))
    assert got == ("hrsg_pinn",)


def test_both_options_are_refused() -> None:
    with pytest.raises(ConfigError, match="--no-respawn"):
        cmd_run.respawn_nodes(_args("--mode", "realtime", "--respawn", "all", "--no-respawn"))


def test_both_options_exit_2_before_anything_starts() -> None:
    out = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "run", "--scenario",
                          "short_test", "--controller", "smc", "--mode", "realtime",
                          "--respawn", "all", "--no-respawn"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "--no-respawn" in out.stderr
