"""``hrsg bench --dcs``: DCS tag change -> ``RemoteOut`` written, over secured loopback OPC UA.

Per configuration (dt 1 s at rate 1 and 10; the 14 subscribed gateway tags alone and with 500
extra subscribed variables that change every cycle): the virtual DCS publishes a scan; a
responder polling the bridge as the gateway node does (every tenth of the period) writes the
new TI-501 value to ``RemoteOut`` as soon as every measurement tag of the scan arrived; the
server stamps the write. Latency = write received - scan published (wall clock, one machine).
The ROS graph between the gateway and the controller is not in this figure (``--graph``).
"""
from __future__ import annotations

import asyncio
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_dcs_gateway.bridge import BridgeConfig, OpcUaBridge, variant_of
from hrsg_dcs_gateway.security import Pki, read_credentials
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs
from hrsg_virtual_dcs.pki import init_pki
from hrsg_virtual_dcs.server import DcsServer, extra_node

CONFIGS: tuple[tuple[float, int, int], ...] = ((1.0, 0, 20), (10.0, 0, 100), (1.0, 500, 20),
                                                 (10.0, 500, 100))   # rate, extra tags, cycles


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def measure(pki_root: Path, rate: float, extra: int, cycles: int) -> dict[str, Any]:
    """Latency percentiles (ms) of one configuration (module docstring)."""
    tags = load_opcua_tag_map()
    url = f"opc.tcp://127.0.0.1:{_free_port()}/hrsg/"
    sc = load_scenario(resolve_scenario("short_test"), [f"duration_s={cycles + 5}",
                                                         "warmup_s=1"])
    srv = DcsServer(VirtualDcs(sc), tags, url, pki=Pki(pki_root, "server"), rate=rate,
                    extra_tags=extra)
    srv.write_log = []
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    asyncio.run_coroutine_threadsafe(srv.start(), loop).result(60)
    client = Pki(pki_root, "client")
    period = sc.dt_s / rate
    bridge = OpcUaBridge(BridgeConfig(url, tags, client, read_credentials(client),
                                      period_s=min(0.1, period / 5),
                                      extra_nodes=tuple(extra_node(i) for i in range(extra))))
    bridge.start()
    published: dict[float, float] = {}
    x1 = tags.measurements["x1_c"]
    nodes = [s.node for s in tags.measurements.values()]
    stop = threading.Event()

    def respond() -> None:
        last = -np.inf
        while not stop.is_set():
            snap = bridge.snapshot()
            if all(n in snap for n in nodes):
                newest = min(snap[n].source_ts_s for n in nodes)
                value = snap[x1.node].value
                if newest > last and isinstance(value, float):
                    last = newest
                    bridge.write(tags.block["remote_out"], value, variant_of("remote_out"))
            time.sleep(max(0.002, period / 10))

    responder = threading.Thread(target=respond, daemon=True)
    responder.start()
    try:
        for _ in range(cycles):
            time.sleep(period)
            asyncio.run_coroutine_threadsafe(srv.tick(), loop).result(30)
            published[float(x1.from_ours(srv.dcs.meas.x1_c))] = srv.published_at
        time.sleep(period + 0.5)
    finally:
        stop.set()
        responder.join(2)
        bridge.stop()
        asyncio.run_coroutine_threadsafe(srv.stop(), loop).result(30)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
    node = tags.block["remote_out"].node
    lat = np.array([(t - published[v]) * 1e3 for n, t, v in srv.write_log
                    if n == node and v in published])
    out: dict[str, Any] = {"dt_s": sc.dt_s, "rate": rate, "subscribed_tags":
                           len(tags.read_tags()) + extra, "cycles": cycles, "n": int(lat.size)}
    if lat.size:
        out.update(p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)),
                   max_ms=float(lat.max()))
    return out


def section_dcs_latency(opt: Any) -> dict[str, Any]:
    """Every configuration of :data:`CONFIGS` (secured: Basic256Sha256 SignAndEncrypt)."""
    with tempfile.TemporaryDirectory(prefix="hrsg-dcs-bench-") as tmp:
        root = init_pki(Path(tmp) / "pki")
        runs = [measure(root, rate, extra, cycles) for rate, extra, cycles in CONFIGS]
    return {"security": "Basic256Sha256 SignAndEncrypt", "runs": runs,
            "path": "DCS publish -> subscription -> bridge poll -> RemoteOut write received"}


SECTIONS = {"dcs_latency": section_dcs_latency}
