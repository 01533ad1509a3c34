"""asyncua client in its own thread, bridged to synchronous callers (the rclpy node).

The event loop runs in a daemon thread; callers never block on the network:
:meth:`OpcUaBridge.snapshot` copies the newest values (a lock, no I/O) and :meth:`OpcUaBridge.write`
schedules a write with :func:`asyncio.run_coroutine_threadsafe` and returns at once.

* Connect: Basic256Sha256 + SignAndEncrypt, the server certificate PINNED from
  ``client/trusted/server.der``, user name + password; ``insecure=True`` (tests only).
* At every connect every tag of the map must exist on the server (an ``if_present`` tag
  may be absent: :attr:`OpcUaBridge.absent`, not subscribed) with a DataType the map
  allows, the EngineeringUnits (UNECE UnitId, else display name) of the map's unit and an
  EURange the map's ranges fit (:func:`check_nodes`, :func:`compare_node`); else
  :class:`BridgeError` names the tag, what the map expects and what the server has, and
  nothing is written.
* Values arrive by subscription into the newest-value table; a lost connection clears it and
  the bridge reconnects. Writes use the DataType the server reported at connect (:func:`encode`).
* The first write the server answers with a StatusCode that is not Good latches
  :attr:`OpcUaBridge.refused` (tag and StatusCode): every later write is dropped (except those
  marked ``after_refusal``, the health tag's ERROR).

Connect and subscription in full: docs/method-notes.md, "Beside a DCS",
``hrsg_dcs_gateway/bridge.py``.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import hashlib
import logging
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from hrsg_core import units
from hrsg_core.config import ConfigError
from hrsg_dcs_gateway import tagmap
from hrsg_dcs_gateway.quality import TagValue
from hrsg_dcs_gateway.security import CLIENT_URI, Pki
from hrsg_dcs_gateway.tagmap import FLOAT_TYPES, INT_LIMITS, OpcUaTagMap, TagSpec


class BridgeError(RuntimeError):
    """The DCS connection failed in a way the user must fix (message says what)."""


#: asyncua / OPC UA failures at connect -> what the user should fix.
_HINTS: dict[str, str] = {
    "BadUserAccessDenied": "the server refused the user name or password: check "
                           "client/credentials or $HRSG_OPCUA_USER/$HRSG_OPCUA_PASSWORD",
    "BadIdentityTokenRejected": "the server refused the user token: check the credentials",
    "BadIdentityTokenInvalid": "the server refused the user token: check the credentials",
    "BadCertificateUntrusted": "the server does not trust the gateway certificate: add "
                               "client/cert.der to the server's trusted client certificates "
                               "(the virtual DCS: server/trusted/; most servers put it in "
                               "their rejected folder first)",
    "BadSecurityChecksFailed": "the server refused the secure channel: add client/cert.der to "
                               "the server's trusted client certificates (the virtual DCS: "
                               "server/trusted/; most servers put it in their rejected folder "
                               "first)",
}
_UNTRUSTED = _HINTS["BadSecurityChecksFailed"]


def node_id(ident: str, ns: int) -> ua.NodeId:
    """NodeId ``ns=<ns>;s=<ident>``."""
    return ua.NodeId(ua.String(ident), ua.Int16(ns))


def explain(exc: BaseException) -> str:
    """One line: what failed and what to fix."""
    if isinstance(exc, ConnectionRefusedError):
        return "connection refused: is the DCS server running and the endpoint right?"
    if isinstance(exc, ua.UaStatusCodeError):
        text = f"{ua.StatusCode(exc.code).name}: {exc}"
    else:
        text = f"{type(exc).__name__}: {exc}".rstrip(": ")
    for code, hint in _HINTS.items():
        if code in text:
            return f"{code}: {hint}"
    return text.splitlines()[0] if text else type(exc).__name__


def status_name(exc: BaseException) -> str:
    """The StatusCode name of an OPC UA refusal (``BadTypeMismatch``), else the exception's."""
    if isinstance(exc, ua.UaStatusCodeError):
        return str(ua.StatusCode(exc.code).name)
    return type(exc).__name__


def thumbprint(der: bytes) -> str:
    """SHA-1 thumbprint of a DER certificate (as OPC UA tools show it), hex, upper case."""
    return hashlib.sha1(der).hexdigest().upper()   # noqa: S324 (an identifier, not security)


def encode(type_name: str, value: Any) -> ua.Variant:
    """``value`` as a Variant of the OPC UA DataType ``type_name`` (Float/Double: a float;
    integer types: an integral value inside the type's limits). ValueError otherwise."""
    if type_name in FLOAT_TYPES:
        return ua.Variant(float(value), getattr(ua.VariantType, type_name))
    if type_name in INT_LIMITS:
        x = float(value)
        lo, hi = INT_LIMITS[type_name]
        if not (math.isfinite(x) and x == round(x) and lo <= x <= hi):
            raise ValueError(f"{value!r} is not an integer in [{lo}, {hi}] ({type_name})")
        return ua.Variant(int(x), getattr(ua.VariantType, type_name))
    if type_name == "Boolean":
        return ua.Variant(bool(value), ua.VariantType.Boolean)
    if type_name == "String":
        return ua.Variant(str(value), ua.VariantType.String)
    raise ValueError(f"cannot write DataType {type_name}")


def counter_modulus(type_name: str) -> int:
    """A counter of integer DataType ``type_name`` wraps to 0 after this - 1 (its maximum)."""
    return INT_LIMITS[type_name][1] + 1


def type_name_of(dt: ua.NodeId) -> str:
    """The browse name of a DataType NodeId of namespace 0 (``Double``), else its NodeId."""
    if dt.NamespaceIndex == 0 and isinstance(dt.Identifier, int):
        return str(ua.ObjectIdNames.get(dt.Identifier, dt.to_string()))
    return str(dt.to_string())


def _unit_text(eu: Any) -> str:
    name = getattr(getattr(eu, "DisplayName", None), "Text", None) or ""
    uid = int(getattr(eu, "UnitId", 0) or 0)
    code = units.unit_of_unece_id(uid)
    return f"{name!r} (UnitId {uid}" + (f" = UNECE {units.UNECE_CODES[code]})" if code else ")")


def unit_matches(map_unit: str, eu: Any) -> bool:
    """True when the server's EUInformation ``eu`` is ``map_unit``: its UnitId is a UNECE code
    of the same unit, or (a UnitId we do not know, 0 or -1) its display name is."""
    found = units.unit_of_unece_id(int(getattr(eu, "UnitId", 0) or 0))
    if found is not None:
        return units.same_unit(found, map_unit)
    name = getattr(getattr(eu, "DisplayName", None), "Text", None) or ""
    return units.same_unit(name, map_unit)


async def _nonstandard(node: Any, name: str) -> str:
    """' (it has <ns>:<name>, not the standard 0:<name>)' when such a property exists."""
    try:
        for ref in await node.get_properties():
            qn = await ref.read_browse_name()
            if qn.Name == name and qn.NamespaceIndex != 0:
                return f" (it has {qn.NamespaceIndex}:{name}, not the standard 0:{name})"
    except ua.UaStatusCodeError:
        pass
    return ""


def compare_node(spec: TagSpec, type_name: str, eu: Any | None, rng: Any | None,
                 eu_range_policy: str) -> list[str]:
    """Mismatches of one node with its tag (as 'what: expected X, found Y'): DataType in
    ``spec.types``; for a tag with a unit the 0:EngineeringUnits ``eu`` of that unit; for a tag
    with ``eu_range`` the same 0:EURange ``rng``, with ``range`` one that holds the range (in
    the tag's unit); no EURange (None) is a mismatch unless ``eu_range_policy`` is optional."""
    problems: list[str] = []
    if type_name not in spec.types:
        problems.append(f"DataType expected {'/'.join(spec.types)}, found {type_name}")
    if spec.unit:
        if eu is None:
            problems.append(f"EngineeringUnits expected {spec.unit}, found none")
        elif not unit_matches(spec.unit, eu):
            code = units.unece_code(spec.unit)
            problems.append(f"EngineeringUnits expected {spec.unit}"
                            + (f" (UNECE {code})" if code else "") + f", found {_unit_text(eu)}")
    want = spec.eu_range or spec.range_in_unit()
    if want is None:
        return problems
    if rng is None:
        if eu_range_policy != "optional":
            problems.append("EURange expected (a server without it needs eu_range: optional in "
                            "the tag map), found none")
        return problems
    lo, hi = float(rng.Low), float(rng.High)
    tol = 1e-6 * max(1.0, abs(lo), abs(hi))
    if spec.eu_range is not None:
        ok = abs(lo - want[0]) <= tol and abs(hi - want[1]) <= tol
        what = f"[{want[0]:g}, {want[1]:g}]"
    else:
        ok = lo - tol <= want[0] and want[1] <= hi + tol
        what = f"to hold the map's range [{want[0]:g}, {want[1]:g}] {spec.unit}"
    if not ok:
        problems.append(f"EURange expected {what}, found [{lo:g}, {hi:g}]")
    return problems


def _property_path(start: ua.NodeId, name: str) -> ua.BrowsePath:
    element = ua.RelativePathElement(
        ReferenceTypeId=ua.NodeId(ua.Int32(ua.ObjectIds.HasProperty)),
        IsInverse=cast(ua.Boolean, False), IncludeSubtypes=cast(ua.Boolean, True),
        TargetName=ua.QualifiedName(name, 0))
    return ua.BrowsePath(StartingNode=start, RelativePath=ua.RelativePath(Elements=[element]))


async def check_nodes(client: Client, pairs: Sequence[tuple[TagSpec, Any]],
                      eu_range_policy: str) -> tuple[dict[str, str], list[str]]:
    """({node id: DataType name}, ['tag T (node): mismatch', ...]) for every (spec, Node), in
    three requests (DataType; the 0:EngineeringUnits and 0:EURange properties; their values)."""
    ids = [node.nodeid for _, node in pairs]
    dts = await client.uaclient.read_attributes(ids, ua.AttributeIds.DataType)
    paths = [_property_path(i, name) for i in ids for name in ("EngineeringUnits", "EURange")]
    found = await client.uaclient.translate_browsepaths_to_nodeids(paths)
    prop_ids = [r.Targets[0].TargetId if r.StatusCode.is_good() and r.Targets else None
                for r in found]
    present = [pid for pid in prop_ids if pid is not None]
    values = (await client.uaclient.read_attributes(present, ua.AttributeIds.Value)
              if present else [])
    by_id = {pid.to_string(): (dv.Value.Value if dv.Value is not None else None)
             for pid, dv in zip(present, values)}
    types: dict[str, str] = {}
    problems: list[str] = []
    for i, (spec, node) in enumerate(pairs):
        dv = dts[i]
        type_name = (type_name_of(dv.Value.Value) if dv.Value is not None
                     and isinstance(dv.Value.Value, ua.NodeId) else "unknown")
        eu_id, rng_id = prop_ids[2 * i], prop_ids[2 * i + 1]
        eu = by_id.get(eu_id.to_string()) if eu_id is not None else None
        rng = by_id.get(rng_id.to_string()) if rng_id is not None else None
        types[spec.node] = type_name
        for p in compare_node(spec, type_name, eu, rng, eu_range_policy):
            if "found none" in p:
                p += await _nonstandard(node, p.split(" ", 1)[0])
            problems.append(f"tag {spec.tag} ({spec.node}): {p}")
    return types, problems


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
        # asyncua's own log lines (warnings, tracebacks of a lost session) stay out of the
        # output: the bridge says what failed in one line (BridgeError, last_error, refused)
        logging.getLogger("asyncua").setLevel(logging.CRITICAL + 1)
        self.cfg = cfg
        self._lock = threading.Lock()
        self._latest: dict[str, TagValue] = {}
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="opcua", daemon=True)
        self._stop: asyncio.Event | None = None
        self._nodes: dict[str, Any] = {}
        self._task: concurrent.futures.Future[None] | None = None
        self._client: Client | None = None
        #: node id -> the DataType name the server reported at connect
        self.data_types: dict[str, str] = {}
        self.connected = threading.Event()
        self.connects = 0
        self.write_errors = 0
        self.writes = 0
        self.last_error = ""
        #: "<tag> (<node>): <StatusCode>" of the first refused write ('' while none)
        self.refused = ""

    # --- caller side ------------------------------------------------------------------------
    def start(self, timeout_s: float = 15.0) -> None:
        """Start the thread and connect (a server not listening yet is retried for
        ``timeout_s``); raises :class:`BridgeError` (what to fix) on failure."""
        self._thread.start()
        first = asyncio.run_coroutine_threadsafe(self._first_connect(timeout_s), self._loop)
        try:
            first.result(timeout_s + 3 * self.cfg.timeout_s)
        except concurrent.futures.TimeoutError:
            self.stop()
            raise BridgeError(f"no connection to {self.cfg.endpoint} within {timeout_s:g} s "
                              "(is the DCS server running and the endpoint right?)") from None
        except BridgeError:
            self.stop()
            raise
        except ConfigError as exc:
            self.stop()
            raise BridgeError(str(exc)) from None
        except Exception as exc:
            self.stop()
            raise BridgeError(explain(exc)) from None
        self._task = asyncio.run_coroutine_threadsafe(self._supervise(), self._loop)

    def snapshot(self) -> dict[str, TagValue]:
        """Copy of the newest value of every subscribed node id (empty while disconnected)."""
        with self._lock:
            return dict(self._latest)

    def data_type(self, spec: TagSpec) -> str:
        """The DataType the server reported for ``spec`` at connect (the map's first allowed
        one before any connect)."""
        return self.data_types.get(spec.node, spec.types[0])

    def write(self, spec: TagSpec, value: Any, vt: ua.VariantType | None = None, *,
              after_refusal: bool = False) -> bool:
        """Schedule a write of ``value`` in the server's DataType of the tag (no timestamps;
        ``vt``, if given, must be that type); False when nothing was scheduled: not connected,
        or a write was refused before (unless ``after_refusal``)."""
        return self.write_sequence([(spec, value)], vt, after_refusal=after_refusal)

    def write_sequence(self, items: Sequence[tuple[TagSpec, Any]],
                       vt: ua.VariantType | None = None, *, after_refusal: bool = False) -> bool:
        """Schedule writes one after the other; the first refused one ends the sequence (so a
        heartbeat never follows a refused RemoteOut). Returns as :meth:`write`."""
        if not self.connected.is_set() or (self.refused and not after_refusal):
            return False
        coded = []
        for spec, value in items:
            try:
                variant = encode(self.data_type(spec), value)
            except ValueError as exc:
                self._refuse(spec, f"not written: {exc}")
                return False
            if vt is not None and variant.VariantType != vt:
                raise ValueError(f"{spec.tag}: the server's DataType is {self.data_type(spec)}, "
                                 f"not {vt.name}")
            coded.append((spec, variant))
        fut = asyncio.run_coroutine_threadsafe(self._write_all(coded), self._loop)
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

    def _refuse(self, spec: TagSpec, why: str) -> None:
        if not self.refused:
            self.refused = f"{spec.tag} (node {spec.node}): {why}"

    def _write_done(self, fut: concurrent.futures.Future[Any]) -> None:
        exc = fut.exception()
        if exc is not None:   # not a StatusCode (those are in refused): the link failed
            self.write_errors += 1
            self.last_error = explain(exc)

    async def _write_all(self, items: Sequence[tuple[TagSpec, ua.Variant]]) -> None:
        for spec, variant in items:
            try:
                await self._nodes[spec.node].write_attribute(ua.AttributeIds.Value,
                                                             ua.DataValue(variant))
            except ua.UaStatusCodeError as exc:
                self.write_errors += 1
                self._refuse(spec, status_name(exc))
                self.last_error = f"write refused: {self.refused}"
                return
            self.writes += 1

    async def _first_connect(self, timeout_s: float) -> None:
        """Connect; a server not listening yet is retried until ``timeout_s``; a refusal
        (security, tags) fails at once, a timeout of the secure channel after a look at the
        server's endpoints says what to fix."""
        self._stop = asyncio.Event()
        deadline = self._loop.time() + timeout_s
        while True:
            try:
                await self._connect()
                return
            except (OSError, TimeoutError) as exc:
                refused = isinstance(exc, ConnectionRefusedError)
                if not refused and not self.cfg.insecure:
                    await self._diagnose(exc)
                if self._loop.time() + 0.5 > deadline:
                    if refused:
                        raise BridgeError(f"no OPC UA server listening at {self.cfg.endpoint} "
                                          f"(connection refused for {timeout_s:g} s): is the "
                                          "DCS server running and the endpoint right?") from None
                    raise
                await asyncio.sleep(0.5)
            except (BridgeError, ConfigError):
                raise
            except Exception as exc:
                if not self.cfg.insecure:
                    await self._diagnose(exc)
                raise

    async def _diagnose(self, exc: BaseException) -> None:
        """After a failed secured connect: the server's endpoints (a discovery request on an
        unsecured channel, compared only) -> BridgeError naming what to fix, or nothing."""
        cfg = self.cfg
        pinned_path = cfg.pki.pinned_server_cert if cfg.pki is not None else None
        try:
            probe = Client(cfg.endpoint, timeout=cfg.timeout_s)
            endpoints = await probe.connect_and_get_server_endpoints()
        except Exception:   # the server is not reachable at all: the caller's error stands
            return
        secured = [e for e in endpoints
                   if e.SecurityPolicyUri == SecurityPolicyBasic256Sha256.URI
                   and e.SecurityMode == ua.MessageSecurityMode.SignAndEncrypt]
        if not secured:
            offered = sorted({f"{e.SecurityPolicyUri.rsplit('#', 1)[-1]}/{e.SecurityMode.name}"
                              for e in endpoints})
            raise BridgeError(f"{cfg.endpoint} offers no Basic256Sha256 SignAndEncrypt endpoint "
                              f"(offered: {', '.join(offered)}); configure the server "
                              "to offer it") from None
        if pinned_path is not None and pinned_path.exists():
            pinned = pinned_path.read_bytes()
            theirs = bytes(secured[0].ServerCertificate or b"")
            if theirs and theirs != pinned:
                raise BridgeError(
                    f"the server's certificate (SHA-1 {thumbprint(theirs)}) is not the pinned "
                    f"{pinned_path} (SHA-1 {thumbprint(pinned)}): export the DCS server's "
                    f"current certificate, check its thumbprint with the DCS administrator and "
                    f"save it as {pinned_path}") from None
        text = explain(exc)
        if any(code in text for code in ("BadCertificate", "BadSecurityChecksFailed")) or \
                isinstance(exc, (AssertionError, TimeoutError, OSError)):
            raise BridgeError(f"secure channel to {cfg.endpoint} refused ({status_name(exc)}); "
                              f"the pinned server certificate matches, so: {_UNTRUSTED}") from None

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
        try:
            await client.connect(auto_reconnect=False)
        except BaseException:
            try:
                client.disconnect_socket()
            except Exception:   # nothing was open
                pass
            raise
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
            nodes[spec.node] = client.get_node(node_id(spec.node, ns))
        names_ = await client.uaclient.read_attributes([n.nodeid for n in nodes.values()],
                                                       ua.AttributeIds.BrowseName)
        absent: list[str] = []
        for spec, dv in zip(tags.all_tags(), names_):
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                if spec.if_present:     # a plant without that transmitter
                    absent.append(spec.node)
                    del nodes[spec.node]
                    continue
                raise BridgeError(f"{tags.source}: tag {spec.tag} (node ns={ns};s={spec.node}) "
                                  f"does not exist on {self.cfg.endpoint}; fix the tag "
                                  "map") from None
        types, mismatches = await check_nodes(
            client, [(spec, nodes[spec.node]) for spec in tags.all_tags()
                     if spec.node in nodes], tags.eu_range_policy)
        if mismatches:
            more = f" (and {len(mismatches) - 3} more)" if len(mismatches) > 3 else ""
            raise BridgeError(f"{tags.source} does not match {self.cfg.endpoint}: "
                              + "; ".join(mismatches[:3]) + more
                              + "; fix the tag map or the server") from None
        for ident in self.cfg.extra_nodes:
            nodes[ident] = client.get_node(node_id(ident, ns))
        self._nodes = nodes
        self.data_types = types
        self.absent = tuple(absent)
        sub = await client.create_subscription(self.cfg.period_s * 1000.0, _Handler(self))
        # trigger on the source timestamp too: a constant value still shows it is alive
        trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
        idents = ([s.node for s in tags.read_tags() if s.node in nodes]
                  + list(self.cfg.extra_nodes))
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
INT_ADVISORY_KEYS: tuple[str, ...] = tuple(
    k for k in tagmap.INTEGER_KEYS if k in tagmap.ADVISORY_KEYS + tagmap.OPTIONAL_ADVISORY_KEYS)


def variant_of(key: str) -> ua.VariantType:
    """The OPC UA type the virtual DCS serves a signal or block/advisory key in
    (:func:`hrsg_dcs_gateway.tagmap.served_type`)."""
    return cast(ua.VariantType, getattr(ua.VariantType, tagmap.served_type(key)))
