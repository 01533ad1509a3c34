"""``hrsg gateway`` against an OPC UA server of another implementation than asyncua: node-opcua
(tests/js/opcua_server/, installed by scripts/setup.sh from its committed lock file), secured
Basic256Sha256 SignAndEncrypt with the PKI of ``hrsg dcs-pki init``, on loopback. Synthetic
values (the virtual DCS's plant at its first sample, with a small jitter), or a plant behind
the server: the field I/O of tests/ros/_field_io.py (a client of role ``field`` stepping the
plant simulator on the FC-601.OUT it reads, writing the measurements back).

Shadow: reads flow (the estimates written back are plausible), only advisory tags are written.
Active with an Int32 heartbeat: typed writes, the DCS reports REMOTE, the gateway follows.
Active with a read-only heartbeat: the refused write ends the run in one line (exit 2), never
``following``; the same when the writes are accepted but the block stays LOCAL. Refusals
before any node starts: a unit the map does not expect, an untrusted gateway certificate, a
pinned certificate of another server. With the field I/O: the roles (the field writes only
field inputs, the gateway none), an operator setpoint step followed by the SMC in active mode,
the x2 transmitter TT-502 reaching PlantMeasurement.x2_c.
"""
from __future__ import annotations

import csv
import json
import math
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

import numpy as np
import pytest

from _field_io import FIELD_URI, add_field_side, field_tags
from hrsg_core import units
from hrsg_core.names import SIGNAL_X2
from hrsg_dcs_gateway.bridge import INT_ADVISORY_KEYS
from hrsg_dcs_gateway.security import CLIENT_URI, Pki
from hrsg_dcs_gateway.tagmap import ACTIVE_WRITE_KEYS, OpcUaTagMap, load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs
from hrsg_virtual_dcs.pki import init_pki

pytestmark = pytest.mark.slow

JS_DIR = Path(__file__).resolve().parents[1] / "js" / "opcua_server"
#: The ``hrsg`` command as a user runs it (a named command loads only its own module).
HRSG = (sys.executable, "-m", "hrsg_bringup.cli")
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
              read_only: tuple[str, ...] = (), units_of: dict[str, tuple[str, str]] | None = None,
              scenario: str = SCENARIO, overrides: tuple[str, ...] = (), field_io: bool = False
              ) -> list[dict]:
    """The server's variables: every tag of the map, typed and valued as a DCS would (the
    virtual DCS's plant at its first sample, in the tag's unit), permissive on. ``field_io``:
    the measurements but FC-601.OUT are field inputs (written by tests/ros/_field_io.py, no
    jitter of the server's), and the x2 transmitter TT-502 is served where the scenario
    measures x2."""
    sc = load_scenario(resolve_scenario(scenario), list(overrides))
    dcs = VirtualDcs(sc, permissive=True)
    m = dcs.meas
    ours = {"x1_c": m.x1_c, **{f"d{i}": v for i, v in enumerate(m.d.as_tuple(), start=1)},
            "u_cmd_kg_s": m.u_cmd_kg_s, "valve_pos_kg_s": m.valve_pos_kg_s,
            "pid_output": dcs.pid_out_kg_s, "setpoint": dcs.setpoint_c(),
            "remote_out": m.u_cmd_kg_s, SIGNAL_X2: m.x2_c}
    fields = ({sig for sig, _ in field_tags(tags, sc.sensor.x2_measured)} if field_io
              else set())
    nodes = []
    keyed = ([(s.signal, s) for s in tags.measurements.values()]
             + [(SIGNAL_X2, tags.optional[SIGNAL_X2])] * (SIGNAL_X2 in fields)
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
                      "noise": noise if key != "u_cmd_kg_s" and key not in fields else 0.0,
                      "field": key in fields})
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
            timeout_s: float = 240.0, scenario: str = SCENARIO,
            until: Callable[[], bool] | None = None) -> tuple[int, str, str]:
    """Run ``hrsg gateway``; (exit code, stdout, stderr). ``until``: Ctrl-C as soon as it holds
    (the server saw what the test needs; ``duration_s`` is then only the upper bound)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([*HRSG, "gateway", "--endpoint", url,
                                 "--pki", str(pki), "--mode", mode, "--scenario", scenario,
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


FIELD_IO = Path(__file__).with_name("_field_io.py")


def field_pki(tmp: Path, pki: Path) -> Path:
    """A copy of the module's PKI with a field I/O side (its certificate, a user of role
    ``field``)."""
    root = tmp / "pki-field"
    shutil.copytree(pki, root)
    add_field_side(root)
    return root


def start_field_io(srv: JsServer, root: Path, scenario: str, overrides: list[str],
                   trace: Path) -> subprocess.Popen:
    """The field I/O behind ``srv`` (tests/ros/_field_io.py, at :data:`RATE`); returns once it
    has written the plant's first sample."""
    sets = [a for o in overrides for a in ("--set", o)]
    log = trace.with_suffix(".log")
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, str(FIELD_IO), "--endpoint", srv.url, "--pki",
                                 str(root), "--scenario", scenario, *sets, "--rate", str(RATE),
                                 "--trace", str(trace)], stdout=out, stderr=subprocess.STDOUT,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))
    FIELD.append(proc)
    end = time.monotonic() + 60.0
    while not any(e.get("field") for e in list(srv.events)):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < end, srv.events[-20:]
        time.sleep(0.05)
    return proc


FIELD: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _stop_field_io():
    yield
    while FIELD:
        proc = FIELD.pop()
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)


def read_trace(path: Path) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(path.read_text().splitlines()[1:]))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_field_role_writes_only_field_inputs_and_the_gateway_role_none(tmp_path, pki):
    """The roles of the node-opcua DCS: the field user's write of a gateway tag (RemoteOut) is
    refused BadUserAccessDenied; the gateway's write of a field input (TI-501.PV) too."""
    root = field_pki(tmp_path, pki)
    tags = load_opcua_tag_map()
    srv = start_server(tmp_path, root, node_spec(tags, field_io=True))
    probe = ("import asyncio, sys; from asyncua import Client, ua\n"
             "from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256\n"
             "async def main(url, side, uri, node):\n"
             "    c = Client(url); c.application_uri = uri\n"
             "    d = sys.argv[5]\n"
             "    await c.set_security(SecurityPolicyBasic256Sha256, f'{d}/{side}/cert.der',\n"
             "        f'{d}/{side}/key.pem', server_certificate=f'{d}/{side}/trusted/server.der',\n"
             "        mode=ua.MessageSecurityMode.SignAndEncrypt)\n"
             "    user, pwd = open(f'{d}/{side}/credentials').read().splitlines()[:2]\n"
             "    c.set_user(user); c.set_password(pwd)\n"
             "    async with c:\n"
             "        ns = await c.get_namespace_index(sys.argv[6])\n"
             "        (code,) = await c.uaclient.write_attributes([ua.NodeId(node, ns)],\n"
             "            [ua.DataValue(ua.Variant(1.0, ua.VariantType.Double))])\n"
             "        print(code.name)\n"
             "asyncio.run(main(*sys.argv[1:5]))\n")
    got = {}
    for side, uri, node in (("field", FIELD_URI, tags.block["remote_out"].node),
                            ("field", FIELD_URI, tags.measurements["x1_c"].node),
                            ("client", CLIENT_URI, tags.measurements["x1_c"].node),
                            ("client", CLIENT_URI, tags.block["remote_out"].node)):
        res = subprocess.run([sys.executable, "-c", probe, srv.url, side, uri, node, str(root),
                              tags.namespace_uri], capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr[-2000:]
        got[(side, node)] = res.stdout.strip().splitlines()[-1]
    print(got)
    assert got == {("field", "FC-601.RemoteOut"): "BadUserAccessDenied",
                   ("field", "TI-501.PV"): "Good",
                   ("client", "TI-501.PV"): "BadUserAccessDenied",
                   ("client", "FC-601.RemoteOut"): "Good"}, got


def test_operator_setpoint_step_on_node_opcua_with_field_io_is_followed_by_the_smc(tmp_path, pki):
    """The node-opcua DCS with a plant behind it (the field I/O of tests/ros/_field_io.py, the
    simulator's ``healthy`` scenario, 960 s at RATE x real time; SYNTHETIC data): once the
    gateway is in charge the operator moves TIC-501.SP 540 -> 537 degC and 300 s later back
    (on the server, after 100 and 400 heartbeats: ~1 per plant second). The gateway logs each
    setpoint in force; the block is REMOTE (the DCS's own mode) from the entry to 300 s after
    the second step; the TRUE x1 is within 1 degC of the setpoint within 300 s of each step and
    for the last 50 s before 300 s or the next step; every RemoteOut the gateway wrote moves at
    most one valve rate limit per cycle (bumpless), the first one at most that from the DCS's
    own output."""
    root = field_pki(tmp_path, pki)
    tags = load_opcua_tag_map()
    x1_node, sp_node = tags.measurements["x1_c"].node, tags.block["setpoint"].node
    ro, hb = tags.block["remote_out"], tags.block["heartbeat"].node
    overrides = ["duration_s=960", "warmup_s=50"]
    nodes = node_spec(tags, scenario="healthy", overrides=tuple(overrides), field_io=True)
    srv = start_server(tmp_path, root, nodes, shed_timeout_ms=5000, steps=[
        {"node": sp_node, "value": 537.0, "after_writes": {"node": hb, "count": 100}},
        {"node": sp_node, "value": 540.0, "after_writes": {"node": hb, "count": 400}}])
    fio = start_field_io(srv, root, "healthy", overrides, tmp_path / "field.csv")
    rc, out, err = gateway(srv.url, root, "active", 150.0, scenario="healthy", timeout_s=300.0,
                           until=lambda: fio.poll() is not None)
    assert fio.wait(30) == 0, (tmp_path / "field.log").read_text()[-3000:]
    assert rc == 0, out[-3000:] + err[-2000:]
    tr = read_trace(tmp_path / "field.csv")
    t, x1 = tr["t_s"], tr["x1_true_c"]
    assert t.size == 961 and t[-1] == 960.0
    # the DCS's events in its own order; k: the plant sample last written by the field
    k, sp_k, mode_k, remote_out = -1, [], [], []
    for e in list(srv.events):
        if e.get("event") == "write" and e["node"] == x1_node:
            k += 1
        elif e.get("event") == "step":
            sp_k.append((k + 1, float(e["value"])))    # served from the next sample on
        elif e.get("event") == "mode":
            mode_k.append((k, e["mode"]))
        elif e.get("event") == "write" and e["node"] == ro.node:
            remote_out.append(ro.to_ours(float(e["value"])))
    assert [v for _, v in sp_k] == [537.0, 540.0], sp_k
    for was, now in ((540, 537), (537, 540)):
        assert f"setpoint TIC-501.SP in force: {now} degC (was {was})" in out, out[-3000:]
    sp = np.full(t.size, 540.0)
    for ks, v in sp_k:
        sp[ks:] = v
    entry = next(kk for kk, m in mode_k if m == "REMOTE")
    ends = [min(ks + 300, nxt) for (ks, _), nxt in zip(sp_k, [sp_k[1][0], t.size])]
    locals_ = [kk for kk, m in mode_k if m == "LOCAL" and kk > entry]
    print(f"node-opcua + field I/O (synthetic): REMOTE from t = {entry} s; setpoint steps at "
          f"{[kk for kk, _ in sp_k]} s; LOCAL after entry at {locals_}")
    assert entry < sp_k[0][0] - 50 and all(kk >= ends[-1] for kk in locals_), mode_k
    assert np.abs(x1[(t >= sp_k[0][0] - 20) & (t < sp_k[0][0])] - 540.0).max() < 1.0
    err_c = np.abs(x1 - sp)
    for (ks, v), end in zip(sp_k, ends):
        outside = t[(t >= ks) & (t < end) & (err_c >= 1.0)]
        settle = outside.max() - ks + 1.0 if outside.size else 0.0
        tail = (t >= end - 50) & (t < end)
        print(f"setpoint step to {v:g} degC at {ks} s: |x1 - SP| < 1 degC from {settle:.0f} s "
              f"after it; max {err_c[tail].max():.2f} degC over the last 50 s of {end - ks} s")
        assert end - ks >= 250 and err_c[tail].max() < 1.0 and settle <= end - ks - 50
    pid_out = tags.block["pid_output"]
    own = pid_out.to_ours(float(next(n["value"] for n in nodes if n["node"] == pid_out.node)))
    assert len(remote_out) >= 500, len(remote_out)
    jumps = np.abs(np.diff([own, *remote_out]))
    print(f"RemoteOut: {len(remote_out)} writes, max step {jumps.max():.3f} kg/s per cycle")
    assert jumps.max() <= 0.4 * 1.0 + 1e-9                       # rate limit x dt


def test_x2_transmitter_on_node_opcua_reaches_the_measurement(tmp_path, pki):
    """Where the scenario measures x2 (``sensor.x2_measured``) the node-opcua DCS serves TT-502
    (an AnalogItemType with EngineeringUnits and EURange) fed by the field I/O; the gateway's
    PlantMeasurement.x2_c carries the values the field wrote (SYNTHETIC data). Served in degF
    where the map says degC, the gateway refuses to start naming TT-502."""
    from hrsg_bags.reader import read_bag_mcap
    from hrsg_core import names

    root = field_pki(tmp_path, pki)
    tags = load_opcua_tag_map()
    x2 = tags.optional[SIGNAL_X2]
    overrides = ["duration_s=400", "warmup_s=10", "sensor.x2_measured=true"]
    nodes = node_spec(tags, overrides=tuple(overrides), field_io=True)
    assert any(n["node"] == x2.node and n["field"] for n in nodes)
    srv = start_server(tmp_path, root, nodes)
    fio = start_field_io(srv, root, SCENARIO, overrides, tmp_path / "field.csv")
    bag = tmp_path / "bag"
    rc, out, err = gateway(srv.url, root, "shadow", 60.0, "--record", str(bag), timeout_s=120.0,
                           until=lambda: fio.poll() is not None)
    assert fio.wait(30) == 0, (tmp_path / "field.log").read_text()[-3000:]
    assert rc == 0, out[-3000:] + err[-2000:]
    assert "is not on the server" not in out, out[-3000:]
    served = {x2.to_ours(float(v)) for v in srv.writes(x2.node)}
    got = read_bag_mcap(bag, [names.TOPIC_MEASUREMENT])
    meas = [m.fields for m in got[names.TOPIC_MEASUREMENT]]
    finite = [m["x2_c"] for m in meas if math.isfinite(m["x2_c"])]
    tr = read_trace(tmp_path / "field.csv")
    print(f"x2 (synthetic): {len(served)} TT-502 writes by the field, {len(finite)} of "
          f"{len(meas)} measurements carry one; x2 true {tr['x2_true_c'][-1]:.1f}, measured "
          f"{tr['x2_meas_c'][-1]:.1f} degC at the end")
    assert len(finite) >= 20 and set(finite) <= served         # the field's values, unchanged
    srv.stop()
    # its EngineeringUnits are read and checked at connect as those of the other AnalogItems
    srv = start_server(tmp_path, root, node_spec(tags, overrides=tuple(overrides), field_io=True,
                                                 units_of={x2.node: ("FAH", "degF")}))
    err = _one_error(*gateway(srv.url, root, "shadow", 5.0, timeout_s=60.0))
    assert "tag TT-502 (TT-502.PV): EngineeringUnits expected degC (UNECE CEL), found 'degF'" \
        in err, err
