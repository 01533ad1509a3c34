"""``hrsg gateway`` against an OPC UA server of another implementation than asyncua: node-opcua
(tests/js/opcua_server/, installed by scripts/setup.sh from its committed lock file), secured
Basic256Sha256 SignAndEncrypt with the PKI of ``hrsg dcs-pki init``, on loopback. Synthetic
values (the virtual DCS's plant at its first sample, with a small jitter).

Shadow: reads flow (the estimates written back are plausible), only advisory tags are written.
Active with an Int32 heartbeat: typed writes, the DCS reports REMOTE, the gateway follows.
Active with a read-only heartbeat: the refused write ends the run in one line (exit 2), never
``following``; the same when the writes are accepted but the block stays LOCAL. Refusals
before any node starts: a unit the map does not expect, an untrusted gateway certificate, a
pinned certificate of another server.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from hrsg_core import units
from hrsg_dcs_gateway.bridge import INT_ADVISORY_KEYS
from hrsg_dcs_gateway.security import Pki
from hrsg_dcs_gateway.tagmap import ACTIVE_WRITE_KEYS, OpcUaTagMap, load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs
from hrsg_virtual_dcs.pki import init_pki

pytestmark = pytest.mark.slow

JS_DIR = Path(__file__).resolve().parents[1] / "js" / "opcua_server"
RUNNER = ("import sys, importlib; from hrsg_bringup.cli import build_parser; "
          "cmd = sys.argv[1]; m = importlib.import_module('hrsg_bringup.commands.' + "
          "cmd.replace('-', '_')); a = build_parser([m]).parse_args(sys.argv[1:]); "
          "sys.exit(a._command_main(a))")
RATE = 10.0
SCENARIO = "short_test"


def _node_modules() -> Path:
    path = JS_DIR / "node_modules" / "node-opcua"
    if not path.exists():
        pytest.fail(f"{path} missing: run `make setup` (scripts/setup.sh installs tests/js/*)")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def node_spec(tags: OpcUaTagMap, *, heartbeat_type: str = "UInt32",
              read_only: tuple[str, ...] = (), units_of: dict[str, tuple[str, str]] | None = None
              ) -> list[dict]:
    """The server's variables: every tag of the map, typed and valued as a DCS would (the
    virtual DCS's plant at its first sample, in the tag's unit), permissive on."""
    dcs = VirtualDcs(load_scenario(resolve_scenario(SCENARIO)), permissive=True)
    m = dcs.meas
    ours = {"x1_c": m.x1_c, **{f"d{i}": v for i, v in enumerate(m.d.as_tuple(), start=1)},
            "u_cmd_kg_s": m.u_cmd_kg_s, "valve_pos_kg_s": m.valve_pos_kg_s,
            "pid_output": dcs.pid_out_kg_s, "setpoint": dcs.setpoint_c(),
            "remote_out": m.u_cmd_kg_s}
    nodes = []
    keyed = ([(s.signal, s) for s in tags.measurements.values()]
             + list(tags.block.items()) + list(tags.advisory.items()))
    for key, spec in keyed:
        type_name = {"mode": "String", "permissive": "Boolean",
                     "heartbeat": heartbeat_type}.get(key)
        type_name = type_name or ("Int32" if key in INT_ADVISORY_KEYS else "Double")
        value: object = {"mode": "LOCAL", "permissive": True}.get(key, 0)
        if key in ours:
            value = spec.from_ours(ours[key])
        elif type_name == "Double":
            value = 0.0
        unit = None
        if spec.unit:
            code, name = (units_of or {}).get(spec.node) or (units.unece_code(spec.unit) or "",
                                                              spec.unit)
            unit = {"code": code, "name": name}
        rng = spec.range_in_unit()
        writable = (key in ACTIVE_WRITE_KEYS or key in tags.advisory) and spec.node not in read_only
        # a live reading jitters (a bit-identical one is rejected as frozen by the validators)
        noise = 1e-4 * (rng[1] - rng[0]) if rng and key in tags.measurements else 0.0
        nodes.append({"node": spec.node, "key": key, "type": type_name, "value": value,
                      "unit": unit, "range": list(rng) if rng else None, "writable": writable,
                      "noise": noise if key != "u_cmd_kg_s" else 0.0})
    return nodes


@dataclass
class JsServer:
    proc: subprocess.Popen
    url: str
    events: list[dict] = field(default_factory=list)

    def read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                self.events.append(json.loads(line))
            except json.JSONDecodeError:
                self.events.append({"event": "text", "text": line.rstrip()})

    def writes(self, node: str) -> list[object]:
        return [e["value"] for e in list(self.events)
                if e.get("event") == "write" and e["node"] == node]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


SERVERS: list[JsServer] = []


@pytest.fixture(autouse=True)
def _stop_servers():
    yield
    while SERVERS:
        SERVERS.pop().stop()


def start_server(tmp: Path, pki: Path, nodes: list[dict], **options: object) -> JsServer:
    _node_modules()
    port = free_port()
    work = tmp / f"js-{port}"
    work.mkdir()
    tags = load_opcua_tag_map()
    spec = {"port": port, "namespace_uri": tags.namespace_uri, "period_ms": 1000.0 / RATE,
            "shed_timeout_ms": 1500, "pki": str(pki), "work": str(work), "nodes": nodes,
            **options}
    (work / "spec.json").write_text(json.dumps(spec))
    proc = subprocess.Popen(["node", str(JS_DIR / "server.js"), str(work / "spec.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=JS_DIR)
    srv = JsServer(proc, f"opc.tcp://127.0.0.1:{port}/hrsg/")
    SERVERS.append(srv)
    threading.Thread(target=srv.read, daemon=True).start()
    end = time.monotonic() + 60.0
    while not any(e.get("event") == "listening" for e in list(srv.events)):
        assert proc.poll() is None, srv.events
        assert time.monotonic() < end, srv.events
        time.sleep(0.1)
    return srv


def gateway(url: str, pki: Path, mode: str, duration_s: float, *extra: str,
            timeout_s: float = 240.0,
            until: Callable[[], bool] | None = None) -> tuple[int, str, str]:
    """Run ``hrsg gateway``; (exit code, stdout, stderr). ``until``: Ctrl-C as soon as it holds
    (the server saw what the test needs; ``duration_s`` is then only the upper bound)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-c", RUNNER, "gateway", "--endpoint", url,
                                 "--pki", str(pki), "--mode", mode, "--scenario", SCENARIO,
                                 "--rate", str(RATE), "--duration", str(duration_s),
                                 "--connect-timeout", "60", *extra],
                                stdout=out, stderr=err, text=True,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
        try:
            end = time.monotonic() + timeout_s
            while proc.poll() is None:
                if until is not None and until():
                    proc.send_signal(signal.SIGINT)
                    until = None
                if time.monotonic() > end:
                    raise subprocess.TimeoutExpired(proc.args, timeout_s)
                time.sleep(0.1)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        out.seek(0)
        err.seek(0)
        return proc.returncode, out.read(), err.read()


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    return init_pki(tmp_path_factory.mktemp("pki"))


def test_shadow_against_node_opcua_reads_and_writes_only_advisory(tmp_path, pki):
    """Shadow against node-opcua: only advisory tags written, plausible estimates; an operator
    setpoint step on that server (TIC-501.SP 540 -> 537 degC after 30 X2Hat writes) reaches the
    controller: the gateway logs the setpoint in force and the recommendation opens (x1 is now
    3 degC above the setpoint)."""
    tags = load_opcua_tag_map()
    sp = tags.block["setpoint"].node
    x2_node = tags.advisory["x2_hat"].node
    srv = start_server(tmp_path, pki, node_spec(tags), steps=[
        {"node": sp, "value": 537.0, "after_writes": {"node": x2_node, "count": 30}}])
    rec_node = tags.advisory["valve_recommendation"].node
    rc, out, err = gateway(srv.url, pki, "shadow", 40.0, until=lambda: min(
        len(srv.writes(x2_node)), len(srv.writes(tags.advisory["health"].node))) >= 110)
    assert rc == 0, out[-3000:] + err[-2000:]
    adv = {s.node for s in tags.advisory.values()}
    written = {e["node"] for e in srv.events if e.get("event") == "write"}
    assert written and written <= adv, written
    x2 = [float(v) for v in srv.writes(x2_node)]
    rec = [float(v) for v in srv.writes(rec_node)]
    health = srv.writes(tags.advisory["health"].node)
    print(f"node-opcua shadow: {len(x2)} X2Hat writes, last {x2[-1]:.1f} degC; "
          f"{len(rec)} recommendations, last {rec[-1]:.1f} %; health {sorted(set(health))}")
    assert len(x2) >= 50 and len(health) >= 50
    assert 300.0 <= x2[-1] <= 650.0                    # the observer ran on the values read
    assert 0.0 <= rec[-1] <= 100.0
    assert set(health) <= {0, 1, 2} and health[-1] == 0   # valid inputs, no node in ERROR
    # the operator's step: logged as the setpoint in force, and the recommendation follows it
    events = list(srv.events)
    step_at = next(i for i, e in enumerate(events) if e.get("event") == "step")
    before = [float(e["value"]) for e in events[:step_at]
              if e.get("event") == "write" and e["node"] == rec_node]
    after = [float(e["value"]) for e in events[step_at:]
             if e.get("event") == "write" and e["node"] == rec_node]
    assert re.search(rf"setpoint {re.escape(tags.block['setpoint'].tag)} in force: 537 degC",
                     out + err), (out + err)[-3000:]
    assert len(before) >= 10 and len(after) >= 40, (len(before), len(after))
    print(f"recommendation before the step {before[-1]:.2f} %, 4 s after {after[39]:.2f} %, "
          f"last {after[-1]:.2f} %")
    assert after[-1] > before[-1] + 1.0


def test_active_with_an_int32_heartbeat_is_confirmed_and_follows(tmp_path, pki):
    tags = load_opcua_tag_map()
    srv = start_server(tmp_path, pki, node_spec(tags, heartbeat_type="Int32"))
    hb_node = tags.block["heartbeat"].node

    def followed() -> bool:   # 20 heartbeats, 10 of them after the DCS reported REMOTE
        events = list(srv.events)
        remote = next((i for i, e in enumerate(events)
                       if e == {"event": "mode", "mode": "REMOTE"}), None)
        beats = [i for i, e in enumerate(events)
                 if e.get("event") == "write" and e.get("node") == hb_node]
        return remote is not None and len(beats) >= 20 and sum(i > remote for i in beats) >= 10

    rc, out, err = gateway(srv.url, pki, "active", 25.0, until=followed)
    assert rc == 0, out[-3000:] + err[-2000:]
    beats = srv.writes(tags.block["heartbeat"].node)
    assert len(beats) >= 20 and all(isinstance(b, int) for b in beats)
    assert beats == sorted(beats)                            # +1 per cycle
    assert {"event": "mode", "mode": "REMOTE"} in srv.events
    # entering and following may fall in one sample (the command is near the read-back)
    assert "handover: requested (awaiting_remote)" in out and "handover: following" in out
    assert out.index("handover: requested") < out.index("handover: following")
    assert "advisory health ERROR" not in out and "refused" not in out


def test_active_with_a_refused_heartbeat_write_stops_loudly(tmp_path, pki):
    tags = load_opcua_tag_map()
    hb = tags.block["heartbeat"].node
    srv = start_server(tmp_path, pki, node_spec(tags, read_only=(hb,)))
    t0 = time.monotonic()
    rc, out, err = gateway(srv.url, pki, "active", 60.0)
    took = time.monotonic() - t0
    assert rc == 2, out[-3000:] + err[-2000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("hrsg gateway: error:")]
    assert len(lines) == 1, err
    assert re.match(r"hrsg gateway: error: the DCS refused a write: FC-601\.Heartbeat "
                    r"\(node FC-601\.Heartbeat\): Bad\w+; every write stopped", lines[0]), lines
    assert "handover: entering" not in out and "handover: following" not in out
    assert {"event": "mode", "mode": "REMOTE"} not in srv.events
    assert srv.writes(hb) == []
    health = srv.writes(tags.advisory["health"].node)
    assert health and health[-1] == 2                        # the DCS sees ERROR
    assert took < 60.0, took                                 # ended on the refusal


def test_active_against_a_block_that_stays_local_is_never_following(tmp_path, pki):
    """The writes are accepted but the DCS never reports REMOTE: not confirmed, exit 2."""
    tags = load_opcua_tag_map()
    srv = start_server(tmp_path, pki, node_spec(tags), never_remote=True)
    rc, out, err = gateway(srv.url, pki, "active", 60.0, "--confirm-timeout", "5")
    assert rc == 2, out[-3000:] + err[-2000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("hrsg gateway: error:")]
    assert len(lines) == 1 and lines[0].startswith(
        "hrsg gateway: error: the DCS did not confirm the handover: FC-601.Mode read 'LOCAL', "
        "not 'REMOTE', for 5 s of RemoteOut + Heartbeat writes"), err
    assert "handover: following" not in out and "handover: entering" not in out
    assert len(srv.writes(tags.block["heartbeat"].node)) >= 3       # it did try
    assert srv.writes(tags.advisory["health"].node)[-1] == 2


def _one_error(rc: int, out: str, err: str) -> str:
    assert rc == 2, out + err
    assert "started hrsg_" not in out                        # before any node started
    assert err.count("\n") == 1, err
    return err


def test_refusals_before_any_node_starts(tmp_path, pki):
    tags = load_opcua_tag_map()
    x1 = tags.measurements["x1_c"].node
    srv = start_server(tmp_path, pki, node_spec(tags, units_of={x1: ("FAH", "degF")}))
    err = _one_error(*gateway(srv.url, pki, "shadow", 5.0, timeout_s=60.0))
    assert ("tag TI-501 (TI-501.PV): EngineeringUnits expected degC (UNECE CEL), found 'degF' "
            "(UnitId 4604232 = UNECE FAH)") in err
    srv.stop()
    # untrusted gateway certificate: the server trusts nobody
    lonely = tmp_path / "lonely"
    shutil.copytree(pki, lonely)
    for f in Pki(lonely, "server").trusted.iterdir():
        f.unlink()
    srv = start_server(tmp_path, lonely, node_spec(tags))
    err = _one_error(*gateway(srv.url, lonely, "shadow", 5.0, timeout_s=60.0))
    assert "add client/cert.der to the server's trusted client certificates" in err
    assert "Traceback" not in err and "AssertionError:" not in err
    srv.stop()
    # the pinned server certificate is another server's
    srv = start_server(tmp_path, pki, node_spec(tags))
    other = init_pki(tmp_path / "other")
    wrong = tmp_path / "wrong"
    shutil.copytree(pki, wrong)
    shutil.copy(Pki(other, "client").pinned_server_cert, Pki(wrong, "client").pinned_server_cert)
    t0 = time.monotonic()
    err = _one_error(*gateway(srv.url, wrong, "shadow", 5.0, timeout_s=60.0))
    assert re.search(r"is not the pinned \S+client/trusted/server\.der", err), err
    assert time.monotonic() - t0 < 30.0
