"""The virtual DCS server of the OPC UA unit tests, in its own event-loop thread.

A :class:`~hrsg_virtual_dcs.server.DcsServer` over ``short_test`` (100 s, permissive on) on a
free loopback port; it ticks only when the test says so. Synthetic data.
"""
from __future__ import annotations

import asyncio
import socket
import threading
from pathlib import Path
from typing import Any

from hrsg_dcs_gateway.security import Pki
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs
from hrsg_virtual_dcs.server import DcsServer


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ServerThread:
    """A DcsServer in its own event loop thread; ticks only when the test says so.

    ``pki_root`` None only with ``insecure=True``; ``port`` None: a free one; ``overrides``
    (scenario ``key=value``) and ``tag_map`` (a file; None: config/dcs_opcua.yaml) change the
    plant and the map; ``kw`` goes to DcsServer (e.g. ``data_types``)."""

    def __init__(self, pki_root: Path | None, port: int | None = None, insecure: bool = False,
                 overrides: tuple[str, ...] = (), tag_map: Path | None = None,
                 **kw: Any) -> None:
        self.url = f"opc.tcp://127.0.0.1:{port if port is not None else free_port()}/hrsg/"
        self.tags = load_opcua_tag_map(tag_map)
        sc = load_scenario(resolve_scenario("short_test"),
                           ["duration_s=100", "warmup_s=10", *overrides])
        self.dcs = VirtualDcs(sc, permissive=True)
        self.server = DcsServer(self.dcs, self.tags, self.url, insecure=insecure,
                                pki=Pki(pki_root, "server") if pki_root else None, **kw)
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.call(self.server.start())

    def call(self, coro: Any, timeout: float = 30.0) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            self.call(self.server.tick())

    def server_writes(self) -> dict[str, int]:
        """Client writes per tag the server counted."""
        return dict(self.server.writes)

    def stop(self) -> None:
        self.call(self.server.stop())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
