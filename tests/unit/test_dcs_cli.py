"""``hrsg dcs-pki`` and ``hrsg dcs-sim`` on bad and edge inputs (issue 26): one line, exit 2,
nothing written, before anything runs; secrets 0600; a port in use without a traceback; SIGINT
gives a non-zero exit and a summary marked interrupted; strict JSON. Real processes on
loopback."""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrsg_bringup.cli import build_parser
from hrsg_bringup.commands import dcs_pki, dcs_sim
from hrsg_virtual_dcs.security import load_users

#: The ``hrsg`` command as a user runs it (a named command loads only its own module).
HRSG = (sys.executable, "-m", "hrsg_bringup.cli")


def hrsg(*argv: str) -> list[str]:
    return [*HRSG, *argv]


def run_main(module, argv: list[str], capsys) -> tuple[int, list[str]]:
    args = build_parser([module]).parse_args(argv)
    rc = module.main(args)
    err = capsys.readouterr().err
    return rc, [line for line in err.splitlines() if line.strip()]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pki") / "pki"
    assert dcs_pki.main(build_parser([dcs_pki]).parse_args(["dcs-pki", "init", str(root)])) == 0
    return root


def test_pki_secrets_are_0600_and_users_have_roles(pki):
    for rel in ("server/users.json", "server/key.pem", "client/key.pem", "client/credentials",
                "client/readonly_credentials"):
        assert os.stat(pki / rel).st_mode & 0o777 == 0o600, rel
    users = load_users(pki / "server" / "users.json")
    assert {u: r["role"] for u, r in users.items()} == {"hrsg-gateway": "gateway",
                                                        "hrsg-viewer": "read-only"}
    assert len((pki / "client" / "credentials").read_text().splitlines()) == 2


@pytest.mark.parametrize("user", ["a\nb", "", " ", "name with space", "x" * 65])
def test_pki_bad_user_name_is_refused_and_nothing_written(tmp_path, capsys, user):
    d = tmp_path / "pki"
    rc, err = run_main(dcs_pki, ["dcs-pki", "init", str(d), "--user", user], capsys)
    assert rc == 2 and len(err) == 1 and "--user" in err[0]
    assert not d.exists()


def test_pki_dir_a_file_or_unwritable_is_one_line(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    for d in (f, f / "sub", Path("/proc/hrsg-no-such/pki")):
        rc, err = run_main(dcs_pki, ["dcs-pki", "init", str(d)], capsys)
        assert rc == 2 and len(err) == 1 and str(d) in err[0], (d, err)
    assert f.read_text() == "x"


def sim_args(*extra: str) -> list[str]:
    return ["dcs-sim", "--scenario", "short_test", "--insecure", *extra]


@pytest.mark.parametrize("endpoint", ["opc.tcp://127.0.0.1:99999/hrsg/",
                                      "opc.tcp://127.0.0.1:0/hrsg/",
                                      "opc.tcp://127.0.0.1:-1/hrsg/"])
def test_sim_port_out_of_range_is_one_line(capsys, endpoint):
    rc, err = run_main(dcs_sim, sim_args("--endpoint", endpoint), capsys)
    assert rc == 2 and len(err) == 1 and "--endpoint" in err[0]


def test_sim_out_a_file_or_unwritable_is_refused_before_the_run(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep")
    for out in (f, f / "sub", Path("/proc/hrsg-no-such/out")):
        t0 = time.monotonic()
        rc, err = run_main(dcs_sim, sim_args("--out", str(out), "--endpoint",
                                             f"opc.tcp://127.0.0.1:{free_port()}/x/"), capsys)
        assert rc == 2 and len(err) == 1 and "--out" in err[0], err
        assert time.monotonic() - t0 < 10.0          # nothing ran
    assert f.read_text() == "keep"


@pytest.mark.parametrize("t_s", ["-5", "100", "250"])
def test_sim_script_time_outside_the_scenario_is_refused(tmp_path, capsys, t_s):
    script = tmp_path / "ops.yaml"
    script.write_text(f"- {{t_s: {t_s}, permissive: true}}\n")
    rc, err = run_main(dcs_sim, sim_args("--set", "duration_s=100", "--script", str(script)),
                       capsys)
    assert rc == 2 and len(err) == 1 and "[0].t_s" in err[0] and str(script) in err[0]


def test_sim_bad_users_file_is_refused_before_start(pki, tmp_path, capsys):
    bad = tmp_path / "pki"
    shutil.copytree(pki, bad)
    users = json.loads((bad / "server" / "users.json").read_text())
    users["hrsg-gateway"]["role"] = "admin"
    (bad / "server" / "users.json").write_text(json.dumps(users))
    rc, err = run_main(dcs_sim, ["dcs-sim", "--scenario", "short_test", "--pki", str(bad)],
                       capsys)
    assert rc == 2 and len(err) == 1 and "hrsg-gateway.role" in err[0] and "read-only" in err[0]


def test_sim_tag_map_is_read_from_the_file_given(tmp_path, capsys):
    from hrsg_core.paths import config_path

    site = tmp_path / "site_map.yaml"
    site.write_text(config_path("dcs_opcua.yaml").read_text().replace(
        'unit: degC\n    description: final superheater', 'unit: bar\n    description: final '
        'superheater'))
    rc, err = run_main(dcs_sim, sim_args("--tag-map", str(site)), capsys)
    assert rc == 2 and len(err) == 1 and str(site) in err[0] and "TI-501.unit" in err[0]


@pytest.mark.parametrize("item", ["heartbeat=Float", "heartbeat", "nope=Int32", "mode=Int32"])
def test_sim_bad_data_type_is_refused(capsys, item):
    rc, err = run_main(dcs_sim, sim_args("--data-type", item), capsys)
    assert rc == 2 and len(err) == 1 and "--data-type" in err[0]


@pytest.mark.slow
def test_sim_port_in_use_is_one_line_without_traceback(pki):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        url = f"opc.tcp://127.0.0.1:{s.getsockname()[1]}/hrsg/"
        r = subprocess.run(hrsg("dcs-sim", "--scenario", "short_test", "--pki", str(pki),
                                "--endpoint", url), capture_output=True, text=True, timeout=120)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "cannot serve" in lines[0] and "in use" in lines[0]


@pytest.mark.slow
def test_sim_summary_is_strict_json(tmp_path):
    out = tmp_path / "dcs"
    r = subprocess.run(hrsg("dcs-sim", "--scenario", "short_test", "--insecure", "--set",
                            "duration_s=5", "--set", "warmup_s=1", "--rate", "1000",
                            "--endpoint", f"opc.tcp://127.0.0.1:{free_port()}/hrsg/",
                            "--out", str(out)), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr

    def no_nan(name: str) -> None:
        raise AssertionError(f"{name} in dcs_summary.json")
    doc = json.loads((out / "dcs_summary.json").read_text(), parse_constant=no_nan)
    assert doc["interrupted"] is False and doc["samples"] >= 5
    assert doc["client_writes"] == {} and doc["client_writes_refused"] == {}


@pytest.mark.slow
def test_sim_sigint_exits_non_zero_with_the_summary_marked_interrupted(tmp_path):
    out, log = tmp_path / "dcs", tmp_path / "dcs.log"
    with log.open("w") as f:
        p = subprocess.Popen(hrsg("dcs-sim", "--scenario", "short_test", "--insecure", "--set",
                                  "duration_s=3000", "--endpoint",
                                  f"opc.tcp://127.0.0.1:{free_port()}/hrsg/", "--out", str(out)),
                             stdout=f, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "serving" not in log.read_text():
            assert p.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        time.sleep(2.5)                               # a few DCS cycles
        p.send_signal(signal.SIGINT)
        rc = p.wait(60)
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 128 + signal.SIGINT, log.read_text()
    doc = json.loads((out / "dcs_summary.json").read_text())
    assert doc["interrupted"] is True and doc["stopped_by"] == "SIGINT"
    rows = (out / "dcs_trace.csv").read_text().splitlines()
    assert len(rows) == doc["samples"] + 2 and doc["samples"] >= 2     # comment + header
    assert "interrupted by SIGINT" in log.read_text() and "Traceback" not in log.read_text()


def test_summary_without_samples_after_warm_up_has_null_not_nan():
    from hrsg_core.metrics import json_safe
    from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
    from hrsg_virtual_dcs.dcs import VirtualDcs

    dcs = VirtualDcs(load_scenario(resolve_scenario("short_test"), ["duration_s=5", "warmup_s=1"]))
    doc = json_safe({**dcs.summary(warmup_s=1e9), "x": [float("nan")]})
    assert doc["within_1c_pct"] is None and doc["x"] == [None]
    json.dumps(doc, allow_nan=False)
