"""The virtual DCS's address space as OPC UA Part 8 says: AnalogItemType variables with
``0:EngineeringUnits`` (UNECE EUInformation) and ``0:EURange``, DataTypes as configured; read
with a secured asyncua client over loopback (real server, real PKI in tmp_path)."""
from __future__ import annotations

import asyncio
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from hrsg_core.config import ConfigError
from hrsg_core.unece import UNECE_NAMESPACE, eu_information, unit_id
from hrsg_dcs_gateway.security import CLIENT_URI, Pki, read_credentials
from hrsg_dcs_gateway.tagmap import allowed_types, load_opcua_tag_map
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import SETPOINT_RANGE_C, VirtualDcs
from hrsg_virtual_dcs.pki import init_pki
from hrsg_virtual_dcs.server import NON_ANALOG_KEYS, DcsServer, check_data_types


def test_unece_unit_ids():
    assert unit_id("CEL") == 4408652 and unit_id("P1") == 20529
    assert eu_information("degC") == (4408652, "°C", "degree Celsius")
    assert eu_information("deg F")[0] == unit_id("FAH")
    assert eu_information("K*kg/s") == (-1, "K*kg/s", "K*kg/s")


def test_data_type_options_are_checked():
    tags = load_opcua_tag_map()
    assert check_data_types(tags, {"heartbeat": "Int16", "x1_c": "Float"}) == {
        "heartbeat": ua.VariantType.Int16, "x1_c": ua.VariantType.Float}
    for bad in ({"heartbeat": "Float"}, {"x1_c": "Int32"}, {"mode": "Int32"},
                {"nope": "Double"}, {"heartbeat": "Int64"}, {"valve_class": "UInt32"},
                {"valve_class": "UInt16"}):
        with pytest.raises(ConfigError, match="--data-type"):
            check_data_types(tags, bad)
    # what the server may serve is what the tag map allows (one table: hrsg_dcs_gateway.tagmap)
    for key in (*tags.block, *tags.advisory, "x1_c"):
        if key in ("mode", "permissive"):
            continue
        for name in ("Int16", "Int32", "UInt16", "UInt32", "Float", "Double"):
            try:
                check_data_types(tags, {key: name})
            except ConfigError:
                continue
            assert name in allowed_types(key), (key, name)


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[tuple[DcsServer, Path, str, Any]]:
    pki = init_pki(tmp_path_factory.mktemp("pki"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        url = f"opc.tcp://127.0.0.1:{s.getsockname()[1]}/hrsg/"
    sc = load_scenario(resolve_scenario("short_test"), ["duration_s=100", "warmup_s=10",
                                                        "sensor.x2_measured=true"])
    srv = DcsServer(VirtualDcs(sc), load_opcua_tag_map(), url, pki=Pki(pki, "server"),
                    data_types={"setpoint": "Float"})
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    asyncio.run_coroutine_threadsafe(srv.start(), loop).result(30)
    yield srv, pki, url, loop
    asyncio.run_coroutine_threadsafe(srv.stop(), loop).result(30)
    loop.call_soon_threadsafe(loop.stop)
    thread.join(5)


def browse_all(url: str, pki: Path, tags: Any) -> dict[str, dict[str, Any]]:
    """Per mapped node: type definition, DataType, EngineeringUnits, EURange (None if absent)."""
    async def go() -> dict[str, dict[str, Any]]:
        side = Pki(pki, "client")
        c = Client(url, timeout=8)
        c.application_uri = CLIENT_URI
        await c.set_security(SecurityPolicyBasic256Sha256, str(side.cert), str(side.key),
                             server_certificate=str(side.pinned_server_cert))
        user, password = read_credentials(side)
        c.set_user(user)
        c.set_password(password)
        await c.connect()
        try:
            ns = await c.get_namespace_index(tags.namespace_uri)
            out: dict[str, dict[str, Any]] = {}
            for spec in tags.all_tags():
                node = c.get_node(ua.NodeId(spec.node, ns))
                row: dict[str, Any] = {
                    "typedef": (await node.read_type_definition()),
                    "datatype": await node.read_data_type()}
                for prop in ("EngineeringUnits", "EURange"):
                    try:
                        child = await node.get_child(ua.QualifiedName(prop, 0))
                        row[prop] = await child.read_value()
                    except ua.UaStatusCodeError:
                        row[prop] = None
                out[spec.node] = row
            return out
        finally:
            await c.disconnect()
    return asyncio.run(go())


def test_analog_items_carry_standard_units_and_ranges(served):
    srv, pki, url, _ = served
    tags = srv.tags
    rows = browse_all(url, pki, tags)
    keyed = {**{s.signal: s for s in tags.measurements.values()}, **tags.optional, **tags.block,
             **tags.advisory}
    analog = ua.NodeId(ua.ObjectIds.AnalogItemType)
    for key, spec in keyed.items():
        row = rows[spec.node]
        if key in NON_ANALOG_KEYS:
            assert row["typedef"] == ua.NodeId(ua.ObjectIds.BaseDataVariableType), key
            assert row["EngineeringUnits"] is None and row["EURange"] is None, key
            continue
        assert row["typedef"] == analog, key
        eu = row["EngineeringUnits"]
        assert isinstance(eu, ua.EUInformation), key
        assert eu.NamespaceUri == UNECE_NAMESPACE
        assert (eu.UnitId, eu.DisplayName.Text) == eu_information(spec.unit)[:2], key
        rng = row["EURange"]
        assert isinstance(rng, ua.Range) and rng.Low < rng.High, key
    m, b = tags.measurements, tags.block
    assert rows[m["x1_c"].node]["EngineeringUnits"].UnitId == 4408652
    assert rows[m["d1"].node]["EngineeringUnits"].UnitId == unit_id("E18")       # t/h
    assert rows[m["d3"].node]["EngineeringUnits"].UnitId == -1                  # K*kg/s
    r = rows[m["x1_c"].node]["EURange"]
    assert (r.Low, r.High) == m["x1_c"].range
    x2 = tags.optional["x2_c"]                  # the x2 transmitter (sensor.x2_measured)
    r = rows[x2.node]["EURange"]
    assert (r.Low, r.High) == x2.range and rows[x2.node]["typedef"] == analog
    assert rows[x2.node]["EngineeringUnits"].UnitId == 4408652                   # degC
    r = rows[m["u_cmd_kg_s"].node]["EURange"]
    assert (r.Low, r.High) == (0.0, 100.0)                                      # % of range
    r = rows[b["setpoint"].node]["EURange"]
    assert (r.Low, r.High) == SETPOINT_RANGE_C
    assert rows[b["setpoint"].node]["datatype"] == ua.NodeId(ua.ObjectIds.Float)
    assert rows[b["heartbeat"].node]["datatype"] == ua.NodeId(ua.ObjectIds.UInt32)
    assert rows[b["mode"].node]["datatype"] == ua.NodeId(ua.ObjectIds.String)


def test_float_setpoint_is_published_as_float(served):
    srv, _, _, loop = served
    node = srv._nodes[srv.tags.block["setpoint"].node]
    dv = asyncio.run_coroutine_threadsafe(node.read_data_value(), loop).result(10)
    assert dv.Value.VariantType == ua.VariantType.Float and dv.StatusCode.is_good()
