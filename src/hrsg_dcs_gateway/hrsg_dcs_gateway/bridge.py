"""asyncua client in its own thread, bridged to synchronous callers (the rclpy node).

The event loop runs in a daemon thread; callers never block on the network:
:meth:`OpcUaBridge.snapshot` copies the newest values (a lock, no I/O) and :meth:`OpcUaBridge.write`
schedules a write with :func:`asyncio.run_coroutine_threadsafe` and returns at once.

* Connect: Basic256Sha256 + SignAndEncrypt with the gateway's certificate, the server
  certificate PINNED from ``client/trusted/server.der`` (never taken from an unsecured
  GetEndpoints reply), user name + password (:func:`hrsg_dcs_gateway.security.read_credentials`).
  ``insecure=True`` connects without security (refused by active mode, tests only).
* At the first connect every tag of the map must exist on the server, else :class:`BridgeError`
  names the tag and nothing is written.
* Values arrive by subscription (publishing interval ``period_s``; data-change trigger
  StatusValueTimestamp, so a constant value keeps its source timestamp fresh) into the
  newest-value table;
  a lost connection clears it (so nothing old looks fresh), and the bridge reconnects with
  back-off and subscribes again. Writes are DataValues without timestamps.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import math
import threading
from dataclasses import dataclass
from typing import Any

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from hrsg_dcs_gateway.quality import TagValue
from hrsg_dcs_gateway.security import CLIENT_URI, Pki
from hrsg_dcs_gateway.tagmap import OpcUaTagMap, TagSpec


class BridgeError(RuntimeError):
    """The DCS connection failed in a way the user must fix (message says what)."""


#: asyncua / OPC UA failures at connect -> what the user should fix.
_HINTS: dict[str, str] = {
    "BadUserAccessDenied": "the server refused the user name or password: check "
                           "client/credentials or $HRSG_OPCUA_USER/$HRSG_OPCUA_PASSWORD",
    "BadIdentityTokenRejected": "the server refused the user token: check the credentials",
    "BadIdentityTokenInvalid": "the server refused the user token: check the credentials",
    "BadCertificateUntrusted": "the server does not trust the gateway certificate: copy "
                               "client/cert.der into the server's trusted certificates",
    "BadSecurityChecksFailed": "the secure channel was refused: is the gateway certificate in "
                               "the server's trust list, and the pinned server certificate "
                               "client/trusted/server.der the server's current one?",
}


def node_id(ident: str, ns: int) -> ua.NodeId:
    """NodeId ``ns=<ns>;s=<ident>``."""
    return ua.NodeId(ua.String(ident), ua.Int16(ns))


def explain(exc: BaseException) -> str:
    """One line: what failed and what to fix."""
    if isinstance(exc, ConnectionRefusedError):
        return "connection refused: is the DCS server running and the endpoint right?"
    text = f"{type(exc).__name__}: {exc}"
    for code, hint in _HINTS.items():
        if code in text or code in type(exc).__name__:
            return f"{code}: {hint}"
    return text


@dataclass(frozen=True)
class BridgeConfig:
    """Endpoint, security and subscription settings of one bridge."""

    endpoint: str
    tags: OpcUaTagMap
    pki: Pki | None = None
    credentials: tuple[str, str] | None = None
    insecure: bool = False
    period_s: float = 0.1
    timeout_s: float = 4.0
    extra_nodes: tuple[str, ...] = ()     # further node ids to subscribe (large namespaces)


class _Handler:
    def __init__(self, bridge: OpcUaBridge) -> None:
        self._bridge = bridge

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        dv = data.monitored_item.Value
        ts = dv.SourceTimestamp.timestamp() if dv.SourceTimestamp is not None else math.nan
        status = dv.StatusCode.name if dv.StatusCode is not None else "Good"
        self._bridge._put(str(node.nodeid.Identifier), TagValue(val, status, ts))


class OpcUaBridge:
    """The client thread (module docstring)."""

    def __init__(self, cfg: BridgeConfig) -> None:
        self.cfg = cfg
        self._lock = threading.Lock()
        self._latest: dict[str, TagValue] = {}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua", daemon=True)
        self._stop: asyncio.Event | None = None
        self._nodes: dict[str, Any] = {}
        self._task: concurrent.futures.Future[None] | None = None
        self._client: Client | None = None
        self.connected = threading.Event()
        self.connects = 0
        self.write_errors = 0
        self.writes = 0
        self.last_error = ""

    # --- caller side ------------------------------------------------------------------------
    def start(self, timeout_s: float = 15.0) -> None:
        """Start the thread and connect (a server not up yet is retried for ``timeout_s``);
        raises :class:`BridgeError` (what to fix) on failure."""
        self._thread.start()
        first = asyncio.run_coroutine_threadsafe(self._first_connect(timeout_s), self._loop)
        try:
            first.result(timeout_s + self.cfg.timeout_s)
        except concurrent.futures.TimeoutError:
            self.stop()
            raise BridgeError(f"no connection within {timeout_s:g} s (is the DCS server running "
                              "and the endpoint right?)") from None
        except BridgeError:
            self.stop()
            raise
        except Exception as exc:
            self.stop()
            raise BridgeError(explain(exc)) from None
        self._task = asyncio.run_coroutine_threadsafe(self._supervise(), self._loop)

    def snapshot(self) -> dict[str, TagValue]:
        """Copy of the newest value of every subscribed node id (empty while disconnected)."""
        with self._lock:
            return dict(self._latest)

    def write(self, spec: TagSpec, value: Any, vt: ua.VariantType) -> bool:
        """Schedule a write (no timestamps); False when not connected (nothing scheduled)."""
        if not self.connected.is_set():
            return False
        fut = asyncio.run_coroutine_threadsafe(self._write(spec, value, vt), self._loop)
        fut.add_done_callback(self._write_done)
        return True

    def stop(self) -> None:
        """Disconnect and end the thread (idempotent)."""
        if self._task is not None:
            self._task.cancel()
            self._task = None
        if self._loop.is_running():
            async def _halt() -> None:
                if self._stop is not None:
                    self._stop.set()
                await self._disconnect()
            try:
                asyncio.run_coroutine_threadsafe(_halt(), self._loop).result(5.0)
            except Exception:   # shutting down: a failed disconnect changes nothing
                pass
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5.0)

    # --- loop side --------------------------------------------------------------------------
    def _put(self, node: str, tv: TagValue) -> None:
        with self._lock:
            self._latest[node] = tv

    def _write_done(self, fut: concurrent.futures.Future[Any]) -> None:
        if fut.exception() is not None:
            self.write_errors += 1
            self.last_error = explain(fut.exception())  # type: ignore[arg-type]
        else:
            self.writes += 1

    async def _write(self, spec: TagSpec, value: Any, vt: ua.VariantType) -> None:
        await self._nodes[spec.node].write_attribute(ua.AttributeIds.Value,
                                                     ua.DataValue(ua.Variant(value, vt)))

    async def _first_connect(self, timeout_s: float) -> None:
        """Connect; a server not listening yet is retried until ``timeout_s``, anything else
        (security, tags) fails at once."""
        self._stop = asyncio.Event()
        deadline = self._loop.time() + timeout_s
        while True:
            try:
                await self._connect()
                return
            except (TimeoutError, ConnectionRefusedError):
                if self._loop.time() + 0.5 > deadline:
                    raise
                await asyncio.sleep(0.5)

    async def _connect(self) -> None:
        cfg = self.cfg
        client = Client(cfg.endpoint, timeout=cfg.timeout_s)
        client.application_uri = CLIENT_URI
        if not cfg.insecure:
            if cfg.pki is None or cfg.credentials is None:
                raise BridgeError("a secured connection needs --pki DIR and credentials")
            p = cfg.pki
            p.require(p.cert, p.key, p.pinned_server_cert)
            await client.set_security(SecurityPolicyBasic256Sha256, str(p.cert), str(p.key),
                                      server_certificate=str(p.pinned_server_cert),
                                      mode=ua.MessageSecurityMode.SignAndEncrypt)
            client.set_user(cfg.credentials[0])
            client.set_password(cfg.credentials[1])
        await client.connect(auto_reconnect=False)
        try:
            await self._bind(client)
        except BaseException:
            await client.disconnect()
            raise
        self._client = client
        self.connects += 1
        self.connected.set()

    async def _bind(self, client: Client) -> None:
        tags = self.cfg.tags
        try:
            ns = await client.get_namespace_index(tags.namespace_uri)
        except ValueError:
            raise BridgeError(f"{tags.source}: namespace_uri {tags.namespace_uri!r} is not on "
                              f"the server {self.cfg.endpoint}") from None
        nodes: dict[str, Any] = {}
        for spec in tags.all_tags():
            node = client.get_node(node_id(spec.node, ns))
            try:
                await node.read_browse_name()
            except ua.UaStatusCodeError:
                raise BridgeError(f"{tags.source}: tag {spec.tag} (node ns={ns};s={spec.node}) "
                                  f"does not exist on {self.cfg.endpoint}; fix the tag "
                                  "map") from None
            nodes[spec.node] = node
        for ident in self.cfg.extra_nodes:
            nodes[ident] = client.get_node(node_id(ident, ns))
        self._nodes = nodes
        sub = await client.create_subscription(self.cfg.period_s * 1000.0, _Handler(self))
        # trigger on the source timestamp too: a constant value still shows it is alive
        trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
        idents = [s.node for s in tags.read_tags()] + list(self.cfg.extra_nodes)
        requests = []
        for i, ident in enumerate(idents):
            params = ua.MonitoringParameters(ClientHandle=10_000 + i, SamplingInterval=0.0,
                                             Filter=trigger, QueueSize=1, DiscardOldest=True)
            requests.append(ua.MonitoredItemCreateRequest(
                ItemToMonitor=ua.ReadValueId(NodeId=nodes[ident].nodeid,
                                             AttributeId=ua.AttributeIds.Value),
                MonitoringMode=ua.MonitoringMode.Reporting, RequestedParameters=params))
        for ident, result in zip(idents, await sub.create_monitored_items(requests)):
            if isinstance(result, ua.StatusCode):
                raise BridgeError(f"{tags.source}: cannot subscribe to node {ident}: "
                                  f"{result.name}")

    async def _disconnect(self) -> None:
        self.connected.clear()
        with self._lock:
            self._latest.clear()
        client = self._client
        self._client = None
        if client is not None:
            try:
                await client.disconnect()
            except Exception:   # the server is gone already
                pass

    async def _supervise(self) -> None:
        """Watch the session; on loss clear the values and reconnect with back-off."""
        assert self._stop is not None
        delay = 0.5
        while not self._stop.is_set():
            await asyncio.sleep(0.5)
            client = self._client
            try:
                if client is None:
                    await self._connect()
                    delay = 0.5
                else:   # probe: a dead but unclosed connection fails here
                    await asyncio.wait_for(client.nodes.server_state.read_value(),
                                           self.cfg.timeout_s)
            except BridgeError as exc:
                self.last_error = str(exc)
            except Exception as exc:   # lost: forget every value, retry
                self.last_error = explain(exc)
                await self._disconnect()
                await asyncio.sleep(delay)
                delay = min(delay * 2.0, 5.0)


#: Advisory keys whose value is an integer code (always written, never NaN).
INT_ADVISORY_KEYS: tuple[str, ...] = ("health", "valve_class")


def variant_of(key: str) -> ua.VariantType:
    """OPC UA type of a block/advisory key's value."""
    if key in INT_ADVISORY_KEYS:
        return ua.VariantType.Int32
    return {"heartbeat": ua.VariantType.UInt32}.get(key, ua.VariantType.Double)
