"""``hrsg gateway``: observer, PINN and controller beside a DCS, through the OPC UA gateway node.

::

    hrsg gateway --endpoint URL --mode shadow|active [--pki DIR | --insecure] [--record BAG]
        [--tag-map FILE] [--scenario NAME] [--rate R] [--duration S] [--confirm-timeout S]
        [--no-respawn] [--domain-id N] [--plant FILE] [--diagnosis]

Starts ``hrsg_observer``, ``hrsg_pinn``, ``hrsg_controller`` and ``hrsg_dcs_gateway`` (and the
recorder with ``--record``) through :class:`hrsg_ros.session.GraphSession`, realtime only, with
respawn on unless ``--no-respawn``. ``shadow``: the controller publishes only its recommendation
and the gateway writes only advisory tags. ``active`` refuses ``--insecure``. Runs until
``--duration`` wall seconds have passed (0: until SIGINT). Credentials:
:mod:`hrsg_dcs_gateway.security` (file or environment, never argv). Arguments, tag map, PKI,
credentials and ``--record`` are checked before any process starts (:func:`preflight`), the
server's mapped nodes before any node is configured (:func:`check_server`).
Exit 2 for a bad argument, a domain in use, a refused connection or tag map, a refused write or
an unconfirmed handover (one line with what to fix), 1 when a node fails for good, 0 otherwise.

The options and checks in full: docs/method-notes.md, "Beside a DCS",
``hrsg_bringup/commands/gateway.py``.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import math
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from hrsg_bags.provenance import SYNTHETIC, data_kind
from hrsg_bringup.live_option import add_live_argument, live_address
from hrsg_bringup.plant_option import add_plant_argument, apply_plant_argument
from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.rundir import check_new_dir
from hrsg_dcs_gateway.security import (
    SERVER_URI,
    Pki,
    check_endpoint,
    read_credentials,
    secret_mode_problems,
)
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import load_scenario, resolve_scenario
from hrsg_ros.isolation import claim_domain
from hrsg_ros.procs import ManagedProcess

COMMAND = "gateway"
HELP = "run observer, PINN and controller beside a DCS over OPC UA (shadow or active mode)"
GRAPH_NODES: dict[str, str] = {
    names.NODE_OBSERVER: "hrsg_observer.node",
    names.NODE_PINN: "hrsg_pinn.node",
    names.NODE_CONTROLLER: "hrsg_controller.node",
    names.NODE_GATEWAY: "hrsg_dcs_gateway.node",
}
RECORDED_TOPICS: tuple[str, ...] = (names.TOPIC_MEASUREMENT, names.TOPIC_STATE,
                                    names.TOPIC_FAULT, names.TOPIC_COMMAND,
                                    names.TOPIC_RECOMMENDATION, names.TOPIC_CLOCK,
                                    names.TOPIC_DIAGNOSTICS)


def graph_nodes(diagnosis: bool) -> dict[str, str]:
    """Node name -> module of the gateway's graph, in bring-up order (the gateway last)."""
    from hrsg_ros.session import DIAGNOSIS_NODE  # lazy: rclpy

    nodes = dict(GRAPH_NODES)
    if not diagnosis:
        return nodes
    gateway = nodes.pop(names.NODE_GATEWAY)
    return nodes | {DIAGNOSIS_NODE[0]: DIAGNOSIS_NODE[1], names.NODE_GATEWAY: gateway}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--endpoint", required=True, help="opc.tcp URL of the DCS server")
    p.add_argument("--mode", choices=("shadow", "active"), default="shadow",
                   help="shadow (default): advisory tags only; active: RemoteOut + Heartbeat "
                        "while the DCS reports RemotePermissive")
    p.add_argument("--pki", type=Path, default=None, help="PKI directory (hrsg dcs-pki init)")
    p.add_argument("--insecure", action="store_true",
                   help="TEST ONLY: no security (refused with --mode active)")
    p.add_argument("--record", type=Path, default=None,
                   help="record a bag to this directory (must not exist)")
    p.add_argument("--tag-map", type=Path, default=None,
                   help="the site's OPC UA tag map (default config/dcs_opcua.yaml; docs/dcs.md)")
    p.add_argument("--confirm-timeout", type=float, default=10.0,
                   help="active: the DCS must report the block REMOTE within this (sim s) of "
                        "the first handover write, else the gateway stops (exit 2)")
    p.add_argument("--scenario", default="pareh_sar_valve_degradation_1h",
                   help="setpoint schedule and sample period for the controller")
    p.add_argument("--rate", type=float, default=1.0, help="simulated s per wall s (as the DCS)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="wall seconds to run (0: until SIGINT)")
    p.add_argument("--command-timeout", type=float, default=3.0,
                   help="a controller command older than this (sim s) stops the heartbeat")
    p.add_argument("--no-respawn", action="store_true", help="do not restart a node that exits")
    p.add_argument("--max-respawns", type=int, default=3)
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--connect-timeout", type=float, default=60.0)
    p.add_argument("--diagnosis", action="store_true",
                   help="also run the valve diagnosis node (beyond the paper); the advisory "
                        "health tag then carries the valve's level")
    add_plant_argument(p)

    add_live_argument(p)


def run_parameters(args: argparse.Namespace, scenario_file: Path, dt_s: float,
                   epoch_s: float) -> dict[str, Any]:
    """The run's ros__parameters (node sections win over config/graph.yaml's ``/**``)."""
    rt = {"timing_mode": names.REALTIME}
    doc: dict[str, dict[str, Any]] = {
        names.NODE_OBSERVER: dict(rt),
        names.NODE_PINN: dict(rt),
        names.NODE_CONTROLLER: dict(rt, scenario=str(scenario_file), controller="smc",
                                    shadow=args.mode == "shadow"),
        names.NODE_GATEWAY: dict(rt, use_sim_time=False, endpoint=args.endpoint, mode=args.mode,
                                 pki=str(args.pki.resolve()) if args.pki else "",
                                 insecure=bool(args.insecure),
                                 tag_map=str(args.tag_map.resolve()) if args.tag_map else "",
                                 dt_s=float(dt_s), rate=float(args.rate), epoch_s=float(epoch_s),
                                 command_timeout_s=float(args.command_timeout),
                                 confirm_timeout_s=float(args.confirm_timeout)),
    }
    if args.diagnosis:
        from hrsg_ros.session import add_diagnosis  # lazy: rclpy

        add_diagnosis(doc, dict(rt, scenario=str(scenario_file)))
    return {node: {"ros__parameters": values} for node, values in doc.items()}


def is_virtual_dcs(pki: Path | None) -> bool:
    """True if the pinned server certificate is the virtual DCS's (its data are synthetic)."""
    if pki is None:
        return False
    from cryptography import x509  # lazy: cryptography

    cert = x509.load_der_x509_certificate(Pki(pki, "client").pinned_server_cert.read_bytes())
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return False
    return SERVER_URI in san.get_values_for_type(x509.UniformResourceIdentifier)


def _check(args: argparse.Namespace) -> None:
    if args.mode == "active" and args.insecure:
        raise ConfigError("--insecure", "--mode active", "active mode refuses an unsecured "
                          "endpoint: drop --insecure and pass --pki DIR (hrsg dcs-pki init DIR)")
    if args.pki is None and not args.insecure:
        raise ConfigError("--pki", "(missing)", "pass --pki DIR (hrsg dcs-pki init DIR); "
                          "--insecure is for tests in shadow mode only")
    for flag, value, lo, hi in (("--rate", args.rate, 0.01, 1000.0),
                                ("--duration", args.duration, 0.0, 1e9),
                                ("--command-timeout", args.command_timeout, 0.01, 3600.0),
                                ("--confirm-timeout", args.confirm_timeout, 0.1, 3600.0),
                                ("--connect-timeout", args.connect_timeout, 1.0, 3600.0)):
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ConfigError(flag, str(value), f"must be a number in [{lo:g}, {hi:g}]")
    if args.max_respawns < 0:
        raise ConfigError("--max-respawns", str(args.max_respawns), "must be >= 0")

    check_endpoint(args.endpoint)
    if args.record is not None:
        check_new_dir(args.record)


def preflight(args: argparse.Namespace, say: Any) -> Any:
    """The checks that need neither a ROS process nor the server (module docstring): the tag
    map, PKI files, credentials and their modes; returns the BridgeConfig for
    :func:`check_server`. ConfigError names what to fix. Shadow mode warns (``say``) about a
    secret others may read."""
    from hrsg_dcs_gateway.bridge import BridgeConfig  # lazy: asyncua

    tags = load_opcua_tag_map(args.tag_map, load_model_config().valve.u_max_kg_s)
    pki = Pki(args.pki, "client") if args.pki is not None else None
    creds = None
    if pki is not None and not args.insecure:
        pki.require(pki.cert, pki.key, pki.pinned_server_cert)
        creds = read_credentials(pki)
        problems = secret_mode_problems(pki)
        if problems and args.mode == "active":
            raise ConfigError(problems[0].split(" has mode")[0], "(file mode)",
                              "readable or writable by others: " + "; ".join(problems)
                              + " (active mode refuses it)")
        for problem in problems:
            say(f"hrsg gateway: WARNING: {problem}")
    return BridgeConfig(args.endpoint, tags, pki, creds, bool(args.insecure))


def check_server(cfg: Any, timeout_s: float) -> None:
    """One connection with the full check of every mapped node (a server still starting is
    waited for ``timeout_s``), then disconnect; ConfigError naming the endpoint and what to
    fix."""
    from hrsg_dcs_gateway.bridge import BridgeError, OpcUaBridge  # lazy: asyncua

    bridge = OpcUaBridge(cfg)
    try:
        bridge.start(timeout_s=timeout_s)
    except BridgeError as exc:
        raise ConfigError("--endpoint", cfg.endpoint, str(exc)) from None
    bridge.stop()


def main(args: argparse.Namespace) -> int:
    from hrsg_harness.preflight import check_domain_id  # lazy: startup
    from hrsg_ros.session import (  # lazy: rclpy
        GraphError,
        GraphSession,
        Interrupted,
        Respawner,
        Signals,
        TransitionError,
        add_checkpoints,
        child_environment,
        dump_parameters,
        node_argv,
        params_files,
        requested_domain,
    )

    prog = "hrsg gateway"
    if apply_plant_argument(args, prog):
        return 2
    try:
        _check(args)
        requested = requested_domain(check_domain_id(args.domain_id))
        scenario_file = resolve_scenario(args.scenario)
        scenario = load_scenario(scenario_file)

        live = live_address(args, prog)
        claim = claim_domain(requested, share_option=None)
    except (ConfigError, RuntimeError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    epoch = time.time()
    with claim, tempfile.TemporaryDirectory(prefix="hrsg-gateway-") as tmp, Signals() as sigs:
        try:
            bridge_cfg = preflight(args, print)
        except (ConfigError, RuntimeError) as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        # the server check runs while the node processes start (they import for seconds);
        # no node is configured before it passed, their output is held until then
        server_ok: concurrent.futures.Future[None] = concurrent.futures.Future()

        def run_check() -> None:
            try:
                check_server(bridge_cfg, float(args.connect_timeout))
                server_ok.set_result(None)
            except BaseException as exc:   # handed to the main thread
                server_ok.set_exception(exc)

        threading.Thread(target=run_check, name="dcs-check", daemon=True).start()
        held: list[str] = []
        released: list[bool] = []
        lock = threading.Lock()

        def say(line: str) -> None:
            with lock:
                if released:
                    print(line, flush=True)
                else:
                    held.append(line)
        run_file = Path(tmp) / "run_params.yaml"
        doc = run_parameters(args, scenario_file, scenario.dt_s, epoch)
        if not args.no_respawn:  # a respawned PINN or diagnosis resumes from its checkpoint
            add_checkpoints(doc, list(graph_nodes(args.diagnosis)), tmp)
        run_file.write_text(dump_parameters(doc), encoding="utf-8")
        env = child_environment(claim.domain_id, respawn=not args.no_respawn)
        files = params_files(run_file)
        say(f"{prog}: {args.mode} mode, {args.endpoint}, setpoints of {scenario.name}, "
            f"rate {args.rate:g}, {claim.describe()}")
        session = GraphSession(prog, names.NODE_GATEWAY_SESSION, claim.domain_id, sigs, say,
                               connect_timeout_s=args.connect_timeout)
        fatal = watch_fatal(session.node)
        try:
            nodes = graph_nodes(args.diagnosis)
            for name, module in nodes.items():
                session.add(ManagedProcess(name, node_argv(module, files), env, echo=say))
            if args.record is not None:
                from hrsg_recorder import recorder as bag_recorder  # lazy: rclpy

                synthetic = is_virtual_dcs(args.pki)
                custom = {SYNTHETIC: str(synthetic).lower(), "hrsg_data": data_kind(synthetic),
                          "hrsg_source": f"OPC UA {args.endpoint} ({args.mode} mode)"}
                topics = [*RECORDED_TOPICS,
                          *((names.TOPIC_VALVE_HEALTH,) if args.diagnosis else ())]
                session.add(ManagedProcess(names.NODE_RECORDER, bag_recorder.command(
                    args.record, topics, custom_data=custom, report_links=False), env,
                    echo=say), last=True)
            if live is not None:
                from hrsg_live import node as live_node  # lazy: rclpy

                session.add(ManagedProcess(names.NODE_LIVE, live_node.command(
                    live, str(scenario_file)), env, echo=say), last=True, optional=True)
            session.launch()
            while not server_ok.done():
                session.spin_once(0.1)
                session.check("while the DCS connection was checked")
            try:
                server_ok.result()
            except (ConfigError, RuntimeError) as exc:
                print(f"{prog}: error: {exc}", file=sys.stderr)
                return 2
            with lock:
                released.append(True)
                for line in held:
                    print(line, flush=True)
            session.bring_up()
            session.flowing = True        # the DCS drives the data from here on
            if not args.no_respawn:
                session.respawner = Respawner(
                    session, list(nodes), 1.0, args.max_respawns,
                    lambda p, status, n: {"node": p.name, "status": status, "count": n},
                    lambda rec, p: None)
            say(f"{prog}: graph up after {time.monotonic() - session.t0:.1f} s")
            end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
            while time.monotonic() < end:
                session.spin_once(0.1)
                session.check("while running beside the DCS")
                if fatal:
                    print(f"{prog}: error: {fatal[0]}", file=sys.stderr)
                    return 2
        except Interrupted:
            say(f"{prog}: interrupted; stopping")
        except TransitionError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        except GraphError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 1
        finally:
            session.close()
    return 0


def watch_fatal(node: Any) -> list[str]:
    """A list that gets the gateway's ``fatal`` text (/diagnostics, status
    ``hrsg_dcs_gateway: dcs``) as soon as it reports one."""
    from diagnostic_msgs.msg import DiagnosticArray  # lazy: rclpy

    from hrsg_ros.qos import diagnostics_qos  # lazy: rclpy

    got: list[str] = []
    name = f"{names.NODE_GATEWAY}: dcs"

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == name and not got:
                got.extend(kv.value for kv in st.values if kv.key == "fatal")

    node.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS, on_diag,
                             diagnostics_qos())
    return got
