"""Safety health on /diagnostics, the controller's stale-stream safe action and the plant's
command validation, each node alone as its own process (as tests/ros/test_nodes_alone.py).

The probe publishes /clock itself for the nodes on sim time (their diagnostics timer and, in
realtime, the controller's staleness timer run on the node clock).
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock as ClockMsg

from graph_helpers import NodeProcess, ProbeNode, lease
from hrsg_core import names
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate, ValveCommand
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario
from hrsg_ros import qos
from hrsg_ros.convert import (
    command_from_msg,
    command_to_msg,
    fault_to_msg,
    measurement_from_msg,
    measurement_to_msg,
    stamp_from_seconds,
    state_from_msg,
    state_to_msg,
)
from hrsg_ros.diagnostics import DIAG_HEALTH_SUFFIX

STARTUP_S = 60.0


def _health(diags: list, node: str) -> list[tuple[int, str, dict[str, str]]]:
    """(level, message, values) of every health status of ``node`` received so far."""
    out = []
    for array in diags:
        for st in array.status:
            if st.name == node + DIAG_HEALTH_SUFFIX:
                level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                out.append((level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def _diagnostics(probe: ProbeNode) -> list:
    got: list = []
    probe.node.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS, got.append,
                                   qos.diagnostics_qos())
    return got


def _measurements(n: int) -> list[Measurement]:
    plant = Plant(load_scenario("short_test", ["duration_s=60", "warmup_s=0"]), load_model_config())
    out = []
    while not plant.done and len(out) < n:
        m, _ = plant.measure()
        out.append(m)
        plant.apply(2.0)
    return out


def test_observer_health_ok_then_warns_on_a_nan_measurement(tmp_path: Path) -> None:
    meas = _measurements(20)
    params = {"initial_phi_hat": 0.0, "diagnostics_period_s": 1.0}
    with lease() as dom, NodeProcess("hrsg_observer.node", names.NODE_OBSERVER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_c = probe.node.create_publisher(ClockMsg, names.TOPIC_CLOCK, qos.clock_qos())
        pub_m = probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        pub_f = probe.publisher(FaultEstimateMsg, names.TOPIC_FAULT)
        ests = probe.collect(StateEstimateMsg, names.TOPIC_STATE)
        diags = _diagnostics(probe)
        probe.wait_matched(pub_m, 1, STARTUP_S)
        probe.wait_matched(pub_f, 1, STARTUP_S)
        probe.wait_matched(pub_c, 1, STARTUP_S)
        for m in meas:
            pub_f.publish(fault_to_msg(
                FaultEstimate(m.sample_index, 0.0, 1.0, False, math.nan, 2.0), m.t_s))

        def sample(m: Measurement) -> None:
            pub_c.publish(ClockMsg(clock=stamp_from_seconds(m.t_s)))
            pub_m.publish(measurement_to_msg(m))
            probe.spin_until(lambda: len(ests) > m.sample_index, 20.0,
                             f"estimate {m.sample_index}\n{proc.output()}")
            deadline_spin(probe, 0.1)

        for m in meas[:8]:
            sample(m)
        probe.spin_until(lambda: any(lv == 0 and v["input_age_s"] != "inf"
                                     for lv, _, v in _health(diags, names.NODE_OBSERVER)),
                         20.0, f"an OK health report\n{proc.output()}")
        ok = [h for h in _health(diags, names.NODE_OBSERVER) if h[0] == 0]
        assert ok[-1][2]["rejected_total"] == "0" and ok[-1][2]["respawn_count"] == "0"
        sample(replace(meas[8], x1_c=math.nan))
        for m in meas[9:]:
            sample(m)
        probe.spin_until(lambda: any(lv >= 1 and v.get("rejected.non-finite") == "1"
                                     for lv, _, v in _health(diags, names.NODE_OBSERVER)),
                         20.0, f"a WARN health report\n{proc.output()}")
    est = [state_from_msg(e) for e in ests]
    assert [e.sample_index for e in est] == list(range(len(meas)))
    assert not est[8].valid
    assert all(math.isfinite(e.x1_hat_c) and math.isfinite(e.x2_hat_c) for e in est)


def deadline_spin(probe: ProbeNode, seconds: float) -> None:
    import time

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        probe.executor.spin_once(timeout_sec=0.02)


def test_controller_realtime_goes_to_its_safe_action_when_measurements_stop(tmp_path: Path) -> None:
    nominal = load_model_config().nominal
    params = {"timing_mode": "realtime", "scenario": "short_test", "controller": "pid",
              "diagnostics_period_s": 1.0}
    with lease() as dom, NodeProcess("hrsg_controller.node", names.NODE_CONTROLLER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_c = probe.node.create_publisher(ClockMsg, names.TOPIC_CLOCK, qos.clock_qos())
        pub_m = probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        pub_e = probe.publisher(StateEstimateMsg, names.TOPIC_STATE)
        pub_f = probe.publisher(FaultEstimateMsg, names.TOPIC_FAULT)
        cmds = probe.collect(ValveCommandMsg, names.TOPIC_COMMAND)
        diags = _diagnostics(probe)
        for pub in (pub_c, pub_m, pub_e, pub_f):
            probe.wait_matched(pub, 1, STARTUP_S)
        for k in range(5):
            t = float(k)
            pub_c.publish(ClockMsg(clock=stamp_from_seconds(t)))
            deadline_spin(probe, 0.05)
            m = Measurement(k, t, 1.0, 541.0, nominal, u_cmd_kg_s=2.0)
            pub_m.publish(measurement_to_msg(m))
            pub_e.publish(state_to_msg(StateEstimate(k, 541.0, 494.0, 0.0, 0.0), t))
            pub_f.publish(fault_to_msg(FaultEstimate(k, 0.0, 1.0, False, math.nan, 2.0), t))
            probe.spin_until(lambda k=k: len(cmds) > k, 20.0, f"command {k}\n{proc.output()}")
        normal = [command_from_msg(c) for c in cmds]
        assert all("stale" not in c.mode for c in normal), [c.mode for c in normal]
        # the measurement stream stops; the sim clock goes on (stale after 5 dt_s = 5 s)
        t = 5.0
        while not any("measurement-stale" in c.mode for c in cmds) and t < 30.0:
            pub_c.publish(ClockMsg(clock=stamp_from_seconds(t)))
            deadline_spin(probe, 0.1)
            t += 1.0
        stale = [command_from_msg(c) for c in cmds if "measurement-stale" in c.mode]
        assert stale, f"no safe-action command by t = {t} s\n{proc.output()}"
        assert t <= 12.0, t    # within a bounded time: 5 s stale limit + a tick or two
        for _ in range(3):    # the next health report shows the fallback
            t += 1.0
            pub_c.publish(ClockMsg(clock=stamp_from_seconds(t)))
            deadline_spin(probe, 0.1)
        probe.spin_until(lambda: any(v.get("fallback_engaged") == "true" and lv >= 1
                                     for lv, _, v in _health(diags, names.NODE_CONTROLLER)),
                         10.0, f"a health report with the fallback engaged\n{proc.output()}")
    first = stale[0]
    assert first.mode.split(":")[0] in ("hold", "fallback-pi", "fixed"), first.mode
    assert math.isfinite(first.u_kg_s) and 0.0 <= first.u_kg_s
    assert first.sample_index >= 5


def test_plant_applies_the_valve_fallback_on_a_nan_command(tmp_path: Path) -> None:
    u_max = load_model_config().valve.u_max_kg_s
    params = {"scenario": "short_test", "autostart": True, "diagnostics_period_s": 0.3}
    with lease() as dom, NodeProcess("hrsg_plant_sim.node", names.NODE_PLANT, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_cmd = probe.publisher(ValveCommandMsg, names.TOPIC_COMMAND)
        meas = probe.collect(PlantMeasurement, names.TOPIC_MEASUREMENT)
        diags = _diagnostics(probe)
        probe.wait_matched(pub_cmd, 1, STARTUP_S)
        probe.spin_until(lambda: len(meas) >= 1, STARTUP_S, f"sample 0\n{proc.output()}")
        u0 = measurement_from_msg(meas[0]).u_cmd_kg_s
        pub_cmd.publish(command_to_msg(ValveCommand(0, math.nan, math.nan, 0.0, "test", False),
                                       0.0))
        probe.spin_until(lambda: len(meas) >= 2, 20.0, f"sample 1\n{proc.output()}")
        pub_cmd.publish(command_to_msg(ValveCommand(1, 1.5, 1.5, 0.0, "test", False), 1.0))
        probe.spin_until(lambda: len(meas) >= 3, 20.0, f"sample 2\n{proc.output()}")
        probe.spin_until(lambda: any(v.get("command_fallbacks") == "1" and lv >= 1
                                     and v.get("rejected.non-finite") == "1"
                                     for lv, _, v in _health(diags, names.NODE_PLANT)),
                         10.0, f"a WARN health report\n{proc.output()}")
    m1 = measurement_from_msg(meas[1])
    assert m1.sample_index == 1
    assert math.isfinite(m1.u_cmd_kg_s) and 0.0 <= m1.u_cmd_kg_s <= u_max
    assert abs(m1.u_cmd_kg_s - u0) < 1e-9   # command_loss_action: hold (config/safety.yaml)
    assert measurement_from_msg(meas[2]).sample_index == 2


def test_startup_grace_counts_from_the_first_clock_not_from_the_process_start() -> None:
    """A node on sim time that waited longer than its startup grace for the graph to start is not
    reported as "no input received" at the first /clock (its input arrives with that clock); it
    is once the clock has run for the grace without an input."""
    import rclpy
    from rclpy.parameter import Parameter

    from hrsg_core.health import HealthInputs
    from hrsg_ros.diagnostics import HealthReporter

    grace_s = 0.5
    with lease() as dom, ProbeNode(dom.domain_id) as probe:
        node = rclpy.create_node("hrsg_test_reporter", context=probe.context,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        try:
            probe.executor.add_node(node)
            reporter = HealthReporter(
                node, 0.2, lambda now_s, running_s, prev: HealthInputs(
                    running_s=running_s, startup_grace_s=grace_s), lambda: None)
            pub_c = probe.node.create_publisher(ClockMsg, names.TOPIC_CLOCK, qos.clock_qos())
            diags = _diagnostics(probe)
            probe.spin_until(lambda: pub_c.get_subscription_count() >= 1, 30.0, "/clock matched")
            deadline_spin(probe, 3 * grace_s)            # the process waits for the graph
            assert reporter.last_report is None          # no clock, no report
            t = 20.0
            pub_c.publish(ClockMsg(clock=stamp_from_seconds(t)))
            probe.spin_until(lambda: bool(_health(diags, "hrsg_test_reporter")), 10.0,
                             "the first report")
            first = _health(diags, "hrsg_test_reporter")[0]
            assert first[0] == 0, first
            for _ in range(30):
                t += 0.1
                pub_c.publish(ClockMsg(clock=stamp_from_seconds(t)))
                deadline_spin(probe, 0.1)
            late = _health(diags, "hrsg_test_reporter")[-1]
            assert late[0] == 2 and late[1].startswith("no input received in"), late
        finally:
            probe.executor.remove_node(node)
            node.destroy_node()


def test_a_sample_handled_before_the_first_clock_is_not_stale_at_the_first_report(
        tmp_path: Path) -> None:
    """On sim time a node's clock reads 0 until its first /clock, which can arrive after the
    first measurement (another topic). That sample is handled at its own time, so the first
    report, at the first /clock two samples later, sees an input 2 s old, not 89 s."""
    m = replace(_measurements(1)[0], sample_index=87, t_s=87.0)
    params = {"timing_mode": "realtime", "initial_phi_hat": 0.0, "diagnostics_period_s": 1.0}
    with lease() as dom, NodeProcess("hrsg_observer.node", names.NODE_OBSERVER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_c = probe.node.create_publisher(ClockMsg, names.TOPIC_CLOCK, qos.clock_qos())
        pub_m = probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        ests = probe.collect(StateEstimateMsg, names.TOPIC_STATE)
        diags = _diagnostics(probe)
        probe.wait_matched(pub_m, 1, STARTUP_S)
        probe.wait_matched(pub_c, 1, STARTUP_S)
        pub_m.publish(measurement_to_msg(m))                 # before any /clock
        probe.spin_until(lambda: len(ests) == 1, 20.0, f"the estimate\n{proc.output()}")
        pub_c.publish(ClockMsg(clock=stamp_from_seconds(89.0)))
        probe.spin_until(lambda: bool(_health(diags, names.NODE_OBSERVER)), 20.0,
                         f"a health report\n{proc.output()}")
        level, message, values = _health(diags, names.NODE_OBSERVER)[0]
    assert (level, float(values["input_age_s"])) == (0, 2.0), message
