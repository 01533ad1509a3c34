"""hrsg_dcs_gateway: the DCS, read and written over OPC UA, as the graph's data source (a node).

Run: ``python -m hrsg_dcs_gateway.node --ros-args --params-file config/graph.yaml
--params-file RUN.yaml`` (``hrsg gateway`` writes RUN.yaml; parameters: :data:`GATEWAY_SPECS`).
A managed lifecycle node (:class:`hrsg_ros.lifecycle.ShellNode`): ``configure`` reads the tag
map and connects (:class:`~hrsg_dcs_gateway.bridge.OpcUaBridge`; a missing tag or a refused
connection fails it with what to fix, nothing written); ``activate`` starts the cycle timer;
``deactivate`` stops it (so the heartbeat stops and the DCS sheds); ``cleanup`` disconnects.

Per DCS sample k it publishes ``/clock`` = k dt_s and ``/hrsg/measurement``, writes the advisory
tags (both modes) and, in ``active`` only, ``RemoteOut`` then ``Heartbeat`` + 1 when the
controller's command for sample k arrived and :class:`~hrsg_dcs_gateway.handover.Handover`
allows it; ``shadow`` never writes either. Subscribes ``/hrsg/valve_command`` (shadow:
``/hrsg/valve_recommendation``), ``/hrsg/state_estimate``, ``/hrsg/fault_estimate``,
``/hrsg/valve_health`` and ``/diagnostics``. Publishes status ``hrsg_dcs_gateway: dcs`` on
/diagnostics every ``diagnostics_period_s``. A refused write or an unconfirmed handover stops
every write for good: status ERROR with key ``fatal`` (``hrsg gateway`` exits 2 on it).
Never blocks in a callback: values go into fields, network I/O to the bridge's thread.

Sample timing, quality, setpoint hold and diagnostics in full: docs/method-notes.md, "Beside a
DCS", ``hrsg_dcs_gateway/node.py``.
"""
from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from hrsg_core import names
from hrsg_core.config import ConfigError
from hrsg_core.health import Level
from hrsg_core.schema import ParamSpec
from hrsg_core.signals import ValveHealth
from hrsg_dcs_gateway.advisory import advisory_health, valve_class_code
from hrsg_dcs_gateway.bridge import (
    INT_ADVISORY_KEYS,
    BridgeConfig,
    BridgeError,
    OpcUaBridge,
    counter_modulus,
)
from hrsg_dcs_gateway.handover import REFUSED, Handover, HandoverInputs
from hrsg_dcs_gateway.quality import (
    OptionalReading,
    SetpointHold,
    build_measurement,
    fresh_value,
)
from hrsg_dcs_gateway.security import Pki, read_credentials
from hrsg_dcs_gateway.tagmap import load_opcua_tag_map
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import measurement_to_msg, stamp_from_seconds, valve_health_from_msg
from hrsg_ros.entry import run_node
from hrsg_ros.lifecycle import ShellNode

MODES: tuple[str, ...] = ("shadow", "active")
DIAG_DCS = names.DIAG_DCS

#: The gateway's own parameters (besides hrsg_ros.parameters.COMMON_SHELL_SPECS).
GATEWAY_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("endpoint", "OPC UA endpoint of the DCS server, opc.tcp://host:port/path", str),
    ParamSpec("mode", "shadow: write only the advisory tags; active: also RemoteOut and "
              "Heartbeat while the DCS reports RemotePermissive", str, choices=MODES),
    ParamSpec("pki", "PKI directory (hrsg dcs-pki init): client certificate, key, pinned "
              "server certificate, credentials", str),
    ParamSpec("insecure", "TEST ONLY: connect without security (refused in active mode)", bool),
    ParamSpec("tag_map", "OPC UA tag map file ('' = config/dcs_opcua.yaml)", str),
    ParamSpec("dt_s", "sample period of the graph, s", float, 0.01, 3600.0),
    ParamSpec("rate", "simulated seconds per wall-clock second (1 = real time; the virtual DCS "
              "may run faster)", float, 0.01, 1000.0),
    ParamSpec("epoch_s", "wall time (Unix s) of sample 0; a respawned gateway continues the "
              "same sample numbering (0: the time of configure)", float, 0.0, 1e11),
    ParamSpec("command_timeout_s", "a controller command older than this (sim s) blocks the "
              "handover", float, 0.01, 3600.0),
    ParamSpec("confirm_timeout_s", "the DCS must report the block REMOTE within this (sim s) of "
              "the first handover write, else the gateway stops writing (not_confirmed)", float,
              0.1, 3600.0),
)


class GatewayNode(ShellNode):
    """OPC UA <-> graph (module docstring)."""

    def __init__(self) -> None:
        super().__init__(names.NODE_GATEWAY)
        self.bridge: OpcUaBridge | None = None

    def configure(self) -> None:
        """Parameters, tag map, security checks, connection; publishers and subscriptions."""
        p = params.declare_specs(self, params.COMMON_SHELL_SPECS + GATEWAY_SPECS)
        self._mode: str = p["mode"]
        if self._mode == "active" and p["insecure"]:
            raise ConfigError("--mode active", "insecure", "active mode refuses an unsecured "
                              "endpoint: drop --insecure and pass --pki DIR (hrsg dcs-pki init)")
        model = load_model_config(p["model_config"] or None)
        self.tags = load_opcua_tag_map(p["tag_map"] or None, model.valve.u_max_kg_s)
        self._u_max_kg_s = float(model.valve.u_max_kg_s)
        self._dt, self._rate = float(p["dt_s"]), float(p["rate"])
        self._epoch = float(p["epoch_s"]) or time.time()
        pki = Pki(Path(p["pki"]), "client") if p["pki"] else None
        creds = None if p["insecure"] else read_credentials(pki)
        self.bridge = OpcUaBridge(BridgeConfig(p["endpoint"], self.tags, pki, creds,
                                               bool(p["insecure"]),
                                               period_s=min(0.1, self._dt / self._rate / 5)))
        try:
            self.bridge.start()
        except BridgeError as exc:
            self.bridge = None
            raise ConfigError("endpoint", p["endpoint"], str(exc)) from None
        self._handover = Handover(model.valve.rate_limit_kg_s2, self._dt, model.valve.u_max_kg_s,
                                  float(p["command_timeout_s"]), float(p["confirm_timeout_s"]))
        self._fatal = ""     # why every write stopped for good ('' while writing)
        #: wall seconds a status that was ERROR counts without a newer report of it
        self._error_hold_s = 1.5 * float(p["diagnostics_period_s"]) / self._rate
        depth = p["qos_depth"]
        self._pub_clock = self.create_lifecycle_publisher(ClockMsg, names.TOPIC_CLOCK,
                                                          qos.clock_qos())
        self._pub_meas = self.create_lifecycle_publisher(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                                         qos.publisher_qos(depth))
        self._pub_diag = self.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                               qos.diagnostics_qos())
        cmd_topic = names.TOPIC_COMMAND if self._mode == "active" else names.TOPIC_RECOMMENDATION
        rt = qos.input_qos(names.REALTIME, depth)
        self.create_subscription(ValveCommandMsg, cmd_topic, self._on_command, rt)
        self.create_subscription(StateEstimateMsg, names.TOPIC_STATE, self._on_state, rt)
        self.create_subscription(FaultEstimateMsg, names.TOPIC_FAULT, self._on_fault, rt)
        self.create_subscription(ValveHealthMsg, names.TOPIC_VALVE_HEALTH, self._on_valve_health,
                                 rt)
        self.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS, self._on_diag,
                                 qos.diagnostics_qos())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._cmd_u, self._cmd_t = math.nan, -math.inf     # newest command, its arrival (mono s)
        self._phi_hat, self._x2_hat = math.nan, math.nan
        self._valve: ValveHealth | None = None              # the newest valve diagnosis
        #: status name -> (mono time, "<status name>: <message>") of its last ERROR report
        self._errors: dict[str, tuple[float, str]] = {}
        self._health_logged: tuple[Any, ...] | None = None   # level and causes last logged
        self._invalid: Counter[str] = Counter()
        self._setpoint = SetpointHold()
        self._setpoint_held: Counter[str] = Counter()     # "<tag>:<reason>" -> samples held
        self._setpoint_logged: tuple[float, str] = (math.nan, "")
        self._x2 = OptionalReading(self.tags.optional.get(names.SIGNAL_X2))
        self._track_x2_absent()
        self._last_k = -1
        self._heartbeat = 0
        self._samples = 0
        self._last_state, self._last_reason = "", ""
        self._period = self._dt / self._rate                 # wall seconds per sample
        self._cmd_timeout = float(p["command_timeout_s"])
        self._last_scan_ts = -math.inf
        self._last_sample_mono = -math.inf
        self._active_mono = math.inf              # monotonic s of the activation
        self._handed_k = -1
        self._permissive, self._readback, self._bad = False, math.nan, {"(start)": "missing"}
        self._timer: Any = None
        self.create_timer(float(p["diagnostics_period_s"]), self._publish_status,
                          clock=self._steady)
        how = "UNSECURED" if p["insecure"] else "Basic256Sha256 SignAndEncrypt"
        self.get_logger().info(f"{self._mode} mode; connected to {p['endpoint']} ({how})")

    def activate(self) -> None:
        """Start the polling timer (a tenth of the sample period)."""
        self._active_mono = time.monotonic()
        self._timer = self.create_timer(max(0.002, self._period / 10.0), self._on_poll,
                                        clock=self._steady)

    def deactivate(self) -> None:
        """Stop the cycle: no more heartbeats (the DCS sheds to its PID)."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def release(self) -> None:
        """Disconnect from the DCS."""
        if self.bridge is not None:
            self.bridge.stop()
            self.bridge = None

    # --- inputs (no I/O but scheduled writes) ----------------------------------------------
    def _on_command(self, msg: ValveCommandMsg) -> None:
        self._cmd_u, self._cmd_t = float(msg.u_kg_s), time.monotonic()
        if self._mode == "active" and int(msg.sample_index) == self._last_k:
            self._check_refused()       # a refusal since the sample's poll stops this write
            self._hand_over(self._cmd_u)

    def _on_state(self, msg: StateEstimateMsg) -> None:
        self._x2_hat = float(msg.x2_hat_c)

    def _on_fault(self, msg: FaultEstimateMsg) -> None:
        self._phi_hat = float(msg.phi_hat)

    def _on_valve_health(self, msg: ValveHealthMsg) -> None:
        self._valve = valve_health_from_msg(msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            node = st.name.split(":")[0]
            # the valve diagnosis's ERROR is about the valve (the health tag carries it via
            # ValveHealth), not a failing node: it does not block the handover
            if node in (names.NODE_GATEWAY, names.NODE_DIAGNOSIS):
                continue
            if st.level == DiagnosticStatus.ERROR:
                self._errors[st.name] = (time.monotonic(), f"{st.name}: {st.message}")
            else:   # the same status reports a lower level: the fault cleared
                self._errors.pop(st.name, None)

    # --- the cycle ---------------------------------------------------------------------------
    def _sample_due(self, latest: dict[str, Any], mono: float) -> bool:
        """A new DCS scan arrived (every measurement tag has a value, each with a newer source
        timestamp than the last sample's), or 1.5 periods passed without one. The first sample
        waits for the first complete scan (the subscription's initial values), at most
        ``staleness_s`` from activation: a tag silent that long is invalid anyway."""
        stamps = [latest[s.node].source_ts_s if s.node in latest else math.nan
                  for s in self.tags.measurements.values()]
        newest_all = min(stamps) if all(math.isfinite(t) for t in stamps) else math.nan
        if newest_all > self._last_scan_ts:
            self._last_scan_ts = newest_all
            return True
        if self._last_sample_mono == -math.inf:
            return mono - self._active_mono >= self.tags.staleness_s
        return mono - self._last_sample_mono >= 1.5 * self._period

    def _on_poll(self) -> None:
        if self.bridge is None:
            return
        latest = self.bridge.snapshot()
        mono = time.monotonic()
        if not self._sample_due(latest, mono):
            return
        now = time.time()
        k_wall = int(round((now - self._epoch) / self._period))
        k = self._last_k + 1
        if self._last_k < 0 or abs(k_wall - k) > 2:
            k = k_wall
        if k <= self._last_k:
            return
        self._last_k, self._last_sample_mono = k, mono
        sp_spec = self.tags.block["setpoint"]
        sp = self._setpoint.update(sp_spec, latest.get(sp_spec.node), now, self.tags.staleness_s)
        self._log_setpoint(sp_spec.tag)
        self._track_x2_absent()
        x2_spec = self._x2.spec
        x2 = self._x2.update(latest.get(x2_spec.node) if x2_spec is not None else None, now,
                             self.tags.staleness_s)
        meas, bad = build_measurement(self.tags, latest, k, self._dt, now, sp, x2)
        for tag, why in bad.items():
            self._invalid[f"{tag}:{why}"] += 1
        self._pub_clock.publish(ClockMsg(clock=stamp_from_seconds(meas.t_s)))
        self._pub_meas.publish(measurement_to_msg(meas))
        self._samples += 1
        self._permissive = fresh_value(latest.get(self.tags.block["permissive"].node), now,
                                       self.tags.staleness_s) is True
        self._readback, self._bad = meas.u_cmd_kg_s, bad
        if self._x2.episode:        # an x2 episode starts or ends: say so at once
            self.get_logger().warning(self._x2.episode)
            self._publish_status()
        self._check_refused()
        self._write_advisory()
        if self._mode == "active" and (mono - self._cmd_t) * self._rate > self._cmd_timeout:
            self._hand_over(math.nan)   # no fresh command: blocked, no write

    def _track_x2_absent(self) -> None:
        """Follow whether the server has the x2 tag (an ``if_present`` tag, as found at the last
        connect); logged on each change."""
        spec = self._x2.spec
        if spec is None or self.bridge is None:
            return
        absent = spec.node in self.bridge.absent
        if absent != self._x2.absent:
            self._x2.set_absent(absent)
            self.get_logger().info(
                f"{spec.signal} {spec.tag} (node {spec.node}) is not on the server (if_present: "
                f"a plant without that transmitter): {spec.signal} = NaN" if absent else
                f"{spec.signal} {spec.tag} (node {spec.node}) is on the server again")

    def _log_setpoint(self, tag: str) -> None:
        """Log a change of the setpoint in force (INFO) and of its hold (WARNING once)."""
        value, why = self._setpoint.value_c, self._setpoint.reason
        if why:
            self._setpoint_held[f"{tag}:{why}"] += 1
        last_value, last_why = self._setpoint_logged
        if why and not last_why:
            kept = (f"the last valid one, {value:g} degC" if math.isfinite(value)
                    else "none valid yet: the controller follows its --scenario schedule")
            self.get_logger().warning(f"setpoint {tag} {why}: the setpoint in force is {kept}")
        elif last_why and not why:
            self.get_logger().warning(f"setpoint {tag} valid again: {value:g} degC")
        elif math.isfinite(value) and not value == last_value:
            self.get_logger().info(f"setpoint {tag} in force: {value:g} degC"
                                   + (f" (was {last_value:g})" if math.isfinite(last_value)
                                      else ""))
        self._setpoint_logged = (value, why)

    def _hand_over(self, command_kg_s: float) -> None:
        """One handover decision for sample ``_last_k``; writes RemoteOut, then Heartbeat (the
        caller checked the bridge's refusals: :meth:`_check_refused`)."""
        if self._handed_k == self._last_k or self.bridge is None:
            return
        self._handed_k = self._last_k
        mono = time.monotonic()
        recent_error = bool(self._recent_errors())
        blk = self.tags.block
        latest = self.bridge.snapshot()
        mode = fresh_value(latest.get(blk["mode"].node), time.time(), self.tags.staleness_s)
        connected = self.bridge.connected.is_set()
        decision = self._handover.cycle(HandoverInputs(
            permissive=self._permissive, readback_kg_s=self._readback,
            command_kg_s=command_kg_s, command_age_s=(mono - self._cmd_t) * self._rate,
            inputs_valid=not self._bad, error=recent_error,
            dcs_remote=mode == blk["mode"].remote_value, connected=connected))
        if decision.reason == "not_confirmed" and not self._fatal:
            self._stop_for_good(
                f"the DCS did not confirm the handover: {blk['mode'].tag} read {mode!r}, not "
                f"{blk['mode'].remote_value!r}, for {self._handover.confirm_timeout_s:g} s of "
                f"RemoteOut + Heartbeat writes (is the block configured for remote output and "
                f"the heartbeat tag {blk['heartbeat'].tag} the one it watches?)")
        if decision.state != self._last_state or decision.reason != self._last_reason:
            if decision.reason == "disconnected":
                detail = [self.bridge.last_error or "session lost"]
            elif decision.reason == "invalid_inputs":
                detail = sorted(self._bad)
            elif decision.reason == "error":
                detail = self._recent_errors()
            else:
                detail = []
            if decision.state != REFUSED:
                self.get_logger().info(f"handover: {decision.state}" + (
                    f" ({decision.reason}{': ' + ', '.join(detail) if detail else ''})"
                    if decision.reason else ""))
            self._last_state, self._last_reason = decision.state, decision.reason
        if decision.remote_out_kg_s is None:
            return
        spec, beat = blk["remote_out"], blk["heartbeat"]
        nxt = (self._heartbeat + 1) % counter_modulus(self.bridge.data_type(beat))
        if self.bridge.write_sequence([(spec, spec.from_ours(decision.remote_out_kg_s)),
                                       (beat, nxt)]):
            self._heartbeat = nxt

    def _check_refused(self) -> None:
        """A write the DCS refused (bridge) stops every write for good (module docstring)."""
        if self.bridge is not None and self.bridge.refused and not self._fatal:
            self._stop_for_good(f"the DCS refused a write: {self.bridge.refused}; every write "
                                f"stopped (the block sheds to its PID): give the gateway's "
                                f"user write access to it, or fix the tag map's type")

    def _stop_for_good(self, why: str) -> None:
        """Latch ``why``: no more handover or advisory writes, health ERROR (logged once)."""
        self._fatal = why
        if self._handover.state != REFUSED:
            self._handover.refuse("write_refused")
        self.get_logger().error(f"handover: refused: {why}")
        self._write_health_error()
        self._publish_status()

    def _write_health_error(self) -> None:
        """Advisory.Health = ERROR, unless that tag is the one refused."""
        health = self.tags.advisory["health"]
        if self.bridge is not None and f"(node {health.node})" not in self.bridge.refused:
            self.bridge.write(health, int(Level.ERROR), after_refusal=True)

    def _recent_errors(self) -> list[str]:
        """Statuses whose newest report is ERROR (within the hold of a silent node)."""
        mono = time.monotonic()
        hold = max(self._error_hold_s, 2.0 * self._period)
        return sorted(n for n, (t, _) in self._errors.items() if mono - t <= hold)

    def _log_health(self, level: int, nodes: list[str]) -> None:
        """Log the advisory health level with its causes (``nodes`` in ERROR with their message,
        invalid tags, the valve verdict) whenever the level or the set of causes changes."""
        valve = self._valve
        verdict = (f"valve {valve.fault_class} ({Level(valve.level).name})"
                   if valve is not None and valve.level > 0 else "")
        key = (level, tuple(nodes), tuple(sorted(self._bad)), verdict)
        if key == self._health_logged:
            return
        self._health_logged = key
        causes = ([self._errors[n][1] for n in nodes]
                  + [f"{tag} {why}" for tag, why in sorted(self._bad.items())]
                  + ([verdict] if verdict else []))
        self.get_logger().info(f"advisory health {Level(level).name}"
                               + (f": {'; '.join(causes)}" if causes else ""))

    def _write_advisory(self) -> None:
        assert self.bridge is not None
        if self._fatal:
            self._write_health_error()
            return
        adv = self.tags.advisory
        valve = self._valve
        errors = self._recent_errors()
        level = advisory_health(bool(errors), bool(self._bad),
                                None if valve is None else valve.level)
        self._log_health(level, errors)
        values = {"valve_recommendation": adv["valve_recommendation"].from_ours(self._cmd_u),
                  "phi_hat": self._phi_hat, "x2_hat": self._x2_hat, "health": level}
        if "valve_class" in adv:
            values["valve_class"] = valve_class_code(valve)
        if "valve_leak" in adv:
            values["valve_leak"] = adv["valve_leak"].from_ours(
                math.nan if valve is None else valve.leak_hat_kg_s)
        if "valve_stiction" in adv:
            values["valve_stiction"] = adv["valve_stiction"].from_ours(
                math.nan if valve is None else valve.stiction_s_pct * self._u_max_kg_s / 100.0)
        items = [(adv[key], value) for key, value in values.items()
                 if key in INT_ADVISORY_KEYS or math.isfinite(float(value))]
        for item in items:
            self.bridge.write(*item)

    def _publish_status(self) -> None:
        b = self.bridge
        connected = b is not None and b.connected.is_set()
        held = self._setpoint.reason
        x2 = self._x2
        level = (DiagnosticStatus.ERROR if not connected or self._fatal else
                 DiagnosticStatus.WARN if self._invalid or held or x2.invalid_now
                 else DiagnosticStatus.OK)
        values = {"mode": self._mode, "connected": str(connected), "samples": str(self._samples),
                  "invalid_samples_total": str(sum(self._invalid.values())),
                  "handover_state": self._handover.state, "heartbeat": str(self._heartbeat),
                  "setpoint_c": f"{self._setpoint.value_c:g}",
                  "setpoint_held": held or "no",
                  **{f"setpoint_held.{k}": str(v) for k, v in sorted(self._setpoint_held.items())},
                  "x2": x2.reason or "valid",
                  **{f"x2_invalid.{k}": str(v) for k, v in sorted(x2.invalid.items())},
                  "valve_class": "none" if self._valve is None else self._valve.fault_class,
                  "valve_level": "none" if self._valve is None else str(self._valve.level),
                  **{f"invalid.{k}": str(v) for k, v in sorted(self._invalid.items())},
                  **{f"blocked.{k}": str(v) for k, v in sorted(self._handover.blocked.items())}}
        if b is not None:
            values.update(writes=str(b.writes), write_errors=str(b.write_errors),
                          connects=str(b.connects), last_error=b.last_error)
        if self._fatal:
            values["fatal"] = self._fatal
        msg = (self._fatal if self._fatal else "disconnected" if not connected
               else f"{self._mode}, {self._handover.state}")
        st = DiagnosticStatus(level=level, name=DIAG_DCS, message=msg, hardware_id="opcua",
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
        self._pub_diag.publish(DiagnosticArray(status=[st]))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_dcs_gateway.node``); the graph session configures and
    activates the node."""
    return run_node(GatewayNode, args)


if __name__ == "__main__":
    sys.exit(main())
