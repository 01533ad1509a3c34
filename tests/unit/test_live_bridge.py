"""The live view's server side without ROS: a stalled client loses messages, the loss is counted,
and offering never waits (a real foxglove-sdk server and the independent npm client)."""
from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from hrsg_live.address import LiveAddress
from hrsg_live.bridge import LiveBridge

CLIENT_DIR = Path(__file__).resolve().parents[2] / "tests" / "js" / "foxglove"
SCHEMA = {"/big": {"title": "big", "type": "object"}}


def _address() -> LiveAddress:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return LiveAddress("127.0.0.1", int(s.getsockname()[1]))


def test_a_full_queue_drops_the_oldest_and_counts_it() -> None:
    bridge = LiveBridge(_address(), {}, SCHEMA, queue_size=4)     # not started: nothing drains
    for i in range(10):
        bridge.offer("/big", b"{}", i)
    st = bridge.stats()
    assert (st["offered"], st["dropped_queue"], st["max_queued"]) == (10, 6, 4)


def test_close_forwards_what_was_queued_and_refuses_later_offers() -> None:
    bridge = LiveBridge(_address(), {}, SCHEMA)
    bridge.start()
    for i in range(5000):
        bridge.offer("/big", b"{}", i)
    final = bridge.close()
    assert (final["offered"], final["forwarded"], final["dropped_queue"]) == (5000, 5000, 0)
    bridge.offer("/big", b"{}", 5000)                 # after close: refused, not counted
    assert bridge.close() == final == {k: v for k, v in bridge.stats().items()}


def test_a_stalled_client_loses_messages_counted_and_offering_never_waits(
        tmp_path: Path) -> None:
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.fail(f"{CLIENT_DIR}/node_modules is missing: run make setup (npm ci there)")
    bridge = LiveBridge(_address(), {}, SCHEMA, backlog=16)
    bridge.start()
    client = subprocess.Popen(
        [shutil.which("node") or "node", "client.mjs", "--url", bridge.address.url, "--out",
         str(tmp_path / "stall.json"), "--mode", "stall", "--connect-timeout", "60"],
        cwd=CLIENT_DIR, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while bridge.stats()["subscriptions"] < 1:
            assert time.monotonic() < deadline, "the client never subscribed"
            time.sleep(0.05)
        payload = b'{"x": "' + b"a" * 65000 + b'"}'
        n = 3000                                  # ~195 MB: far more than socket buffers hold
        t0 = time.monotonic()
        for i in range(n):
            bridge.offer("/big", payload, i)
        offer_s = time.monotonic() - t0
        deadline = time.monotonic() + 30
        while bridge.stats()["forwarded"] < n or bridge.stats()["outbox_full_reports"] < 1:
            assert time.monotonic() < deadline, bridge.stats()
            time.sleep(0.05)
        st = bridge.stats()
    finally:
        client.send_signal(signal.SIGTERM)
        client.wait(timeout=30)
        bridge.close()
    # the stalled client's outbox overflowed and the SDK reported it; the queue lost nothing;
    # the caller never waited for the client (behaviour, not a benchmark: 3000 appends to a
    # queue take milliseconds, waiting for the client would take forever)
    assert st["outbox_full_reports"] >= 1 and st["dropped_queue"] == 0, st
    assert offer_s < 10.0, f"offering {n} messages took {offer_s:.1f} s"
    stalled = json.loads((tmp_path / "stall.json").read_text())
    assert len(stalled["messages"]) < n


def test_a_taken_port_is_an_oserror_naming_the_address() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        address = LiveAddress("127.0.0.1", int(s.getsockname()[1]))
        with pytest.raises(OSError, match=f"cannot serve {address.url}"):
            LiveBridge(address, {}, SCHEMA).start()
