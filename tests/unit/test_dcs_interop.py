"""``hrsg dcs-sim`` against an OPC UA client of another implementation (node-opcua, npm; installed
by scripts/setup.sh from tests/js/opcua_client/package-lock.json), on loopback, with the PKI of
``hrsg dcs-pki init``: Basic256Sha256 SignAndEncrypt, values and units/ranges through the
standard properties, and every refusal with its StatusCode. Real processes, no mocks."""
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
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding

from hrsg_core.unece import UNECE_NAMESPACE, unit_id
from hrsg_dcs_gateway.security import CLIENT_URI
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map

ROOT = Path(__file__).resolve().parents[2]
CLIENT_DIR = ROOT / "tests" / "js" / "opcua_client"
#: The ``hrsg`` command as a user runs it (a named command loads only its own module).
HRSG = (sys.executable, "-m", "hrsg_bringup.cli")

pytestmark = pytest.mark.slow


def hrsg(*argv: str) -> list[str]:
    return [*HRSG, *argv]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pem_side(pki: Path, side: str, work: Path) -> dict[str, str]:
    """The side's certificate as PEM (node-opcua reads PEM), its key and a client PKI folder."""
    der = (pki / side / "cert.der").read_bytes()
    cert_pem = work / f"{pki.name}_{side}_cert.pem"
    cert_pem.write_bytes(x509.load_der_x509_certificate(der).public_bytes(Encoding.PEM))
    return {"cert_pem": str(cert_pem), "key_pem": str(pki / side / "key.pem"),
            "pki_dir": str(work / f"{pki.name}_{side}_node_pki")}


def credentials(path: Path) -> dict[str, str]:
    user, password = path.read_text(encoding="utf-8").splitlines()[:2]
    return {"user": user, "password": password}


def test_node_opcua_client_reads_units_and_every_refusal_has_its_status(tmp_path):
    assert shutil.which("node") and (CLIENT_DIR / "node_modules" / "node-opcua").is_dir(), \
        "node-opcua is not installed: run `make setup` (scripts/setup.sh installs tests/js/*)"
    pki, other = tmp_path / "pki", tmp_path / "other"
    for d in (pki, other):
        r = subprocess.run(hrsg("dcs-pki", "init", str(d)), capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
    tags = load_opcua_tag_map()
    port = free_port()
    url = f"opc.tcp://127.0.0.1:{port}/hrsg/"
    out = tmp_path / "dcs"
    log = (tmp_path / "dcs.log").open("w")
    dcs = subprocess.Popen(hrsg("dcs-sim", "--scenario", "short_test", "--set",
                                "duration_s=3000", "--endpoint", url, "--pki", str(pki),
                                "--out", str(out)),
                           stdout=log, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while "serving" not in (tmp_path / "dcs.log").read_text():
            assert dcs.poll() is None and time.monotonic() < deadline, \
                (tmp_path / "dcs.log").read_text()
            time.sleep(0.2)
        m, b = tags.measurements, tags.block
        analog = [m["x1_c"].node, m["d1"].node, m["d2"].node, m["u_cmd_kg_s"].node,
                  b["setpoint"].node]
        cfg = {"endpoint": url, "namespace_uri": tags.namespace_uri,
               "application_uri": CLIENT_URI,
               "server_cert_der": str(pki / "server" / "cert.der"),
               "client": pem_side(pki, "client", tmp_path),
               "untrusted": pem_side(other, "client", tmp_path),
               "gateway": credentials(pki / "client" / "credentials"),
               "readonly": credentials(pki / "client" / "readonly_credentials"),
               "analog_nodes": analog, "heartbeat_node": b["heartbeat"].node,
               "remote_out_node": b["remote_out"].node, "read_only_node": m["x1_c"].node,
               "setpoint_node": b["setpoint"].node}
        cfg_file = tmp_path / "interop.json"
        cfg_file.write_text(json.dumps(cfg))
        r = subprocess.run(["node", str(CLIENT_DIR / "interop.js"), str(cfg_file)],
                           capture_output=True, text=True, timeout=180, cwd=CLIENT_DIR)
        assert r.stdout.strip(), r.stderr[-3000:]
        res = json.loads(r.stdout.strip().splitlines()[-1])
        assert r.returncode == 0 and "fatal" not in res, (res, r.stderr[-3000:])
    finally:
        if dcs.poll() is None:
            dcs.send_signal(signal.SIGINT)
        rc = dcs.wait(60)
        log.close()

    # discovery: one secured endpoint, its UserName token encrypted with the channel's policy
    b256 = "http://opcfoundation.org/UA/SecurityPolicy#Basic256Sha256"
    assert res["endpoints"] == [{"mode": "SignAndEncrypt", "policy": b256,
                                 "user_tokens": [{"type": "UserName", "policy": b256}]}]
    # refusals, each answered at once (no 15 s wait). node-opcua itself declines a session on
    # an endpoint the server does not offer (None channel, Sign mode) after reading the
    # endpoints; the server's own StatusCodes for clients that send them anyway are tested in
    # test_dcs_security.py, as is the BadSecurityChecksFailed of the untrusted certificate.
    assert not res["none_channel_session"]["ok"]
    assert not res["mode_not_offered"]["ok"] and res["mode_not_offered"]["elapsed_s"] < 10
    assert not res["untrusted_certificate"]["ok"]
    assert "rejected by server" in res["untrusted_certificate"]["error"]
    assert res["untrusted_certificate"]["elapsed_s"] < 10
    assert not res["wrong_password"]["ok"]
    assert "BadUserAccessDenied" in res["wrong_password"]["error"]
    assert not res["unknown_user"]["ok"]
    assert "BadUserAccessDenied" in res["unknown_user"]["error"]
    rejected = list((pki / "server" / "rejected").glob("*.der"))
    assert [p.read_bytes() for p in rejected] == [(other / "client" / "cert.der").read_bytes()]
    # the gateway user: values, units and ranges through the standard properties
    g = res["gateway"]
    assert g["ok"], g
    for node in cfg["analog_nodes"]:
        assert g["values"][node]["status"] == "Good"
        assert g["type_definitions"][node] == ["AnalogItemType"]      # namespace 0
        assert g["units"][node]["namespace_uri"] == UNECE_NAMESPACE
    assert g["units"][m["x1_c"].node]["unit_id"] == unit_id("CEL") == 4408652
    assert g["units"][m["x1_c"].node]["display_name"] == "°C"
    assert g["units"][m["d1"].node]["unit_id"] == unit_id("E18")          # t/h
    assert g["units"][m["d2"].node]["unit_id"] == unit_id("KGS")
    assert g["units"][m["u_cmd_kg_s"].node]["unit_id"] == unit_id("P1")   # %
    assert g["ranges"][m["x1_c"].node] == list(m["x1_c"].range)
    assert g["ranges"][m["u_cmd_kg_s"].node] == [0.0, 100.0]
    assert 300.0 <= g["values"][m["x1_c"].node]["value"] <= 650.0
    assert g["heartbeat_data_type"] == "ns=0;i=7"                          # UInt32
    assert g["writes"] == {"remote_out": "Good", "measurement": "BadNotWritable",
                           "setpoint": "BadNotWritable"}
    # the read-only user reads; its write is refused
    ro = res["readonly"]
    assert ro["ok"] and ro["read_status"] == "Good"
    assert ro["write_remote_out"] == "BadUserAccessDenied"
    # the server's record: only the accepted write counted; stopped by SIGINT, marked so
    assert rc == 128 + signal.SIGINT
    summary = json.loads((out / "dcs_summary.json").read_text())
    assert summary["interrupted"] is True and summary["stopped_by"] == "SIGINT"
    assert summary["client_writes"] == {b["remote_out"].node: 1}
    assert summary["client_writes_refused"] == {
        b["remote_out"].node: {"BadUserAccessDenied": 1},
        m["x1_c"].node: {"BadNotWritable": 1}, b["setpoint"].node: {"BadNotWritable": 1}}
    assert (out / "dcs_trace.csv").stat().st_size > 0
    assert os.stat(pki / "server" / "users.json").st_mode & 0o077 == 0
