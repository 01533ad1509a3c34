"""The diagnosis node (hrsg_diagnosis.node) in-process: lifecycle, ValveHealth on its own topic
equal to the ROS-free core sample for sample, the summary on /diagnostics, a bad parameter
failing configure. Needs hrsg_msgs built with ValveHealth (``make setup``)."""
from __future__ import annotations

import math
import time
from pathlib import Path

from hrsg_core import names
from hrsg_core.paths import config_dir
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg

CFG = config_dir()


def _measurements(n: int) -> list:
    from hrsg_harness.closed_loop import ClosedLoop
    from hrsg_plant_sim.scenario import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario("passing_valve_15pct_lowload"), [f"duration_s={n}"])
    out: list = []
    ClosedLoop(sc, "smc").run(on_sample=lambda m, *_: out.append(m))
    return out


def _spin_until(executor, cond, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not cond():
        executor.spin_once(timeout_sec=0.05)
    assert cond(), "timed out"


def _start(domain: int, extra: list[str]):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init(args=["--ros-args", "--params-file", str(CFG / "diagnosis.yaml"),
                     "--params-file", str(CFG / "graph.yaml"), *extra], domain_id=domain)
    from hrsg_diagnosis.node import DiagnosisNode

    node = DiagnosisNode()
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    return rclpy, node, ex


def _drive(domain: int, extra: list[str], meas: list, slack: int = 10) -> tuple[list, list]:
    """Configure and activate the node, publish ``meas`` paced; (ValveHealth, DiagnosticArray)
    messages received, once one of the last ``slack`` + 1 samples arrived."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.lifecycle import TransitionCallbackReturn

    from hrsg_msgs.msg import PlantMeasurement
    from hrsg_ros import qos
    from hrsg_ros.convert import measurement_to_msg

    rclpy, node, ex = _start(domain, extra)
    probe = None
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        probe = rclpy.create_node("diag_probe")
        ex.add_node(probe)
        got: list = []
        diags: list = []
        probe.create_subscription(ValveHealthMsg, names.TOPIC_VALVE_HEALTH, got.append,
                                  qos.publisher_qos(10000))
        probe.create_subscription(DiagnosticArray, names.TOPIC_DIAGNOSTICS, diags.append,
                                  qos.diagnostics_qos())
        pub = probe.create_publisher(PlantMeasurement, names.TOPIC_MEASUREMENT,
                                     qos.publisher_qos(10000))
        _spin_until(ex, lambda: pub.get_subscription_count() > 0, 30.0)
        for m in meas:             # paced: the node's input depth must never overflow
            pub.publish(measurement_to_msg(m))
            _spin_until(ex, lambda k=m.sample_index: node.last_health is not None
                        and node.last_health.sample_index == k, 10.0)
        last = meas[-1].sample_index
        _spin_until(ex, lambda: bool(got) and got[-1].sample_index >= last - slack,
                    60.0)
        return got, diags
    finally:
        _close(rclpy, ex, node, probe)


def _close(rclpy, ex, node, probe=None) -> None:
    """Finalize and destroy the nodes, then shut the context down: a node left alive keeps its
    DDS participant, and its publishers stay on the domain after the test has released it."""
    node.finalize()
    if probe is not None:
        probe.destroy_node()
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.shutdown()


def test_node_publishes_what_the_core_computes(domain: int) -> None:
    from hrsg_diagnosis.diagnoser import make_diagnoser
    from hrsg_diagnosis.wording import DIAG_VALVE_HEALTH

    meas = _measurements(1600)
    got, diags = _drive(domain, ["-p", "hrsg_diagnosis:publish_period_s:=10.0"], meas)
    core = make_diagnoser()
    expected = {h.sample_index: h for h in (core.step(m) for m in meas)}
    for msg in got:
        h = expected[msg.sample_index]
        assert msg.fault_class == h.fault_class and msg.level == h.level
        assert (msg.leak_hat_kg_s == h.leak_hat_kg_s
                or (math.isnan(msg.leak_hat_kg_s) and math.isnan(h.leak_hat_kg_s)))
    assert got[-1].fault_class == "passing_valve"
    assert len(got) < len(meas) / 5            # every 10 s and on each change of class/level
    statuses = [s for a in diags for s in a.status if s.name == DIAG_VALVE_HEALTH]
    assert statuses and statuses[-1].level == bytes([got[-1].level])
    assert any(kv.key == "leak_kg_s" for kv in statuses[-1].values)
    _check_gone(domain)


def test_every_sample_against_the_scenario_setpoint(domain: int) -> None:
    """``publish_every_sample`` (hrsg run --diagnosis): one ValveHealth per sample, with the
    leak the observer takes; ``scenario``: judged against that scenario's setpoint schedule."""
    from hrsg_diagnosis.diagnoser import make_diagnoser
    from hrsg_plant_sim.scenario import load_scenario

    meas = _measurements(1200)
    step = "setpoint_c=[[0,540],[300,540],[300,538]]"   # not config/diagnosis.yaml's
    got, _ = _drive(domain, ["-p", "hrsg_diagnosis:publish_every_sample:=true",
                             "-p", "hrsg_diagnosis:scenario:=passing_valve_15pct_lowload",
                             "-p", f"hrsg_diagnosis:scenario_overrides:=['{step}']"], meas, 0)
    ref = load_scenario("passing_valve_15pct_lowload", [step]).setpoint
    core = make_diagnoser()
    expected = [core.step(m, ref.at(m.sample_index * m.dt_s)) for m in meas]
    assert [msg.sample_index for msg in got] == list(range(len(meas)))
    assert [msg.observer_leak_kg_s for msg in got] == [h.observer_leak_kg_s for h in expected]
    assert [msg.message for msg in got] == [h.message for h in expected]
    assert got[-1].observer_leak_kg_s > 0.0


def test_bad_parameter_fails_configure_with_one_line(domain: int, tmp_path: Path) -> None:
    from rclpy.lifecycle import TransitionCallbackReturn

    rclpy, node, ex = _start(domain, ["-p", "hrsg_diagnosis:isolation.phi_warn:=5.0"])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node.failure is not None and "isolation.phi_warn" in node.failure
    finally:
        _close(rclpy, ex, node)


def test_a_restarted_node_resumes_its_checkpoint_bit_for_bit(domain: int,
                                                              tmp_path: Path) -> None:
    """``checkpoint_path``: the node saves its state (here every 100 samples and at shutdown)
    and a new node resumes it: it goes on as if it had never stopped (the trend included);
    a checkpoint of another setup is refused and the node starts fresh."""
    from hrsg_diagnosis.diagnoser import make_diagnoser

    meas = _measurements(1300)
    ckpt = tmp_path / "diagnosis.ckpt"
    common = ["-p", "hrsg_diagnosis:publish_every_sample:=true",
              "-p", f"hrsg_diagnosis:checkpoint_path:={ckpt}",
              "-p", "hrsg_diagnosis:checkpoint_interval_samples:=100"]
    first, _ = _drive(domain, common, meas[:700], 0)
    assert ckpt.is_file() and [m.sample_index for m in first] == list(range(700))
    second, _ = _drive(domain, common, meas[700:], 0)
    core = make_diagnoser()
    expected = [core.step(m) for m in meas]
    assert [m.sample_index for m in second] == list(range(700, 1300))
    for msg in second:
        h = expected[msg.sample_index]
        assert (msg.fault_class, msg.level, msg.message, msg.observer_leak_kg_s) == \
            (h.fault_class, h.level, h.message, h.observer_leak_kg_s)
    assert second[-1].fault_class == "passing_valve"
    # another setpoint: the checkpoint is not used; the fresh node is not judged at first
    other, _ = _drive(domain, [*common, "-p", "hrsg_diagnosis:setpoint_c:=530.0"],
                      meas[:5], 0)
    assert [m.sample_index for m in other] == list(range(5))
    assert not any(m.judged for m in other)


def _check_gone(domain: int) -> None:
    """No endpoint of the closed in-process nodes remains on ``domain`` (a leftover publisher
    would feed the next test that takes this domain; the start gate would refuse it)."""
    from graph_helpers import ProbeNode

    with ProbeNode(domain, "hrsg_test_after") as after:
        def gone() -> bool:
            pubs = after.node.get_publishers_info_by_topic(names.TOPIC_MEASUREMENT)
            health = after.node.get_publishers_info_by_topic(names.TOPIC_VALVE_HEALTH)
            return not pubs and not health
        after.spin_until(gone, 10.0, "the closed nodes' publishers to leave the domain")
