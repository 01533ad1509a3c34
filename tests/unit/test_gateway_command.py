"""``hrsg gateway`` refuses a bad ``--plant`` file and a ROS domain in use with one line (exit 2),
before it claims a domain or starts a process."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hrsg_bringup.cli import build_parser
from hrsg_bringup.commands import gateway as gateway_cmd
from hrsg_core.paths import PLANT_FILE_ENV, config_path
from hrsg_ros import isolation
from hrsg_ros.procs import DomainLease

ENDPOINT = "opc.tcp://127.0.0.1:1/hrsg/"


def _args(*extra: str):
    return build_parser([gateway_cmd]).parse_args(
        ["gateway", "--endpoint", ENDPOINT, "--insecure", *extra])


def _no_claim(*args: object, **kwargs: object) -> None:
    raise AssertionError("claim_domain called: a bad argument must be refused before")


def test_bad_plant_file_is_refused_before_anything_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv(PLANT_FILE_ENV, raising=False)
    monkeypatch.setattr(isolation, "claim_domain", _no_claim)
    bad = tmp_path / "plant.yaml"
    bad.write_text(config_path("plant.yaml").read_text().replace("K1: 284.0", "K1: -1.0"))
    assert gateway_cmd.main(_args("--plant", str(bad))) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrsg gateway: error:") and "model.K1" in err
    assert err.count("\n") == 1
    assert PLANT_FILE_ENV not in os.environ
    assert gateway_cmd.main(_args("--plant", str(tmp_path / "nope"))) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrsg gateway: error: --plant:") and err.count("\n") == 1


def test_bad_domain_id_is_refused_before_anything_starts(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(isolation, "claim_domain", _no_claim)
    assert gateway_cmd.main(_args("--domain-id", "300")) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrsg gateway: error: --domain-id: 300:") and err.count("\n") == 1


def test_domain_held_by_another_hrsg_run_is_refused(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    with DomainLease.acquire() as free:
        domain = free.domain_id
    code = ("import sys; from hrsg_ros.procs import DomainLease; "
            f"lease = DomainLease.claim({domain}, share=False); "
            "print(lease.how, flush=True); sys.stdin.read()")
    other = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout is not None and other.stdout.readline().strip() == "leased"
        assert gateway_cmd.main(_args("--domain-id", str(domain))) == 2
    finally:
        assert other.stdin is not None
        other.stdin.close()
        other.wait(timeout=30.0)
    err = capsys.readouterr().err
    assert err.startswith(f"hrsg gateway: error: ROS_DOMAIN_ID: {domain}: another hrsg run "
                          "holds it") and f"pid {other.pid}" in err
    assert err.count("\n") == 1
    assert "--share-domain" not in err and "--domain-id N" in err


def test_respawned_pinn_and_diagnosis_get_a_checkpoint_in_the_run_directory(tmp_path) -> None:
    """hrsg run / hrsg gateway: each respawned node that resumes from a checkpoint gets a file
    in the run's temporary directory, unless the user named one; others are left alone."""
    from hrsg_core import names
    from hrsg_ros.session import add_checkpoints

    doc = {names.NODE_PINN: {"ros__parameters": {"timing_mode": "realtime"}},
           names.NODE_DIAGNOSIS: {"ros__parameters": {"checkpoint_path": "/keep/me.pkl"}},
           names.NODE_OBSERVER: {"ros__parameters": {}}}
    add_checkpoints(doc, [names.NODE_PINN, names.NODE_DIAGNOSIS, names.NODE_OBSERVER],
                    tmp_path)
    assert doc[names.NODE_PINN]["ros__parameters"]["safety.checkpoint_path"] == \
        str(tmp_path / "pinn_checkpoint.pt")
    assert doc[names.NODE_DIAGNOSIS]["ros__parameters"]["checkpoint_path"] == "/keep/me.pkl"
    assert doc[names.NODE_OBSERVER]["ros__parameters"] == {}
    no_diagnosis = {names.NODE_PINN: {"ros__parameters": {}}}
    add_checkpoints(no_diagnosis, [names.NODE_DIAGNOSIS], tmp_path)
    assert no_diagnosis == {names.NODE_PINN: {"ros__parameters": {}}}
