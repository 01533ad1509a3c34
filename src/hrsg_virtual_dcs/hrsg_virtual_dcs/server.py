"""The virtual DCS's OPC UA server (asyncua): the tags of config/dcs_opcua.yaml over a VirtualDcs.

Every cycle (``dt_s / rate`` wall seconds) :meth:`DcsServer.tick` reads what the gateway wrote
(``RemoteOut``, ``Heartbeat``), steps the :class:`~hrsg_virtual_dcs.dcs.VirtualDcs` and
publishes every tag in its engineering unit with StatusCode Good and the source timestamp of the
cycle. The x2 transmitter (TT-502.PV) is served only when the scenario's plant has one
(:attr:`DcsServer.serves_x2`).

Address space per OPC UA Part 8 (``AnalogItemType`` with ``0:EngineeringUnits`` and
``0:EURange``; DataTypes of :func:`hrsg_dcs_gateway.tagmap.served_type` unless ``data_types``
says otherwise, :func:`check_data_types`). Clients may write only ``RemoteOut``, ``Heartbeat``
and the advisory tags, and only as a ``gateway`` user (:mod:`hrsg_virtual_dcs.security`);
:attr:`DcsServer.writes` counts the accepted client writes per tag, :attr:`DcsServer.refused`
the refused ones per tag and StatusCode. Security (default): only Basic256Sha256 +
SignAndEncrypt; ``insecure=True`` (tests only) offers only the unsecured endpoint and prints a
warning. Fault injection for tests: :meth:`DcsServer.inject` (StatusCode, stale, NaN).

The address space in full: docs/method-notes.md, "Beside a DCS", ``hrsg_virtual_dcs/server.py``.
"""
from __future__ import annotations

import asyncio
import sys
import time
from collections import Counter
from collections.abc import Mapping
from datetime import UTC, datetime
from typing import Any, cast

from asyncua import ua
from asyncua.common.callback import CallbackType
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

from hrsg_core.config import ConfigError
from hrsg_core.names import SIGNAL_X2
from hrsg_core.unece import UNECE_NAMESPACE, eu_information
from hrsg_dcs_gateway.advisory import NO_VALVE_CLASS
from hrsg_dcs_gateway.bridge import node_id, variant_of
from hrsg_dcs_gateway.security import SERVER_URI, Pki
from hrsg_dcs_gateway.tagmap import (
    ACTIVE_WRITE_KEYS,
    DEFAULT_TYPES,
    FLOAT_TYPES,
    INTEGER_KEYS,
    OpcUaTagMap,
    TagSpec,
    allowed_types,
)
from hrsg_virtual_dcs.dcs import SETPOINT_RANGE_C, VirtualDcs
from hrsg_virtual_dcs.security import (
    ROLE_GATEWAY,
    AnonymousGateway,
    PasswordUsers,
    SecuredServer,
    TrustList,
    WritePolicy,
)

INSECURE_WARNING = ("WARNING: virtual DCS with an UNSECURED endpoint (--insecure): no "
                    "encryption, no authentication. For tests only; never beside a plant.")
_INT_VARIANTS = {ua.VariantType.Int16, ua.VariantType.Int32, ua.VariantType.UInt16,
                 ua.VariantType.UInt32}
_FLOAT_VARIANTS = {ua.VariantType.Float, ua.VariantType.Double}
_INITIAL: dict[str, Any] = {"mode": "LOCAL", "permissive": False, "heartbeat": 0, "health": 0,
                            "valve_class": NO_VALVE_CLASS}


#: Keys that are not AnalogItemType variables (no unit, no EURange): those with fixed DataTypes.
NON_ANALOG_KEYS: tuple[str, ...] = tuple(DEFAULT_TYPES)
#: Integer DataTypes the virtual DCS can serve an integer key in.
SERVED_INT_TYPES: tuple[str, ...] = ("Int16", "Int32", "UInt16", "UInt32")


def check_data_types(tags: OpcUaTagMap, types: Mapping[str, str],
                     option: str = "--data-type") -> dict[str, ua.VariantType]:
    """``{key: type name}`` -> VariantTypes; a key is a measured signal (x1_c, d1, ...) or a
    block/advisory key of ``tags``, the type one the tag map allows for it
    (:func:`~hrsg_dcs_gateway.tagmap.allowed_types`) that the server can serve: integer keys
    :data:`SERVED_INT_TYPES`, analog keys Float/Double; the mode and permissive keep
    String/Boolean. ConfigError else."""
    keys = ({*tags.measurements, *tags.optional, *tags.block, *tags.advisory}
            - {"mode", "permissive"})
    out: dict[str, ua.VariantType] = {}
    for key, name in types.items():
        if key not in keys:
            raise ConfigError(option, f"{key}={name}", f"unknown key {key!r} (allowed: "
                                                       f"{sorted(keys)})")
        servable = SERVED_INT_TYPES if key in INTEGER_KEYS else FLOAT_TYPES
        allowed = tuple(t for t in allowed_types(key) if t in servable)
        if name not in allowed:
            raise ConfigError(option, f"{key}={name}", f"{key} may be served as one of "
                                                       f"{list(allowed)}")
        out[key] = getattr(ua.VariantType, name)
    return out


def eu_range(key: str, spec: TagSpec, tags: OpcUaTagMap) -> tuple[float, float]:
    """EURange of an analog tag in its own unit: the map's ``range`` (our unit, converted),
    else 0..100 for "%", 0..1 for phi_hat, the script's setpoint range for the setpoint and
    [TI-402 low, TI-401 high] (spray water .. inlet steam) for the attemperator outlet (x2_hat,
    the x2 transmitter x2_c)."""
    m = tags.measurements
    ours: tuple[float, float] | None = spec.range
    if ours is None:
        if spec.unit.strip() == "%":
            return 0.0, 100.0
        if key == "phi_hat":
            return 0.0, 1.0
        if key == "setpoint":
            ours = SETPOINT_RANGE_C
        elif (key in ("x2_hat", SIGNAL_X2) and m["d5"].range is not None
              and m["d4"].range is not None):
            ours = (m["d5"].range[0], m["d4"].range[1])
        elif m["x1_c"].range is not None:
            ours = m["x1_c"].range
        else:
            return -1e9, 1e9
    lo, hi = spec.from_ours(ours[0]), spec.from_ours(ours[1])
    return min(lo, hi), max(lo, hi)


def extra_node(i: int) -> str:
    """Node id of the i-th extra variable (``extra_tags``: a large DCS namespace)."""
    return f"EXTRA.{i:04d}"


def _now() -> ua.DateTime:
    return cast(ua.DateTime, datetime.now(UTC))


class DcsServer:
    """asyncua server over a :class:`VirtualDcs` (module docstring); run inside one event loop."""

    def __init__(self, dcs: VirtualDcs, tags: OpcUaTagMap, endpoint: str, *,
                 pki: Pki | None = None, insecure: bool = False, rate: float = 1.0,
                 extra_tags: int = 0, data_types: Mapping[str, str] | None = None) -> None:
        if pki is None and not insecure:
            raise ValueError("a secured server needs a PKI directory (or insecure=True)")
        self.dcs, self.tags, self.endpoint = dcs, tags, endpoint
        self.pki, self.insecure, self.rate = pki, insecure, rate
        self.extra_tags = extra_tags
        self.types = check_data_types(tags, data_types or {})
        #: the map has an x2 tag and the scenario's plant that transmitter: the node is served
        self.serves_x2 = SIGNAL_X2 in tags.optional and dcs.scenario.sensor.x2_measured
        self.writes: Counter[str] = Counter()
        self.refused: Counter[tuple[str, str]] = Counter()   # (node, StatusCode name)
        self.policy = WritePolicy()
        self.server = SecuredServer(self.policy)
        self.trust: TrustList | None = None
        self._nodes: dict[str, Any] = {}          # node id string -> asyncua Node
        self._by_key: dict[str, TagSpec] = {}
        self._inject: dict[str, dict[str, Any]] = {}
        self.ns = 0
        self.published_at = 0.0                   # wall time the last publish ended
        #: if a list: every accepted client write as (node id, wall time, value) (benchmark)
        self.write_log: list[tuple[str, float, Any]] | None = None

    def variant(self, key: str) -> ua.VariantType:
        """The DataType a block/advisory key or measured signal is served as."""
        if key in self.types:
            return self.types[key]
        return variant_of(key)

    async def _add_variable(self, parent: ua.NodeId, key: str, spec: TagSpec,
                            writable: bool) -> Any:
        vt = self.variant(key)
        init = _INITIAL.get(key, 0.0)
        value = ua.Variant(int(init) if vt in _INT_VARIANTS else
                           float(init) if vt in _FLOAT_VARIANTS else init, vt)
        analog = key not in NON_ANALOG_KEYS
        item = ua.AddNodesItem()
        item.RequestedNewNodeId = node_id(spec.node, self.ns)
        item.BrowseName = ua.QualifiedName(spec.node, self.ns)
        item.NodeClass = ua.NodeClass.Variable
        item.ParentNodeId = parent
        item.ReferenceTypeId = ua.NodeId(ua.Int32(ua.ObjectIds.Organizes))
        item.TypeDefinition = ua.NodeId(ua.Int32(ua.ObjectIds.AnalogItemType if analog
                                                 else ua.ObjectIds.BaseDataVariableType))
        attrs = ua.VariableAttributes()
        attrs.DisplayName = ua.LocalizedText(spec.node)
        attrs.Description = ua.LocalizedText(spec.tag if spec.tag != spec.node else spec.node)
        attrs.DataType = ua.NodeId(ua.Int32(getattr(ua.ObjectIds, vt.name)))
        attrs.Value = value
        attrs.ValueRank = ua.ValueRank.Scalar
        access = ua.AccessLevel.CurrentRead.mask | (ua.AccessLevel.CurrentWrite.mask
                                                    if writable else 0)
        attrs.AccessLevel = attrs.UserAccessLevel = access
        item.NodeAttributes = attrs
        session = self.server.iserver.isession
        (res,) = await session.add_nodes([item])
        res.StatusCode.check()
        var = self.server.get_node(res.AddedNodeId)
        if analog:
            uid, display, description = eu_information(spec.unit) if spec.unit else (-1, "", "")
            eu = ua.EUInformation(NamespaceUri=UNECE_NAMESPACE, UnitId=uid,
                                  DisplayName=ua.LocalizedText(display),
                                  Description=ua.LocalizedText(description))
            lo, hi = eu_range(key, spec, self.tags)
            for name, val, dtype in (("EngineeringUnits", eu, ua.ObjectIds.EUInformation),
                                     ("EURange", ua.Range(lo, hi), ua.ObjectIds.Range)):
                await var.add_property(node_id(f"{spec.node}.{name}", self.ns),
                                       ua.QualifiedName(name, 0), val,
                                       ua.VariantType.ExtensionObject, dtype)
        return var

    async def start(self) -> None:
        """Build the address space and listen on ``endpoint``; OSError if it cannot."""
        srv = self.server
        srv.allow_remote_admin(False)
        if self.pki is not None and not self.insecure:
            self.pki.require(self.pki.cert, self.pki.key, self.pki.users)
            srv.iserver.set_user_manager(PasswordUsers(self.pki.users))
        else:
            srv.iserver.set_user_manager(AnonymousGateway())
        await srv.init()
        srv.set_endpoint(self.endpoint)
        srv.set_server_name("hrsg virtual DCS (synthetic)")
        await srv.set_application_uri(SERVER_URI)
        if self.insecure:
            print(INSECURE_WARNING, file=sys.stderr, flush=True)
            srv.set_security_policy([ua.SecurityPolicyType.NoSecurity])
            srv.set_identity_tokens([ua.AnonymousIdentityToken])
        else:
            assert self.pki is not None
            srv.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
            srv.set_identity_tokens([ua.UserNameIdentityToken])
            await srv.load_certificate(str(self.pki.cert))
            await srv.load_private_key(str(self.pki.key))
            self.trust = TrustList(self.pki.trusted)
            await self.trust.refresh()
            srv.iserver.trust, srv.iserver.secured = self.trust, True
            srv.set_certificate_validator(CertificateValidator(
                CertificateValidatorOptions.TIME_RANGE | CertificateValidatorOptions.URI
                | CertificateValidatorOptions.TRUSTED | CertificateValidatorOptions.PEER_CLIENT,
                self.trust.store))
        self.ns = await srv.register_namespace(self.tags.namespace_uri)
        folder = await srv.nodes.objects.add_folder(node_id("HRSG", self.ns), "HRSG")
        keyed = ([(s.signal, s) for s in self.tags.measurements.values()]
                 + ([(SIGNAL_X2, self.tags.optional[SIGNAL_X2])] if self.serves_x2 else [])
                 + list(self.tags.block.items()) + list(self.tags.advisory.items()))
        gateway_keys = set(ACTIVE_WRITE_KEYS) | set(self.tags.advisory)   # every mapped one
        for key, spec in keyed:
            var = await self._add_variable(folder.nodeid, key, spec, key in gateway_keys)
            if key in gateway_keys:
                self.policy.allow(ROLE_GATEWAY, [var.nodeid])
            self._nodes[spec.node] = var
            self._by_key[key] = spec
        for i in range(self.extra_tags):   # a large namespace, for the benchmark
            node = extra_node(i)
            self._nodes[node] = await folder.add_variable(node_id(node, self.ns), node, 0.0)
        srv.subscribe_server_callback(CallbackType.PostWrite, self._on_write)
        await srv.start()
        await self.publish()

    def _on_write(self, event: Any, dispatcher: Any) -> None:
        if not event.is_external:   # the server's own writes (status, clock)
            return
        now = time.time()
        results = event.response_params or []
        for i, item in enumerate(event.request_params.NodesToWrite):
            ident = str(item.NodeId.Identifier)
            code = results[i] if i < len(results) else None
            if code is None or not code.is_good():
                self.refused[(ident, code.name if code is not None else "(none)")] += 1
                continue
            self.writes[ident] += 1
            if self.write_log is not None:
                self.write_log.append((ident, now, item.Value.Value.Value))

    def refused_writes(self) -> dict[str, dict[str, int]]:
        """Refused client writes: ``{node: {StatusCode name: count}}``."""
        out: dict[str, dict[str, int]] = {}
        for (node, code), n in sorted(self.refused.items()):
            out.setdefault(node, {})[code] = n
        return out

    def inject(self, node: str, *, status: str | None = None, stale: bool | None = None,
               nan: bool | None = None) -> None:
        """Test fault on one tag: StatusCode name (e.g. ``BadSensorFailure``; ``Good`` clears),
        frozen source timestamp (``stale``), value NaN (``nan``)."""
        d = self._inject.setdefault(node, {})
        if status is not None:
            d["status"] = status
        if stale is not None:
            d["stale_ts"] = _now() if stale else None
        if nan is not None:
            d["nan"] = nan

    def clear_injections(self) -> None:
        """Every tag back to Good, live timestamps, real values."""
        self._inject.clear()

    def writes_outside_advisory(self) -> int:
        """Client writes to any tag that is not an advisory tag."""
        advisory = {s.node for s in self.tags.advisory.values()}
        return sum(n for node, n in self.writes.items() if node not in advisory)

    async def _write(self, spec: TagSpec, value: Any, vt: ua.VariantType) -> None:
        inj = self._inject.get(spec.node, {})
        ts = inj.get("stale_ts") or _now()
        if inj.get("nan") and vt in _FLOAT_VARIANTS:
            value = float("nan")
        code = getattr(ua.StatusCodes, inj.get("status") or "Good")
        dv = ua.DataValue(ua.Variant(value, vt), ua.StatusCode(code), SourceTimestamp=ts,
                          ServerTimestamp=_now())
        await self.server.write_attribute_value(self._nodes[spec.node].nodeid, dv)

    async def publish(self) -> None:
        """Write every DCS-owned tag from the DCS state (tag units, source timestamp now)."""
        d, m = self.dcs, self.dcs.meas
        values: dict[str, float] = {"x1_c": m.x1_c, **{f"d{i}": v for i, v in
                                                       enumerate(m.d.as_tuple(), start=1)},
                                    "u_cmd_kg_s": m.u_cmd_kg_s, "valve_pos_kg_s": m.valve_pos_kg_s}
        for signal, spec in self.tags.measurements.items():
            await self._write(spec, spec.from_ours(values[signal]), self.variant(signal))
        if self.serves_x2:
            x2 = self.tags.optional[SIGNAL_X2]
            await self._write(x2, x2.from_ours(m.x2_c), self.variant(SIGNAL_X2))
        b = self.tags.block
        await self._write(b["pid_output"], b["pid_output"].from_ours(d.pid_out_kg_s),
                          self.variant("pid_output"))
        await self._write(b["setpoint"], b["setpoint"].from_ours(d.setpoint_c()),
                          self.variant("setpoint"))
        await self._write(b["mode"], d.block.mode, ua.VariantType.String)
        await self._write(b["permissive"], bool(d.permissive), ua.VariantType.Boolean)
        if self.extra_tags:
            dv = ua.DataValue(ua.Variant(float(d.meas.sample_index), ua.VariantType.Double),
                              SourceTimestamp=_now(), ServerTimestamp=_now())
            for i in range(self.extra_tags):
                await self.server.write_attribute_value(self._nodes[extra_node(i)].nodeid, dv)
        self.published_at = time.time()

    async def read_gateway_inputs(self) -> None:
        """Copy ``RemoteOut``, ``Heartbeat`` and the advisory phi_hat, health and (if mapped)
        valve class and leak from the address space into the DCS (its record)."""
        b = self.tags.block
        ro = await self._nodes[b["remote_out"].node].read_data_value()
        hb = await self._nodes[b["heartbeat"].node].read_value()
        good = ro.StatusCode is None or ro.StatusCode.is_good()
        raw = ro.Value.Value if ro.Value is not None else None
        number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
        self.dcs.remote_out_kg_s = (b["remote_out"].to_ours(float(raw))
                                    if good and number and raw is not None else float("nan"))
        self.dcs.heartbeat = int(hb) if isinstance(hb, int) else 0
        phi = await self._nodes[self.tags.advisory["phi_hat"].node].read_value()
        self.dcs.phi_hat_advisory = phi if isinstance(phi, float) else float("nan")
        adv = self.tags.advisory
        health = await self._nodes[adv["health"].node].read_value()
        self.dcs.health_advisory = health if isinstance(health, int) else 0
        if "valve_class" in adv:
            code = await self._nodes[adv["valve_class"].node].read_value()
            self.dcs.valve_class_advisory = code if isinstance(code, int) else NO_VALVE_CLASS
        if "valve_leak" in adv:
            leak = await self._nodes[adv["valve_leak"].node].read_value()
            self.dcs.valve_leak_advisory_kg_s = (adv["valve_leak"].to_ours(leak)
                                                 if isinstance(leak, float) else float("nan"))

    async def tick(self) -> None:
        """One DCS cycle: gateway inputs -> :meth:`VirtualDcs.step` -> publish."""
        await self.read_gateway_inputs()
        self.dcs.step()
        await self.publish()

    async def run(self, stop: asyncio.Event | None = None) -> None:
        """Tick every ``dt_s / rate`` wall seconds until the scenario ends or ``stop`` is set."""
        period = self.dcs.plant.dt_s / self.rate
        next_t = time.monotonic() + period
        while not self.dcs.done and not (stop is not None and stop.is_set()):
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            next_t += period
            await self.tick()

    async def stop(self) -> None:
        await self.server.stop()
