"""``hrsg run --live``, watched by a Foxglove WebSocket client nobody here wrote.

The client (tests/js/foxglove/client.mjs) is @foxglove/ws-protocol over ws, decoding CDR with
@foxglove/rosmsg + @foxglove/rosmsg2-serialization from the schemas the server advertises;
scripts/setup.sh installs it with ``npm ci`` from the committed lock file. Two clients watch
each run: one reads and decodes everything, one subscribes to every channel and then never
reads its socket. The run must finish as it does without them, and every message the reading
client decoded must equal the run's trace.csv at its sample index. Also: ``hrsg view`` of a
committed bag (values and schemas equal the bag's), ``hrsg dcs-sim --live`` (values equal
dcs_trace.csv), ``hrsg gateway --live`` beside the virtual DCS, and a run whose live node is
SIGKILLed (it completes).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from hrsg_bags.schemas import HRSG_TOPIC_TYPES, message_definition
from hrsg_core import names
from hrsg_core.trace import Trace, read_trace_csv
from hrsg_live.derive import SCHEMAS

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
CLIENT_DIR = ROOT / "tests" / "js" / "foxglove"

#: Trace column of each decoded field (topic -> message field -> column); floats compare exactly:
#: the CDR doubles reach the client unchanged, JSON and trace.csv both use shortest round-trip
#: text.
FIELDS: dict[str, dict[str, str]] = {
    names.TOPIC_MEASUREMENT: {"t_s": "t_s", "x1_c": "x1_meas_c", "d1_kg_s": "d1", "d2_kg_s": "d2",
                              "d7_kg_s": "d7", "valve_pos_kg_s": "valve_pos_kg_s",
                              "u_cmd_kg_s": "u_meas_cmd_kg_s"},
    names.TOPIC_TRUTH: {"x1_c": "x1_c", "x2_c": "x2_c", "phi": "phi", "x1_ref_c": "x1_ref_c"},
    names.TOPIC_STATE: {"x1_hat_c": "x1_hat_c", "x2_hat_c": "x2_hat_c", "e1_c": "e1_c"},
    names.TOPIC_FAULT: {"phi_hat": "phi_hat", "confidence": "phi_confidence"},
    names.TOPIC_COMMAND: {"u_kg_s": "u_cmd_kg_s", "mode": "mode", "saturated": "saturated",
                          "v_unclamped_kg_s": "v_unclamped_kg_s"},
    names.LIVE_CONTROL_ERROR: {"x1_c": "x1_meas_c", "x1_ref_c": "x1_ref_c"},
    names.LIVE_MODE: {"mode": "mode", "saturated": "saturated"},
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _client(port: int, out: Path, mode: str, *extra: str) -> subprocess.Popen[bytes]:
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail(f"{CLIENT_DIR}/node_modules is missing: run make setup (npm ci there)")
    return subprocess.Popen(
        [shutil.which("node") or "node", "client.mjs", "--url", f"ws://127.0.0.1:{port}",
         "--out", str(out), "--mode", mode, "--connect-timeout", "240", *extra],
        cwd=CLIENT_DIR, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _watched_run(tmp: Path, *run_args: str) -> tuple[dict[str, Any], dict[str, Any], Trace, str]:
    """One ``hrsg run --live`` with a reading and a stalled client: (read record, stalled
    record, trace, run output)."""
    port = _free_port()
    reader = _client(port, tmp / "read.json", "read")
    staller = _client(port, tmp / "stall.json", "stall")
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    try:
        run = subprocess.run(
            [sys.executable, "-m", "hrsg_bringup.cli", "run", "--scenario", "short_test",
             "--live", str(port), "--no-compare", "--no-plots", "--out", str(tmp / "run"),
             *run_args], env=env, capture_output=True, text=True, timeout=360)
        output = run.stdout + run.stderr
        assert run.returncode == 0, output[-4000:]
        reader.wait(timeout=60)     # the server's close ends the reading client
    finally:
        for proc in (reader, staller):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)   # the stalled client writes what it has
            proc.wait(timeout=30)
    assert reader.returncode == 0, reader.stdout.read().decode() if reader.stdout else ""
    read = json.loads((tmp / "read.json").read_text())
    stalled = json.loads((tmp / "stall.json").read_text())
    return read, stalled, read_trace_csv(tmp / "run" / "trace.csv"), output


def _same(value: Any, expected: Any) -> bool:
    if isinstance(expected, float):
        got = float("nan") if value == "NaN" else float(value)
        return (math.isnan(got) and math.isnan(expected)) or got == expected
    if isinstance(expected, (bool, int)) and not isinstance(expected, str):
        return bool(value) == bool(expected) if isinstance(value, bool) else value == expected
    return bool(value == expected)


def _check_channels(read: dict[str, Any]) -> None:
    info = read["serverInfo"]
    assert info is not None, "the client never got the server info"
    # read-only: no client publishing, services, parameters or connection graph
    forbidden = {"clientPublish", "services", "parameters", "parametersSubscribe",
                 "connectionGraph", "assets"}
    assert not forbidden & set(info["capabilities"]), info
    assert any(s["level"] == 2 and "clientPublish" in s["message"] for s in read["statuses"]), \
        f"the server accepted a client channel: {read['statuses']}"
    channels = {c["topic"]: c for c in read["channels"]}
    for topic, type_name in HRSG_TOPIC_TYPES.items():
        ch = channels[topic]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == \
            ("cdr", "ros2msg", type_name), ch
        assert ch["schema"] == message_definition(type_name), f"{topic}: not the bag's schema"
    for topic in SCHEMAS:
        assert (channels[topic]["encoding"], channels[topic]["schemaEncoding"]) == \
            ("json", "jsonschema"), channels[topic]
    assert read["decodeErrors"] == [], read["decodeErrors"]


def _check_values(read: dict[str, Any], trace: Trace) -> dict[str, int]:
    """Every decoded message of FIELDS' topics equals trace.csv's row of its sample index;
    per topic, the samples received form one unbroken run up to the last sample."""
    n = len(trace["t_s"])
    index = {int(k): i for i, k in enumerate(trace["sample_index"])}
    seen: dict[str, list[int]] = {t: [] for t in FIELDS}
    for m in read["messages"]:
        fields = FIELDS.get(m["topic"])
        if fields is None:
            continue
        msg = m["msg"]
        k = int(msg["sample_index"])
        if m["topic"] == names.TOPIC_TRUTH and k == n:
            continue                 # the closing truth after the last command
        row = index[k]
        for field, column in fields.items():
            expected = trace[column][row]
            expected = expected.item() if hasattr(expected, "item") else expected
            assert _same(msg[field], expected), \
                f"{m['topic']} sample {k}: {field}={msg[field]!r}, trace.csv {column}={expected!r}"
        if m["topic"] == names.LIVE_CONTROL_ERROR:
            assert msg["error_c"] == pytest.approx(
                float(trace["x1_meas_c"][row]) - float(trace["x1_ref_c"][row]), abs=1e-12)
            assert msg["within_band"] == (abs(msg["error_c"]) <= msg["band_c"])
        seen[m["topic"]].append(k)
    for topic, ks in seen.items():
        assert ks, f"no {topic} message reached the client"
        assert ks == list(range(ks[0], n)), f"{topic}: samples {ks[0]}..{ks[-1]} with gaps"
    return {t: len(ks) for t, ks in seen.items()}


def _check_live_status(output: str) -> None:
    closed = [line for line in output.splitlines() if "live: closed" in line]
    assert closed, output[-3000:]
    stats = dict(item.split("=", 1) for item in closed[-1].split() if "=" in item)
    assert int(stats["dropped_queue"]) == 0, closed[-1]
    assert int(stats["forwarded"]) == int(stats["offered"]), closed[-1]


@pytest.mark.slow
def test_lockstep_run_watched_by_foxglove_clients(tmp_path: Path) -> None:
    read, stalled, trace, output = _watched_run(tmp_path)
    _check_channels(read)
    counts = _check_values(read, trace)
    assert counts[names.TOPIC_MEASUREMENT] >= 1
    _check_live_status(output)
    # the stalled client got the channels and subscribed, the run finished all the same, and
    # the watched lockstep run equals the in-process harness bit for bit (as without --live)
    assert len(stalled["channels"]) == len(HRSG_TOPIC_TYPES) + len(SCHEMAS)
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario

    harness = ClosedLoop(load_scenario("short_test"), "smc", "default").run().trace
    for column in ("x1_meas_c", "x1_hat_c", "x2_hat_c", "phi_hat", "u_cmd_kg_s"):
        assert trace[column].tolist() == harness[column].tolist(), column


@pytest.mark.slow
def test_realtime_run_watched_by_foxglove_clients(tmp_path: Path) -> None:
    read, stalled, trace, output = _watched_run(
        tmp_path, "--mode", "realtime", "--rate", "20", "--set", "duration_s=80",
        "--no-respawn")
    _check_channels(read)
    _check_values(read, trace)
    _check_live_status(output)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["valid"] is True, metrics.get("invalid_reason")
    assert len(stalled["channels"]) == len(HRSG_TOPIC_TYPES) + len(SCHEMAS)


@pytest.mark.slow
def test_view_serves_a_recorded_bag_at_100x(tmp_path: Path) -> None:
    from hrsg_bags.reader import read_bag_mcap

    bag = ROOT / "bags" / "abrupt_571"
    port = _free_port()
    reader = _client(port, tmp_path / "read.json", "read")
    try:
        run = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "view", str(bag),
                              "--live", str(port), "--speed", "100", "--exit-at-end"],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
        reader.wait(timeout=60)
    finally:
        if reader.poll() is None:
            reader.send_signal(signal.SIGTERM)
        reader.wait(timeout=30)
    read = json.loads((tmp_path / "read.json").read_text())
    assert read["decodeErrors"] == []
    channels = {c["topic"]: c for c in read["channels"]}
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        # the bag's own schema text is what the live view advertises: one home for both
        assert (channels[ch.topic]["schemaName"], channels[ch.topic]["schemaEncoding"]) == \
            (schema.name, schema.encoding)
        assert channels[ch.topic]["schema"] == schema.data.decode("utf-8"), ch.topic
    recorded = read_bag_mcap(bag, [names.TOPIC_MEASUREMENT])[names.TOPIC_MEASUREMENT]
    got = [m for m in read["messages"] if m["topic"] == names.TOPIC_MEASUREMENT]
    assert got, "no measurement reached the client"
    first = int(got[0]["msg"]["sample_index"])
    assert [int(m["msg"]["sample_index"]) for m in got] == list(range(first, len(recorded)))
    for m in got:
        rec = recorded[int(m["msg"]["sample_index"])]
        assert m["logTime"] == pytest.approx(rec.log_time_ns, abs=1000)   # JS number: 2^53
        for field in ("x1_c", "d1_kg_s", "u_cmd_kg_s", "valve_pos_kg_s"):
            assert _same(m["msg"][field], float(rec.fields[field])), field


def test_view_pauses_resumes_and_seeks_for_the_client(tmp_path: Path) -> None:
    """The client pauses after 150 measurements, waits 1 s, then resumes with a seek back to
    halfway and the speed 100 (client.mjs --playback): the paused position holds, nothing later
    arrives until the resume, and from the seek target on every sample arrives once more."""
    from hrsg_bags.reader import bag_time_range, read_bag_mcap

    bag = ROOT / "bags" / "abrupt_571"
    start_ns, end_ns = bag_time_range(bag)
    port = _free_port()
    reader = _client(port, tmp_path / "read.json", "read", "--playback", "150")
    try:
        run = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "view", str(bag),
                              "--live", str(port), "--speed", "50", "--exit-at-end"],
                             capture_output=True, text=True, timeout=300)
        output = run.stdout + run.stderr
        assert run.returncode == 0, output[-3000:]
        reader.wait(timeout=60)
    finally:
        if reader.poll() is None:
            reader.send_signal(signal.SIGTERM)
        reader.wait(timeout=30)
    read = json.loads((tmp_path / "read.json").read_text())
    assert read["decodeErrors"] == []
    info = read["serverInfo"]
    assert {"playbackControl", "time"} <= set(info["capabilities"]), info
    assert not {"clientPublish", "services", "parameters"} & set(info["capabilities"]), info
    assert (info["dataStartTime"]["sec"] * 10**9 + info["dataStartTime"]["nsec"],
            info["dataEndTime"]["sec"] * 10**9 + info["dataEndTime"]["nsec"]) == \
        (start_ns, end_ns)
    requests = {r["id"]: r for r in read["playbackRequests"]}
    states = {s["requestId"]: s for s in read["playbackStates"] if s["requestId"]}
    assert set(requests) == set(states) == {"pause-1", "resume-1"}, read["playbackStates"]
    paused, resumed = states["pause-1"], states["resume-1"]
    assert (paused["status"], paused["didSeek"]) == (1, False), paused
    pause_ns = int(paused["currentTime"])
    seek_ns = int(requests["resume-1"]["seekTime"])
    assert seek_ns == start_ns + (pause_ns - start_ns) // 2
    assert (resumed["status"], resumed["didSeek"], resumed["speed"]) == (0, True, 100.0)
    assert int(resumed["currentTime"]) == seek_ns
    # paused: nothing later than the paused position reached the client before the resume
    msgs = read["messages"]
    lo, hi = requests["pause-1"]["afterMessages"], requests["resume-1"]["afterMessages"]
    assert lo < hi
    assert all(int(m["logTimeText"]) <= pause_ns for m in msgs[lo:hi]), "played while paused"
    # after the seek: every measurement from the target to the end, once, in order, as recorded
    recorded = read_bag_mcap(bag, [names.TOPIC_MEASUREMENT])[names.TOPIC_MEASUREMENT]
    expected = [int(r.fields["sample_index"]) for r in recorded if r.log_time_ns >= seek_ns]
    after = [m for m in msgs[hi:] if m["topic"] == names.TOPIC_MEASUREMENT
             and int(m["logTimeText"]) >= seek_ns]
    assert [int(m["msg"]["sample_index"]) for m in after] == expected
    by_index = {int(r.fields["sample_index"]): r for r in recorded}
    for m in after:
        rec = by_index[int(m["msg"]["sample_index"])]
        assert int(m["logTimeText"]) == rec.log_time_ns
        assert _same(m["msg"]["x1_c"], float(rec.fields["x1_c"]))
    assert read["playbackStates"][-1]["status"] == 3, read["playbackStates"][-1]   # ended
    closing = [ln for ln in output.splitlines() if "played " in ln][-1]
    stats = dict(item.split("=", 1) for item in closing.split() if "=" in item)
    assert (stats["playback_requests"], stats["seeks"], stats["complete"]) == ("2", "1", "1")


def test_view_refuses_bad_input_with_one_line(tmp_path: Path) -> None:
    bag = ROOT / "bags" / "abrupt_571"
    for argv, key in (([str(tmp_path / "nope")], "nope"), ([str(bag), "--speed", "0.5"], "--speed"),
                      ([str(bag), "--live", "70000"], "--live")):
        out = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "view", *argv],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, out.stdout + out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hrsg view: error: ") and key in lines[0]


def test_dcs_sim_live_serves_its_own_signals(tmp_path: Path) -> None:
    port, opc = _free_port(), _free_port()
    reader = _client(port, tmp_path / "read.json", "read")
    try:
        run = subprocess.run(
            [sys.executable, "-m", "hrsg_bringup.cli", "dcs-sim", "--scenario", "short_test",
             "--insecure", "--rate", "50", "--endpoint", f"opc.tcp://127.0.0.1:{opc}/hrsg/",
             "--live", str(port), "--out", str(tmp_path / "dcs")],
            capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
        reader.wait(timeout=60)
    finally:
        if reader.poll() is None:
            reader.send_signal(signal.SIGTERM)
        reader.wait(timeout=30)
    read = json.loads((tmp_path / "read.json").read_text())
    assert read["decodeErrors"] == [] and "SYNTHETIC" in read["serverInfo"]["name"]
    rows = [line.split(",") for line in
            (tmp_path / "dcs" / "dcs_trace.csv").read_text().splitlines()[1:]]
    cols = {name: i for i, name in enumerate(rows[0])}
    by_t = {float(r[cols["t_s"]]): r for r in rows[1:]}
    truths = [m["msg"] for m in read["messages"] if m["topic"] == names.TOPIC_TRUTH]
    blocks = [m["msg"] for m in read["messages"] if m["topic"] == names.LIVE_DCS_BLOCK]
    assert truths and len(blocks) == len(truths)
    for truth, block in zip(truths, blocks):
        row = by_t[float(block["t_s"])]
        assert truth["x1_c"] == float(row[cols["x1_c"]])
        assert truth["x1_ref_c"] == float(row[cols["x1_ref_c"]])
        assert block["out_kg_s"] == float(row[cols["out_kg_s"]])
        assert block["remote"] == bool(int(row[cols["remote"]]))


@pytest.mark.slow
def test_gateway_live_shows_the_dcs_link(tmp_path: Path) -> None:
    """hrsg gateway --live beside hrsg dcs-sim (shadow mode, loopback OPC UA): the client sees
    the gateway's measurements (source: live DCS), its handover state and the controller's
    shadow recommendations."""
    port, opc = _free_port(), _free_port()
    url = f"opc.tcp://127.0.0.1:{opc}/hrsg/"
    common = ["--scenario", "short_test", "--rate", "10", "--insecure"]
    dcs = subprocess.Popen([sys.executable, "-m", "hrsg_bringup.cli", "dcs-sim", *common,
                            "--set", "duration_s=200", "--endpoint", url],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    reader = _client(port, tmp_path / "read.json", "read")
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    try:
        gw = subprocess.run([sys.executable, "-m", "hrsg_bringup.cli", "gateway", *common,
                             "--endpoint", url, "--mode", "shadow", "--duration", "12",
                             "--no-respawn", "--live", str(port)],
                            env=env, capture_output=True, text=True, timeout=300)
        assert gw.returncode == 0, (gw.stdout + gw.stderr)[-3000:]
        reader.wait(timeout=60)
    finally:
        for proc in (reader, dcs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
    read = json.loads((tmp_path / "read.json").read_text())
    assert read["decodeErrors"] == []
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for m in read["messages"]:
        by_topic.setdefault(m["topic"], []).append(m["msg"])
    meas = by_topic.get(names.TOPIC_MEASUREMENT, [])
    assert meas and all(m["source"] == 3 for m in meas)          # SOURCE_LIVE
    states = {h["state"] for h in by_topic.get(names.LIVE_HANDOVER, [])}
    assert states - {"none"}, f"no handover state from the gateway: {states}"
    modes = by_topic.get(names.LIVE_MODE, [])
    assert modes and all(m["shadow"] for m in modes)
    assert names.TOPIC_TRUTH not in by_topic                      # no ground truth from a DCS


@pytest.mark.slow
def test_the_run_goes_on_when_the_live_view_dies(tmp_path: Path) -> None:
    """SIGKILL of the live node during a realtime run: one warning, the run completes valid."""
    import re
    import threading

    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "hrsg_bringup.cli", "run", "--scenario", "short_test",
         "--mode", "realtime", "--rate", "10", "--set", "duration_s=80", "--no-respawn",
         "--live", str(port), "--no-compare", "--no-plots", "--out", str(tmp_path / "run")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout or []), daemon=True)
    reader.start()
    try:
        pid = None
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            text = "".join(lines)
            found = re.search(r"started hrsg_live \(pid (\d+)\)", text)
            if found and "plant started" in text:    # the data flows
                pid = int(found.group(1))
                break
            time.sleep(0.1)
        assert pid is not None, "".join(lines)[-3000:]
        os.kill(pid, signal.SIGKILL)
        assert proc.wait(timeout=240) == 0, "".join(lines)[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    out = "".join(lines)
    assert "hrsg_live exited with status -9" in out and "goes on without it" in out, out[-3000:]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["valid"] is True
