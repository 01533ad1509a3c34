"""Test only: the field I/O behind an OPC UA DCS server, as an I/O card is (synthetic plant).

An asyncua client of role ``field`` (:func:`add_field_side`) connected to the DCS server; every
cycle of ``dt_s / rate`` wall seconds it reads ``FC-601.OUT`` (the valve command the DCS sends
to the field), steps the plant simulator (:class:`hrsg_plant_sim.plant.Plant`, the one home of
the model equations) over the interval with it, and writes the new sample's measurements (x1,
d1..d7, valve position, and the x2 transmitter where the scenario measures x2) in one Write
with the cycle's SourceTimestamp. The DCS keeps its own block logic (mode, FC-601.OUT).

    python _field_io.py --endpoint URL --pki DIR --scenario NAME [--set K=V ...] --rate R
                        --trace OUT.csv

The trace (SYNTHETIC) has one row per plant sample: ``t_s`` (plant time), ``x1_true_c``,
``x2_true_c``, ``x1_meas_c``, ``x2_meas_c``, ``u_read_kg_s`` (FC-601.OUT as read, applied over
the interval that ends at the row's sample; NaN for sample 0). Prints ``{"event": "done",
"samples": n}`` at the scenario's end; exit 2 with one line on a refused write.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import secrets
import shutil
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from hrsg_core.names import SIGNAL_X2
from hrsg_dcs_gateway.bridge import node_id
from hrsg_dcs_gateway.security import Pki
from hrsg_dcs_gateway.tagmap import OpcUaTagMap, TagSpec, load_opcua_tag_map
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario

FIELD_SIDE = "field"
FIELD_USER = "hrsg-field-io"
FIELD_URI = "urn:hrsg-ftc:field-io:client"


def add_field_side(root: Path) -> Pki:
    """Give the PKI under ``root`` (``hrsg dcs-pki init``) a field I/O side: its own application
    certificate (trusted by the server), the pinned server certificate and a user of role
    ``field`` in the server's users.json (credentials in ``field/credentials``, 0600)."""
    from hrsg_virtual_dcs.pki import hash_password, make_app_cert

    field, server = Pki(root, FIELD_SIDE), Pki(root, "server")
    der = make_app_cert(field, "hrsg field I/O (test)", FIELD_URI, server=False)
    (server.trusted / "field_io.der").write_bytes(der)
    shutil.copy(Pki(root, "client").pinned_server_cert, field.pinned_server_cert)
    password = secrets.token_urlsafe(24)
    users = json.loads(server.users.read_text())
    users[FIELD_USER] = {**hash_password(password), "role": "field"}
    for path, text in ((server.users, json.dumps(users, indent=1)),
                       (field.credentials, f"{FIELD_USER}\n{password}\n")):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
    return field


def field_tags(tags: OpcUaTagMap, x2_measured: bool) -> list[tuple[str, TagSpec]]:
    """(signal, tag) of every measurement the field writes: all mapped ones but the valve block
    output (the DCS's), plus the x2 transmitter where the plant has one."""
    out = [(sig, spec) for sig, spec in tags.measurements.items() if sig != "u_cmd_kg_s"]
    if x2_measured and SIGNAL_X2 in tags.optional:
        out.append((SIGNAL_X2, tags.optional[SIGNAL_X2]))
    return out


async def run(args: argparse.Namespace) -> int:
    tags = load_opcua_tag_map()
    scenario = load_scenario(resolve_scenario(args.scenario), args.set)
    plant = Plant(scenario, load_model_config())
    pki = Pki(args.pki, FIELD_SIDE)
    user, password = pki.credentials.read_text().splitlines()[:2]
    client = Client(args.endpoint, timeout=30.0)
    client.application_uri = FIELD_URI
    await client.set_security(SecurityPolicyBasic256Sha256, str(pki.cert), str(pki.key),
                              server_certificate=str(pki.pinned_server_cert),
                              mode=ua.MessageSecurityMode.SignAndEncrypt)
    client.set_user(user)
    client.set_password(password)
    await client.connect()
    rows: list[tuple[float, ...]] = []
    try:
        ns = await client.get_namespace_index(tags.namespace_uri)
        out_spec = tags.measurements["u_cmd_kg_s"]
        out_node = client.get_node(node_id(out_spec.node, ns))
        written = field_tags(tags, scenario.sensor.x2_measured)
        ids = [node_id(spec.node, ns) for _, spec in written]
        period = plant.dt_s / args.rate
        u_read = math.nan
        next_t = time.monotonic()
        while True:
            meas, truth = plant.measure()
            ours = {"x1_c": meas.x1_c, "valve_pos_kg_s": meas.valve_pos_kg_s,
                    SIGNAL_X2: meas.x2_c,
                    **{f"d{i}": v for i, v in enumerate(meas.d.as_tuple(), start=1)}}
            stamp = datetime.now(UTC)
            dvs = [ua.DataValue(ua.Variant(spec.from_ours(ours[sig]), ua.VariantType.Double),
                                SourceTimestamp=stamp) for sig, spec in written]
            for (sig, spec), code in zip(written, await client.uaclient.write_attributes(
                    ids, dvs, ua.AttributeIds.Value)):
                if not code.is_good():
                    print(f"field I/O: error: the DCS refused the write of {spec.node} "
                          f"({sig}): {code.name}", file=sys.stderr, flush=True)
                    return 2
            rows.append((truth.t_s, truth.x1_c, truth.x2_c, meas.x1_c, meas.x2_c, u_read))
            if plant.done:
                break
            next_t += period
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))
            raw = await out_node.read_value()
            u_read = out_spec.to_ours(float(raw))
            plant.apply(u_read)
    finally:
        await client.disconnect()
        lines = ["# SYNTHETIC data (hrsg plant simulator behind a test DCS's field I/O)",
                 "t_s,x1_true_c,x2_true_c,x1_meas_c,x2_meas_c,u_read_kg_s"]
        lines += [",".join(repr(float(v)) for v in r) for r in rows]
        Path(args.trace).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(json.dumps({"event": "done", "samples": len(rows)}), flush=True)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--pki", required=True, type=Path)
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--trace", required=True, type=Path)
    return asyncio.run(run(ap.parse_args()))


if __name__ == "__main__":
    sys.exit(main())
