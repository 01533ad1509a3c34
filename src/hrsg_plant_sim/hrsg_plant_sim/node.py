"""hrsg_plant_sim: the simulated plant as a ROS 2 node (a shell over
:class:`~hrsg_plant_sim.plant.Plant`).

Run: ``python -m hrsg_plant_sim.node --ros-args --params-file config/graph.yaml
[--params-file RUN.yaml]`` (parameters: the ``/**`` and ``hrsg_plant_sim`` sections of
config/graph.yaml; see :data:`hrsg_ros.parameters.PLANT_SHELL_SPECS`). A managed lifecycle
node (:class:`hrsg_ros.lifecycle.ShellNode`): ``configure`` reads the parameters and builds the
plant, ``activate`` enables its publishers, ``deactivate`` pauses the realtime ticks.

Publishes, per sample k (t_k = k dt_s): ``/clock`` = t_k, ``/hrsg/truth`` (evaluation only:
the observer, PINN and controller never read it, except the documented smc-oracle variant) and
``/hrsg/measurement`` (what a DCS would give). Subscribes ``/hrsg/valve_command``.
Serves ``/hrsg_plant_sim/start`` (std_srvs/Trigger; refused, with the unmatched topics, until
the start check passes; ``autostart: true`` starts on its own). Publishes its run status on
``/diagnostics``. Modes ``lockstep`` (numbers of the in-process harness) and ``realtime``
(a steady timer every ``dt_s / rate`` wall seconds); ``use_sim_time: false`` (it is the clock).
Test hooks ``test_hooks.*`` (off in config/graph.yaml, :mod:`hrsg_ros.fault_hooks`).

Pacing, start and the closing sample in full: docs/method-notes.md, "Plant and simulator",
``hrsg_plant_sim/node.py``.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg

from hrsg_core import names
from hrsg_core import validation as val
from hrsg_core.health import HealthInputs, counter_delta
from hrsg_core.signals import Measurement, Truth, ValveCommand
from hrsg_msgs.msg import PlantMeasurement, PlantTruth
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario
from hrsg_ros import diagnostics as diag
from hrsg_ros import parameters as params
from hrsg_ros import qos
from hrsg_ros.convert import command_from_msg, measurement_to_msg, stamp_from_seconds, truth_to_msg
from hrsg_ros.entry import run_node
from hrsg_ros.fault_hooks import MeasurementHookConfig, MeasurementHooks
from hrsg_ros.gate import LinkReporter, SourceRun, StartGate, parse_required_subscribers
from hrsg_ros.lifecycle import ShellNode
from hrsg_ros.lockstep import FailHook


def closing_truth(plant: Plant) -> Truth:
    """Truth at sample ``n_samples`` after the last ``apply`` (``Plant.measure`` refuses it).

    Only ``u_eff_kg_s`` (the spray over the last interval) is used, by the trace's last row;
    the states are the plant's at t_n, phi/leak/setpoint those of the last sample's profile
    grid point n (the plant samples its profiles on k = 0..n).
    """
    n = plant.n_samples
    return Truth(sample_index=n, t_s=n * plant.dt_s, x1_c=plant.x1_c, x2_c=plant.x2_c,
                 phi=plant.phi_at(n), leak_frac=plant.leak_at(n), u_eff_kg_s=plant.u_eff_kg_s,
                 x1_ref_c=plant.setpoint_c)


def percentile(values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100) of ``values``; NaN if empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[min(rank, len(ordered)) - 1]


class PlantNode(ShellNode):
    """Simulates one scenario and exchanges one measurement/command pair per sample."""

    def __init__(self) -> None:
        super().__init__(names.NODE_PLANT)

    def configure(self) -> None:
        """Parameters, scenario, plant, safety layer; publishers, command input, start gate."""
        p = params.declare_specs(self, params.COMMON_SHELL_SPECS + params.PLANT_SHELL_SPECS)
        # TEST HOOKS (fault injection into the published measurements; off by default)
        self._hooks = MeasurementHooks(MeasurementHookConfig.from_params(
            params.declare_specs(self, params.PLANT_TEST_HOOK_SPECS)))
        if self._hooks.cfg.active:
            self.get_logger().warning(f"TEST HOOKS active: {self._hooks.cfg.describe()}")
        self._delayed: list[tuple[int, PlantMeasurement]] = []  # test hook delay_s: (due ns, msg)
        self._delay_timer: Any = None
        overrides = params.declare_scenario_overrides(self)
        required = parse_required_subscribers(p["start_subscribers"])
        self._mode: str = p["timing_mode"]
        self._rate: float = p["rate"]
        self._autostart: bool = p["autostart"]
        self._fail = FailHook(self, p["fail_at_sample"])
        self.scenario = load_scenario(p["scenario"], overrides)
        model_cfg = load_model_config(p["model_config"] or None)
        self.plant = Plant(self.scenario, model_cfg)
        # safety layer: the valve judges every command (config/safety.yaml, hrsg_plant_sim safety.*)
        self._u_max = model_cfg.valve.u_max_kg_s
        self._valve_cfg = val.ValveSafetyConfig.from_params(
            params.nested_parameters(params.declare_specs(self, val.VALVE_SAFETY_SPECS)),
            f"node {self.get_name()} parameters")
        self._cmd_validator = val.CommandValidator(self._u_max,
                                                   self._valve_cfg.command_stale_multiple)
        self._cmd_fallbacks = 0     # invalid commands replaced by the valve fallback
        self._stale_ticks = 0       # realtime ticks on the fallback because commands went stale
        self._last_cmd_t_s: float | None = None  # sim time of the last accepted command
        self._n = self.plant.n_samples
        depth = p["qos_depth"]

        self._pub_clock = self.create_lifecycle_publisher(ClockMsg, names.TOPIC_CLOCK,
                                                          qos.clock_qos())
        self._pub_truth = self.create_lifecycle_publisher(PlantTruth, names.TOPIC_TRUTH,
                                                          qos.publisher_qos(depth))
        self._pub_meas = self.create_lifecycle_publisher(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                                         qos.publisher_qos(depth))
        self._pub_diag = self.create_publisher(DiagnosticArray, names.TOPIC_DIAGNOSTICS,
                                               qos.diagnostics_qos())
        self._sub_cmd = self.create_subscription(ValveCommandMsg, names.TOPIC_COMMAND,
                                                 self._on_command,
                                                 qos.command_input_qos(self._mode, depth))
        outputs = {names.TOPIC_MEASUREMENT: self._pub_meas, names.TOPIC_TRUTH: self._pub_truth,
                   names.TOPIC_CLOCK: self._pub_clock}
        self._run = SourceRun(self, self._publish_status)   # waiting -> running -> finished
        self._gate = StartGate(self, outputs, required, [self._sub_cmd], self._start,
                               lambda: self._run.state, lambda: self.is_active)
        self._links = LinkReporter(self, outputs, self._pub_diag)
        self._respawns = diag.respawn_count_from_env()
        # the plant is the clock source (no sim time): its health timer runs on the steady clock
        self._health = diag.HealthReporter(
            self, p["diagnostics_period_s"], self._health_inputs,
            lambda: {"rejected": self._cmd_validator.counters.get("rejected", 0)},
            publisher=self._pub_diag, clock=Clock(clock_type=ClockType.STEADY_TIME),
            hardware_id=self.scenario.name)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._awaiting: int | None = None  # lockstep: sample whose command we wait for
        # realtime: newest command (the pre-history's first)
        self._latest_u: float = self.plant.u_cmd_kg_s
        self._latest_cmd_index = -1
        self._published_ns: dict[int, int] = {}
        self._latencies_s: list[float] = []
        self._late_ticks = 0
        self._commands = 0
        self._tick_lag_max_s = 0.0
        self._tick_timer: Any = None
        self._autostart_timer: Any = None
        self._publish_status()
        self.get_logger().info(
            f"scenario {self.scenario.name}: {self._n} samples of {self.plant.dt_s} s, "
            f"{self._mode} mode"
            + (f" at rate {self._rate}" if self._mode == names.REALTIME else "")
            + "; waiting for start")

    # --- lifecycle and start ----------------------------------------------------------------
    def activate(self) -> None:
        """Resume the realtime ticks of a running plant; with ``autostart``, start once ready."""
        if self._run.state == "running" and self._mode == names.REALTIME:
            self._start_ticks()
        if self._autostart and self._run.state == "waiting":
            self._autostart_timer = self.create_timer(0.05, self._try_autostart, clock=self._steady)

    def deactivate(self) -> None:
        """Pause: no more realtime ticks (the publishers are disabled by the base class)."""
        for timer in (self._tick_timer, self._autostart_timer):
            if timer is not None:
                timer.cancel()
                self.destroy_timer(timer)
        self._tick_timer = self._autostart_timer = None

    def unmatched(self) -> list[str]:
        """Why the graph is not ready yet (empty when it is)."""
        return self._gate.unmatched()

    def _try_autostart(self) -> None:
        if self._gate.ready():
            self._start()
        if self._run.state != "waiting" and self._autostart_timer is not None:
            self._autostart_timer.cancel()
            self.destroy_timer(self._autostart_timer)
            self._autostart_timer = None

    def _start(self) -> str:
        self._run.start(self._publish_sample)
        if self._mode == names.REALTIME:
            self._start_ticks()
        return f"started: {self._n} samples, {self._mode}"

    def _start_ticks(self) -> None:
        period = self.plant.dt_s / self._rate
        self._tick_timer = self.create_timer(period, self._on_tick, clock=self._steady)

    # --- per sample -------------------------------------------------------------------------
    def _publish_sample(self) -> None:
        """Measure sample k and publish /clock, truth, measurement (in that order)."""
        meas, truth = self.plant.measure()
        k = meas.sample_index
        self._fail.check(k)
        self._pub_clock.publish(ClockMsg(clock=stamp_from_seconds(meas.t_s)))
        self._pub_truth.publish(truth_to_msg(truth))
        self._publish_measurement(meas)
        if self._mode == names.LOCKSTEP:
            self._awaiting = k
        else:
            self._published_ns[k] = self._steady.now().nanoseconds
            self._published_ns.pop(k - 1000, None)

    def _publish_measurement(self, meas: Measurement) -> None:
        """Publish the measurement through the TEST HOOKS (drop, NaN, spike, freeze, delay)."""
        hooked = self._hooks.apply(meas)
        if hooked is None:
            return
        msg = measurement_to_msg(hooked)
        delay_s = self._hooks.cfg.delay_s
        if delay_s <= 0.0:
            self._pub_meas.publish(msg)
            return
        self._delayed.append((self._steady.now().nanoseconds + int(delay_s * 1e9), msg))
        if self._delay_timer is None:
            self._delay_timer = self.create_timer(0.005, self._publish_delayed, clock=self._steady)

    def _publish_delayed(self) -> None:
        now = self._steady.now().nanoseconds
        while self._delayed and self._delayed[0][0] <= now:
            self._pub_meas.publish(self._delayed.pop(0)[1])

    def _on_command(self, msg: ValveCommandMsg) -> None:
        cmd = command_from_msg(msg)
        k = cmd.sample_index
        if self._mode == names.LOCKSTEP:
            if k != self._awaiting:
                self.get_logger().warning(f"ignoring command for sample {k} "
                                          f"(waiting for {self._awaiting})")
                return
            self._commands += 1
            self._awaiting = None
            u = self._checked_command(cmd)
            self.plant.apply(u if isinstance(u, float) else self._fallback_u())
            self._advance()
            return
        now = self._steady.now().nanoseconds
        sent = self._published_ns.pop(k, None)
        if sent is not None:
            self._latencies_s.append((now - sent) * 1e-9)
        verdict_u = self._checked_command(cmd)
        if verdict_u is self._DROPPED:
            return
        if k > self._latest_cmd_index:
            self._commands += 1
            self._latest_cmd_index = k
            self._latest_u = verdict_u if isinstance(verdict_u, float) else self._fallback_u()

    #: :meth:`_checked_command` result for a duplicate / out-of-order command (ignored).
    _DROPPED = object()

    def _checked_command(self, cmd: ValveCommand) -> object:
        """The command's u if valid; None if invalid (NaN, negative, > u_max: the caller applies
        the valve fallback); :attr:`_DROPPED` for a duplicate or out-of-order sample index."""
        verdict = self._cmd_validator.check(cmd, self.plant.t_s)
        if verdict.ok:
            self._last_cmd_t_s = self.plant.t_s
            return float(cmd.u_kg_s)
        if verdict.reason in (val.Reason.DUPLICATE, val.Reason.OUT_OF_ORDER):
            return self._DROPPED
        self._cmd_fallbacks += 1
        self.get_logger().warning(f"invalid command for sample {cmd.sample_index} "
                                  f"({verdict.code}: {verdict.detail}): valve fallback "
                                  f"{self._valve_cfg.command_loss_action}")
        return None

    def _fallback_u(self) -> float:
        """What the valve applies instead of an invalid or lost command, kg/s."""
        return val.valve_fallback_kg_s(self._valve_cfg, self.plant.u_cmd_kg_s, self._u_max)

    def _health_inputs(self, now_s: float, running_s: float, previous: dict | None) -> HealthInputs:
        """Safety health of the valve side: rejected commands, command age, fallbacks."""
        counters = self._cmd_validator.counters
        rejected = {k: v for k, v in counters.items() if k not in ("accepted", "rejected")}
        since = counter_delta({"rejected": (previous or {}).get("rejected", 0)},
                              {"rejected": counters.get("rejected", 0)})["rejected"]
        running = self._run.state == "running"
        age = (self.plant.t_s - self._last_cmd_t_s) if self._last_cmd_t_s is not None else math.inf
        paced = running and self._mode == names.REALTIME and self._last_cmd_t_s is not None
        stale_after = (self._valve_cfg.command_stale_multiple * self.plant.dt_s
                       if paced else None)
        return HealthInputs(
            rejected_by_reason=rejected, rejected_since_last=since,
            input_age_s=age if running else 0.0, stale_after_s=stale_after, running_s=running_s,
            startup_grace_s=math.inf, respawn_count=self._respawns,
            extra={"state": self._run.state, "command_fallbacks": str(self._cmd_fallbacks),
                   "stale_ticks": str(self._stale_ticks),
                   "command_loss_action": self._valve_cfg.command_loss_action,
                   "u_cmd_kg_s": repr(self.plant.u_cmd_kg_s)})

    def _on_tick(self) -> None:
        """Realtime: apply the newest command over [t_k, t_k+1), then publish sample k+1."""
        if self._run.state != "running":
            return
        j = self.plant.k + 1  # the sample this tick produces
        lag = self._run.elapsed_s() - j * self.plant.dt_s / self._rate
        self._tick_lag_max_s = max(self._tick_lag_max_s, lag)
        if self._latest_cmd_index != j - 1:
            self._late_ticks += 1
        u = self._latest_u
        age = self._cmd_validator.check_age(self.plant.t_s, self.plant.dt_s)
        if age.reason == val.Reason.STALE:
            self._stale_ticks += 1          # commands lost: the valve's own fallback
            u = self._fallback_u()
        self.plant.apply(u)
        self._advance()

    def _advance(self) -> None:
        if self.plant.done:
            self._finish()
        else:
            self._publish_sample()

    def _finish(self) -> None:
        def last_step() -> None:
            if self._tick_timer is not None:
                self._tick_timer.cancel()
            self._pub_truth.publish(truth_to_msg(closing_truth(self.plant)))

        self._run.finish(last_step)
        loop_s = self._run.wall_s
        extra = ""
        if self._mode == names.REALTIME:
            extra = (f", loop latency p50 {percentile(self._latencies_s, 50) * 1e3:.2f} ms, "
                     f"p99 {percentile(self._latencies_s, 99) * 1e3:.2f} ms, "
                     f"{self._late_ticks} late ticks")
        self.get_logger().info(f"finished {self._n} samples in {loop_s:.3f} s{extra}")

    # --- status -----------------------------------------------------------------------------
    def status_values(self) -> dict[str, str]:
        """The run status as /diagnostics key/values."""
        values = {
            "state": self._run.state, "mode": self._mode, "scenario": self.scenario.name,
            "n_samples": str(self._n), "sample_index": str(self.plant.k),
            "commands": str(self._commands), "rate": repr(self._rate),
        }
        if self._run.state == "finished":
            values["loop_wall_s"] = repr(self._run.wall_s)
            if self._mode == names.REALTIME:
                lat = self._latencies_s
                values.update({
                    "latency_count": str(len(lat)),
                    "latency_p50_s": repr(percentile(lat, 50)),
                    "latency_p99_s": repr(percentile(lat, 99)),
                    "latency_max_s": repr(max(lat) if lat else math.nan),
                    "late_ticks": str(self._late_ticks),
                    "tick_lag_max_s": repr(self._tick_lag_max_s),
                })
        return values

    def _publish_status(self) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=names.DIAG_PLANT_RUN,
                                  message=self._run.state, hardware_id=self.scenario.name)
        status.values = [KeyValue(key=k, value=v) for k, v in self.status_values().items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = stamp_from_seconds(self.plant.t_s)
        self._pub_diag.publish(array)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point (``python -m hrsg_plant_sim.node`` and the ``node`` console script)."""
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
