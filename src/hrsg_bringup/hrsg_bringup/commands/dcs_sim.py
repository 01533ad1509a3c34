"""``hrsg dcs-sim``: the virtual DCS, an OPC UA server on loopback (synthetic data).

::

    hrsg dcs-sim --scenario NAME [--endpoint opc.tcp://127.0.0.1:4840/hrsg/] [--pki DIR |
        --insecure] [--rate R] [--set key=value] [--shed-timeout S] [--permissive]
        [--script FILE] [--extra-tags N] [--out DIR]

Runs :class:`hrsg_virtual_dcs.server.DcsServer` over :class:`hrsg_virtual_dcs.dcs.VirtualDcs`
until the scenario ends (or SIGINT), then prints the summary (IAE etc. of the TRUE outlet
temperature, sheds, client writes per tag) and writes it to ``DIR/dcs_summary.json``, with
one row per cycle in ``DIR/dcs_trace.csv``.
``--permissive`` switches the operator permissive on at t = 0; ``--script`` schedules operator
actions (YAML list of ``{t_s, permissive}`` / ``{t_s, setpoint_c}``). ``--insecure``: test
only, warns at every start. Exit 2 for a bad argument or file, before the server starts.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from hrsg_core.config import ConfigError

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
    p.add_argument("--out", type=Path, default=None, help="write dcs_summary.json here")


def check_endpoint(url: str) -> None:
    """ConfigError unless ``url`` is opc.tcp on a loopback host with a port."""
    u = urlparse(url)
    if u.scheme != "opc.tcp" or u.hostname not in ("127.0.0.1", "localhost") or not u.port:
        raise ConfigError("--endpoint", url, "must be opc.tcp://127.0.0.1:PORT/... (loopback)")


async def serve(server: Any) -> None:
    """Start ``server``, run it to the scenario end or SIGINT/SIGTERM, stop it."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    await server.start()
    print(f"hrsg dcs-sim: serving {server.endpoint} "
          f"({'UNSECURED' if server.insecure else 'Basic256Sha256 SignAndEncrypt'}); "
          f"scenario {server.dcs.scenario.name}, SYNTHETIC data", flush=True)
    try:
        await server.run(stop)
    finally:
        await server.stop()


def main(args: argparse.Namespace) -> int:
    from hrsg_dcs_gateway.security import Pki
    from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
    from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
    from hrsg_virtual_dcs.dcs import VirtualDcs, load_operator_script
    from hrsg_virtual_dcs.server import DcsServer

    prog = "hrsg dcs-sim"
    try:
        check_endpoint(args.endpoint)
        if not 0.01 <= args.rate <= 1000.0:
            raise ConfigError("--rate", str(args.rate), "must be in [0.01, 1000]")
        if not 0 <= args.extra_tags <= 100000:
            raise ConfigError("--extra-tags", str(args.extra_tags), "must be in [0, 100000]")
        if args.pki is None and not args.insecure:
            raise ConfigError("--pki", "(missing)", "a secured server needs --pki DIR (create it "
                              "with `hrsg dcs-pki init DIR`); --insecure is for tests only")
        pki = Pki(args.pki, "server") if args.pki is not None else None
        if pki is not None and not args.insecure:
            pki.require(pki.cert, pki.key, pki.users)
        script = load_operator_script(args.script) if args.script is not None else []
        scenario = load_scenario(resolve_scenario(args.scenario), list(args.overrides))
        dcs = VirtualDcs(scenario, shed_timeout_s=args.shed_timeout, script=script,
                         permissive=args.permissive)
        server = DcsServer(dcs, load_opcua_tag_map(), args.endpoint, pki=pki,
                           insecure=args.insecure, rate=args.rate, extra_tags=args.extra_tags)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        asyncio.run(serve(server))
    except OSError as exc:
        print(f"{prog}: error: cannot serve {args.endpoint}: {exc}", file=sys.stderr)
        return 2
    summary = dcs.summary()
    summary["client_writes"] = dict(server.writes)
    summary["client_writes_outside_advisory"] = server.writes_outside_advisory()
    text = json.dumps(summary, indent=1)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "dcs_summary.json").write_text(text + "\n", encoding="utf-8")
        dcs.record.write_csv(args.out / "dcs_trace.csv")
    return 0
