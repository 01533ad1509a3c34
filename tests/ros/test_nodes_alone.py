"""Each node alone, as its own process: inputs from a test publisher, outputs checked.

The node runs exactly as in the graph (python -m <pkg>.node with config/graph.yaml,
config/nodes.yaml, config/safety.yaml and a test parameter file); the test process publishes
its inputs with the graph's QoS and collects its outputs.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from graph_helpers import NodeProcess, ProbeNode, controller_inputs, lease
from hrsg_core import names
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.plant import Plant
from hrsg_plant_sim.scenario import load_scenario
from hrsg_ros.convert import (
    command_from_msg,
    fault_from_msg,
    fault_to_msg,
    measurement_to_msg,
    state_from_msg,
    state_to_msg,
)

STARTUP_S = 60.0   # a node process importing torch/scipy on a busy 2-core machine


def _plant_samples(overrides: list[str], u_kg_s: float) -> tuple[list[Measurement], list]:
    """Measurements and truths of short_test with a constant spray command."""
    plant = Plant(load_scenario("short_test", overrides), load_model_config())
    meas, truth = [], []
    while not plant.done:
        m, t = plant.measure()
        meas.append(m)
        truth.append(t)
        plant.apply(u_kg_s)
    return meas, truth


def test_controller_node_never_sprays_below_the_setpoint_in_paper_mode(tmp_path: Path) -> None:
    """One-sided SMC (eq. 7 as printed): u = 0 whenever x1 < x1_ref; it sprays once too hot."""
    nominal = load_model_config().nominal
    params = {"scenario": "short_test", "controller": "smc", "formulation": "paper"}
    # x1 from 8 degC below the 540 degC setpoint rising to 5 degC above it.
    x1 = np.concatenate([np.linspace(532.0, 539.9, 30), np.linspace(540.5, 545.0, 10)])
    with lease() as dom, NodeProcess("hrsg_controller.node", names.NODE_CONTROLLER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_m, pub_e, pub_f = controller_inputs(probe)
        cmds = probe.collect(ValveCommandMsg, names.TOPIC_COMMAND)
        for pub in (pub_m, pub_e, pub_f):
            probe.wait_matched(pub, 1, STARTUP_S)
        u_prev = 0.0
        for k, x in enumerate(x1):
            # the valve follows the command: the measurement reports the previous command
            m = Measurement(k, float(k), 1.0, float(x), nominal, u_cmd_kg_s=u_prev)
            e = StateEstimate(k, float(x), 494.0, 0.0, 0.3)
            f = FaultEstimate(k, phi_hat=0.3, confidence=1.0, learning_active=False,
                              loss=math.nan, excitation_kg_s=u_prev)
            pub_f.publish(fault_to_msg(f, m.t_s))   # arrival order across topics must not matter
            pub_e.publish(state_to_msg(e, m.t_s))
            pub_m.publish(measurement_to_msg(m))
            probe.spin_until(lambda k=k: len(cmds) == k + 1, 20.0,
                             f"command {k}\n{proc.output()}")
            u_prev = command_from_msg(cmds[-1]).u_kg_s
        descriptors = _describe(probe, names.NODE_CONTROLLER,
                                ["smc.paper.k_kg_s", "pid.ti_s", "qos_depth", "controller"])
    got = [command_from_msg(c) for c in cmds]
    assert [c.sample_index for c in got] == list(range(len(x1)))
    below = [c.u_kg_s for c, x in zip(got, x1) if x < 540.0]
    above = [c.u_kg_s for c, x in zip(got, x1) if x > 540.0]
    assert below and all(u == 0.0 for u in below), below
    assert above[-1] > 0.0 and all(u >= 0.0 for u in above)
    assert all(c.phi_hat_used == 0.3 for c in got)
    # every parameter is declared with a description, a range (numbers) and read-only
    k, ti, depth, name = descriptors
    assert k.read_only and k.description and k.floating_point_range[0].to_value > 0.0
    assert ti.floating_point_range and ti.description
    assert depth.integer_range[0].from_value == 1 and depth.read_only
    assert "smc-oracle" in name.description


def _describe(probe: ProbeNode, node: str, names: list[str]) -> list:
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(probe.node, node)
    probe.spin_until(client.services_are_ready, 30.0, f"parameter services of {node}")
    for _ in range(5):  # a first reply can be lost while the reply path is still matching
        future = client.describe_parameters(names)
        try:
            probe.spin_until(future.done, 3.0, "describe_parameters")
            return list(future.result().descriptors)
        except AssertionError:
            continue
    raise AssertionError(f"describe_parameters of {node} never answered")


def test_observer_node_converges(tmp_path: Path) -> None:
    """SMO from a 15 degC wrong x2 start: x2_hat converges to the true x2, x1_hat tracks x1."""
    meas, truth = _plant_samples(["duration_s=90", "warmup_s=0", "noise.x1_c=0.05"], 2.0)
    params = {"initial_phi_hat": 0.0, "x2_init_offset_c": 15.0}
    with lease() as dom, NodeProcess("hrsg_observer.node", names.NODE_OBSERVER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_m = probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        pub_f = probe.publisher(FaultEstimateMsg, names.TOPIC_FAULT)
        ests = probe.collect(StateEstimateMsg, names.TOPIC_STATE)
        probe.wait_matched(pub_m, 1, STARTUP_S)
        probe.wait_matched(pub_f, 1, STARTUP_S)
        # All at once, faults first: the node must still process sample k only with phi_hat_{k-1}.
        for m in meas:
            pub_f.publish(fault_to_msg(
                FaultEstimate(m.sample_index, 0.0, 1.0, False, math.nan, 2.0), m.t_s))
        for m in meas:
            pub_m.publish(measurement_to_msg(m))
        probe.spin_until(lambda: len(ests) == len(meas), 30.0, f"all estimates\n{proc.output()}")
    est = [state_from_msg(e) for e in ests]
    assert [e.sample_index for e in est] == list(range(len(meas)))
    err0 = abs(est[0].x2_hat_c - truth[0].x2_c)
    err_end = max(abs(e.x2_hat_c - t.x2_c) for e, t in zip(est[-10:], truth[-10:]))
    assert err0 > 10.0
    assert err_end < 1.0, (err0, err_end)
    assert max(abs(e.x1_hat_c - t.x1_c) for e, t in zip(est[-10:], truth[-10:])) < 0.5
    assert all(e.valid for e in est)
    assert all(e.phi_hat_used == 0.0 for e in est)


def test_pinn_node_publishes_phi_hat_in_unit_interval(tmp_path: Path) -> None:
    """PINN on an excited run with phi = 0.5 from t = 100 s: phi_hat in (0, 1), it learns."""
    from hrsg_observer.smo import make_observer

    meas, truth = _plant_samples(["duration_s=200", "warmup_s=0"], 3.0)
    model_cfg = load_model_config()
    smo = make_observer(model_cfg, meas[0])
    est = [smo.step(m, 0.0) for m in meas]
    with lease() as dom, NodeProcess("hrsg_pinn.node", names.NODE_PINN, dom.domain_id, {},
                                     tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_m = probe.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        pub_e = probe.publisher(StateEstimateMsg, names.TOPIC_STATE)
        faults = probe.collect(FaultEstimateMsg, names.TOPIC_FAULT)
        probe.wait_matched(pub_m, 1, STARTUP_S)
        probe.wait_matched(pub_e, 1, STARTUP_S)
        for m, e in zip(meas, est):
            pub_e.publish(state_to_msg(e, m.t_s))
            pub_m.publish(measurement_to_msg(m))
        probe.spin_until(lambda: len(faults) == len(meas), 60.0,
                         f"all fault estimates\n{proc.output()}")
    got = [fault_from_msg(f) for f in faults]
    assert [f.sample_index for f in got] == list(range(len(meas)))
    assert all(0.0 < f.phi_hat < 1.0 for f in got)
    assert all(0.0 <= f.confidence <= 1.0 for f in got)
    assert any(f.learning_active for f in got)
    stamps = [f.header.stamp.sec for f in faults]
    assert stamps == [int(m.t_s) for m in meas]  # stamped with the sample time
