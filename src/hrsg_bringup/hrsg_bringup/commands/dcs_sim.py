"""``hrsg dcs-sim``: the virtual DCS, an OPC UA server on loopback (synthetic data).

::

    hrsg dcs-sim --scenario NAME [--endpoint opc.tcp://127.0.0.1:4840/hrsg/] [--pki DIR |
        --insecure] [--rate R] [--set key=value] [--shed-timeout S] [--permissive]
        [--script FILE] [--extra-tags N] [--tag-map FILE] [--data-type KEY=TYPE]
        [--out DIR [--force]] [--live [HOST:]PORT]

Runs :class:`hrsg_virtual_dcs.server.DcsServer` over :class:`hrsg_virtual_dcs.dcs.VirtualDcs`
until the scenario ends (or SIGINT/SIGTERM), then prints the summary (IAE etc. of the TRUE
outlet temperature, sheds, accepted and refused client writes per tag; strict JSON, null for
no value) and writes it to ``DIR/dcs_summary.json``, with one row per cycle in
``DIR/dcs_trace.csv``. A run stopped by a signal is written too, marked ``"interrupted":
true``, and exits 128 + the signal number.
Exit 2 with one line for a bad argument or file, an unusable ``--out`` or an endpoint that
cannot be served, before the scenario runs. ``--insecure``: test only, warns at every start.
The options in full: docs/method-notes.md, "Beside a DCS", ``hrsg_bringup/commands/dcs_sim.py``.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import signal
import sys
from pathlib import Path
from typing import Any

from hrsg_bags.schemas import HRSG_TOPIC_TYPES
from hrsg_bringup.live_option import add_live_argument, live_address
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.metrics import json_safe
from hrsg_core.names import SIGNAL_X2
from hrsg_core.rundir import check_out_dir, save_run
from hrsg_dcs_gateway.security import Pki, check_endpoint
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_live.derive import NULL_WHEN_NOT_FINITE, SCHEMAS, LiveDeriver
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_virtual_dcs.dcs import VirtualDcs, load_operator_script

COMMAND = "dcs-sim"
HELP = "virtual DCS: OPC UA server over the plant simulator and the plant PID (synthetic data)"
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840/hrsg/"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True, help="scenario name or file")
    p.add_argument("--endpoint", default=DEFAULT_ENDPOINT, help="opc.tcp URL (loopback only)")
    p.add_argument("--pki", type=Path, default=None, help="PKI directory (hrsg dcs-pki init)")
    p.add_argument("--insecure", action="store_true",
                   help="TEST ONLY: unsecured endpoint, anonymous access")
    p.add_argument("--rate", type=float, default=1.0, help="simulated s per wall s")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override (repeatable)")
    p.add_argument("--shed-timeout", type=float, default=3.0,
                   help="heartbeat time-out of the valve block, DCS (sim) seconds")
    p.add_argument("--permissive", action="store_true", help="operator permissive on at t = 0")
    p.add_argument("--script", type=Path, default=None, help="operator actions (YAML)")
    p.add_argument("--extra-tags", type=int, default=0, help="extra variables (a large namespace)")
    p.add_argument("--tag-map", type=Path, default=None,
                   help="OPC UA tag map (default config/dcs_opcua.yaml)")
    p.add_argument("--data-type", dest="data_types", action="append", default=[],
                   metavar="KEY=TYPE", help="serve a tag as this DataType, e.g. heartbeat=Int32 "
                                            "(repeatable; integer tags Int16/Int32/UInt16/UInt32,"
                                            " analog tags Float/Double)")
    p.add_argument("--out", type=Path, default=None,
                   help="write dcs_summary.json and dcs_trace.csv here (new or empty directory)")
    p.add_argument("--force", action="store_true",
                   help="write into a non-empty --out (its dcs_summary.json/dcs_trace.csv are "
                        "replaced)")

    add_live_argument(p)


def parse_data_types(items: list[str]) -> dict[str, str]:
    """``["heartbeat=Int32", ...]`` -> ``{"heartbeat": "Int32"}``; ConfigError for a bad item."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, name = item.partition("=")
        if not sep or not key.strip() or not name.strip():
            raise ConfigError("--data-type", item, "must be KEY=TYPE, e.g. heartbeat=Int32")
        if key.strip() in out:
            raise ConfigError("--data-type", item, f"{key.strip()} is given twice")
        out[key.strip()] = name.strip()
    return out


#: JSON Schema of the ``--live`` channel of the valve block (one record per DCS cycle).
DCS_BLOCK_SCHEMA: dict[str, Any] = {
    "title": "hrsg_live/DcsBlock: virtual DCS valve block per cycle (SYNTHETIC data)",
    "type": "object", "properties": {
        "t_s": {"type": "number"}, "remote": {"type": "boolean"},
        "out_kg_s": {"type": "number"}, "pid_out_kg_s": {"type": "number"},
        "remote_out_kg_s": {"type": "number", "description": NULL_WHEN_NOT_FINITE},
        "heartbeat": {"type": "integer"},
        "phi_hat_advisory": {"type": "number", "description": NULL_WHEN_NOT_FINITE},
        "health_advisory": {"type": "integer"},
        "synthetic": {"type": "boolean"}}}


def attach_live(server: Any, address: Any) -> Any:
    """``--live``: after every DCS cycle, the cycle's /hrsg/measurement and /hrsg/truth (CDR,
    ros2msg schemas), the derived control error and the valve block's record
    (:data:`hrsg_core.names.LIVE_DCS_BLOCK`) go to a live-view server at ``address``; returns
    the started :class:`hrsg_live.bridge.LiveBridge` (close it after the run)."""

    from rclpy.serialization import serialize_message  # lazy: rclpy

    from hrsg_live.bridge import LiveBridge, now_ns  # lazy: startup
    from hrsg_ros import convert  # lazy: rclpy

    topics = {t: HRSG_TOPIC_TYPES[t] for t in (names.TOPIC_MEASUREMENT, names.TOPIC_TRUTH)}
    derived = {names.LIVE_CONTROL_ERROR: SCHEMAS[names.LIVE_CONTROL_ERROR],
               names.LIVE_DCS_BLOCK: DCS_BLOCK_SCHEMA}
    bridge = LiveBridge(address, topics, derived, name="hrsg-ftc virtual DCS (SYNTHETIC)")
    bridge.start()
    deriver = LiveDeriver()
    tick = server.tick

    def num(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    async def tick_and_serve() -> None:
        await tick()
        dcs, t = server.dcs, now_ns()
        bridge.offer(names.TOPIC_MEASUREMENT,
                     bytes(serialize_message(convert.measurement_to_msg(dcs.meas))), t)
        bridge.offer(names.TOPIC_TRUTH, bytes(serialize_message(convert.truth_to_msg(dcs.truth))),
                     t)
        for channel, record in deriver.on_truth(dcs.truth) + deriver.on_measurement(dcs.meas):
            bridge.offer_json(channel, record, t)
        r = dcs.record
        bridge.offer_json(names.LIVE_DCS_BLOCK, {
            "t_s": r.t_s[-1], "remote": bool(r.remote[-1]), "out_kg_s": num(r.out_kg_s[-1]),
            "pid_out_kg_s": num(r.pid_out_kg_s[-1]), "remote_out_kg_s": num(r.remote_out_kg_s[-1]),
            "heartbeat": int(r.heartbeat[-1]), "phi_hat_advisory": num(r.phi_hat_advisory[-1]),
            "health_advisory": int(r.health_advisory[-1]), "synthetic": True}, t)

    server.tick = tick_and_serve
    return bridge


def x2_served_note(server: Any) -> str:
    """One line when the x2 transmitter's tag and the scenario disagree (the map has a tag,
    not ``if_present``, the plant has no transmitter for, or the other way round: that tag is
    not served), else ''."""
    spec = server.tags.optional.get(SIGNAL_X2)
    measured = server.dcs.scenario.sensor.x2_measured
    if spec is not None and not measured and not spec.if_present:
        return (f"note: tag {spec.tag} ({spec.node}) is not served: the scenario's plant has no "
                f"x2 transmitter (--set sensor.x2_measured=true adds one)")
    if spec is None and measured:
        return (f"note: the scenario measures x2 but the tag map has no {SIGNAL_X2} tag: "
                "not served")
    return ""


async def serve(server: Any) -> int | None:
    """Start ``server``, run it to the scenario end or SIGINT/SIGTERM, stop it; returns the
    number of the signal that stopped it (None: the scenario ended)."""
    stop = asyncio.Event()
    caught: list[int] = []
    loop = asyncio.get_running_loop()

    def on_signal(sig: int) -> None:
        caught.append(sig)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal, sig)
    await server.start()
    print(f"hrsg dcs-sim: serving {server.endpoint} "
          f"({'UNSECURED' if server.insecure else 'Basic256Sha256 SignAndEncrypt'}); "
          f"scenario {server.dcs.scenario.name}, SYNTHETIC data", flush=True)
    try:
        await server.run(stop)
    finally:
        await server.stop()
    return caught[0] if caught and not server.dcs.done else None


def main(args: argparse.Namespace) -> int:
    from hrsg_virtual_dcs.security import load_users  # lazy: asyncua
    from hrsg_virtual_dcs.server import DcsServer  # lazy: asyncua

    prog = "hrsg dcs-sim"
    try:
        check_endpoint(args.endpoint, loopback=True)
        if not 0.01 <= args.rate <= 1000.0:
            raise ConfigError("--rate", str(args.rate), "must be in [0.01, 1000]")
        if not 0 <= args.extra_tags <= 100000:
            raise ConfigError("--extra-tags", str(args.extra_tags), "must be in [0, 100000]")
        if args.pki is None and not args.insecure:
            raise ConfigError("--pki", "(missing)", "a secured server needs --pki DIR (create it "
                              "with `hrsg dcs-pki init DIR`); --insecure is for tests only")
        if args.out is not None:
            check_out_dir(args.out, force=args.force)
        pki = Pki(args.pki, "server") if args.pki is not None else None
        if pki is not None and not args.insecure:
            pki.require(pki.cert, pki.key, pki.users)
            load_users(pki.users)
        scenario = load_scenario(resolve_scenario(args.scenario), list(args.overrides))
        script = (load_operator_script(args.script, scenario.duration_s)
                  if args.script is not None else [])
        dcs = VirtualDcs(scenario, shed_timeout_s=args.shed_timeout, script=script,
                         permissive=args.permissive)
        server = DcsServer(dcs, load_opcua_tag_map(args.tag_map), args.endpoint, pki=pki,
                           insecure=args.insecure, rate=args.rate, extra_tags=args.extra_tags,
                           data_types=parse_data_types(args.data_types))

        live = live_address(args, prog)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    x2_note = x2_served_note(server)
    if x2_note:
        print(f"{prog}: {x2_note}", file=sys.stderr)
    bridge = attach_live(server, live) if live is not None else None
    try:
        sig = asyncio.run(serve(server))
    except OSError as exc:
        print(f"{prog}: error: cannot serve {args.endpoint}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    finally:
        if bridge is not None:
            print(f"{prog}: live view closed " + " ".join(
                f"{k}={v}" for k, v in bridge.stats().items()), file=sys.stderr)
            bridge.close()
    summary = dcs.summary()
    summary["interrupted"] = sig is not None
    if sig is not None:
        summary["stopped_by"] = signal.Signals(sig).name
    summary["client_writes"] = dict(server.writes)
    summary["client_writes_outside_advisory"] = server.writes_outside_advisory()
    summary["client_writes_refused"] = server.refused_writes()
    text = json.dumps(json_safe(summary), indent=1, allow_nan=False)
    print(text)
    if args.out is not None:
        def write(d: Path) -> None:
            (d / "dcs_summary.json").write_text(text + "\n", encoding="utf-8")
            dcs.record.write_csv(d / "dcs_trace.csv")

        save_run(args.out, write, warn=lambda line: print(f"{prog}: {line}", file=sys.stderr))
    if sig is not None:
        print(f"{prog}: interrupted by {signal.Signals(sig).name} at t = {dcs.t_s:g} s "
              "(summary marked interrupted)", file=sys.stderr)
        return 128 + sig
    return 0
