"""Managed lifecycle of every graph node, driven as ``hrsg run`` / ``hrsg replay`` drive it.

* every node process (plant, observer, PINN, controller, player, recorder) answers
  lifecycle_msgs/srv/GetState: ``unconfigured`` at start, ``active`` after the session's
  bring-up (configure all, then activate all);
* the controller, deactivated, hands back: no further command is published;
* a parameter out of range fails ``configure`` with the one-line configuration error, and the
  session reports it naming the node and the transition.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest
import yaml

from graph_helpers import ROOT, ProbeNode, lease
from hrsg_core import names
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate
from hrsg_msgs.msg import FaultEstimate as FaultEstimateMsg
from hrsg_msgs.msg import PlantMeasurement
from hrsg_msgs.msg import StateEstimate as StateEstimateMsg
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_ros.convert import fault_to_msg, measurement_to_msg, state_to_msg
from hrsg_ros.manager import drive
from hrsg_ros.procs import ManagedProcess
from hrsg_ros.session import (
    NODE_MODULES,
    GraphSession,
    Signals,
    TransitionError,
    child_environment,
    node_argv,
    params_files,
)

STARTUP_S = 120.0  # six processes importing rclpy/torch on a busy 2-core machine
PLAYER = names.NODE_PLAYER
RECORDER = names.NODE_RECORDER


def _params(tmp: Path, doc: dict) -> list[Path]:
    run_file = tmp / "run_params.yaml"
    run_file.write_text(yaml.safe_dump({node: {"ros__parameters": p} for node, p in doc.items()}))
    return params_files(run_file)


def _state(probe: ProbeNode, node: str) -> str:
    from lifecycle_msgs.srv import GetState

    client = probe.node.create_client(GetState, f"/{node}/get_state")
    probe.spin_until(client.service_is_ready, STARTUP_S, f"/{node}/get_state")
    for _ in range(5):  # a first reply can be lost while the reply path is still matching
        future = client.call_async(GetState.Request())
        try:
            probe.spin_until(future.done, 3.0, f"GetState of {node}")
        except AssertionError:
            continue
        probe.node.destroy_client(client)
        return str(future.result().current_state.label)
    raise AssertionError(f"{node} never answered GetState")


def _session(dom: int, lines: list[str], sigs: Signals) -> GraphSession:
    return GraphSession("test", "hrsg_test_session", dom, sigs, lines.append,
                        connect_timeout_s=STARTUP_S, grace_s=5.0)


def test_every_node_answers_get_state_and_the_controller_hands_back(tmp_path: Path) -> None:
    scenario = str(ROOT / "config" / "scenarios" / "short_test.yaml")
    files = _params(tmp_path, {
        names.NODE_PLANT: {"scenario": scenario},
        names.NODE_OBSERVER: {"initial_phi_hat": 0.0},
        names.NODE_CONTROLLER: {"scenario": scenario},
    })
    bag = ROOT / "bags" / "abrupt_571"
    lines: list[str] = []
    with lease() as dom, Signals() as sigs, _session(dom.domain_id, lines, sigs) as session, \
            ProbeNode(dom.domain_id) as probe:
        env = child_environment(dom.domain_id)
        for name, module in NODE_MODULES.items():
            session.add(ManagedProcess(name, node_argv(module, files), env, echo=lines.append))
        session.add(ManagedProcess(PLAYER, [
            sys.executable, "-m", "hrsg_replay.player", "--source", f"bag:{bag}",
            "--max-samples", "20", "--pace", names.TOPIC_STATE, "--ros-args",
            *[a for f in files for a in ("--params-file", str(f))]], env, echo=lines.append))
        session.add(ManagedProcess(RECORDER, [
            sys.executable, "-m", "hrsg_recorder.recorder", "--out", str(tmp_path / "bag"),
            "--managed", "--topics", names.TOPIC_COMMAND], env, echo=lines.append), last=True)
        session.launch()
        every = [*NODE_MODULES, PLAYER, RECORDER]
        before = {node: _state(probe, node) for node in every}
        session.bring_up()
        after = {node: _state(probe, node) for node in every}
        assert before == dict.fromkeys(every, "unconfigured"), before
        assert after == dict.fromkeys(every, "active"), "\n".join(lines[-40:])
        assert "recorder: ready" in "\n".join(lines)

        # the active controller commands; deactivated, it hands back (publishes nothing)
        cmds = probe.collect(ValveCommandMsg, names.TOPIC_COMMAND)
        pubs = {t: probe.publisher(typ, t) for t, typ in (
            (names.TOPIC_MEASUREMENT, PlantMeasurement), (names.TOPIC_STATE, StateEstimateMsg),
            (names.TOPIC_FAULT, FaultEstimateMsg))}
        nominal = load_model_config().nominal

        def send(k: int) -> None:
            m = Measurement(k, float(k), 1.0, 545.0, nominal, u_cmd_kg_s=0.0)
            pubs[names.TOPIC_FAULT].publish(fault_to_msg(FaultEstimate(
                k, phi_hat=0.1, confidence=1.0, learning_active=False, loss=math.nan,
                excitation_kg_s=0.0), m.t_s))
            pubs[names.TOPIC_STATE].publish(state_to_msg(StateEstimate(k, 545.0, 494.0, 0.0, 0.3),
                                                         m.t_s))
            pubs[names.TOPIC_MEASUREMENT].publish(measurement_to_msg(m))

        send(0)
        probe.spin_until(lambda: len(cmds) == 1, 30.0, "command 0\n" + "\n".join(lines[-20:]))
        drive(probe.node, probe.executor, names.NODE_CONTROLLER, ["deactivate"], 30.0)
        assert _state(probe, names.NODE_CONTROLLER) == "inactive"
        send(1)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            probe.executor.spin_once(timeout_sec=0.05)
        assert [c.sample_index for c in cmds] == [0], "a deactivated controller commanded"
        drive(probe.node, probe.executor, names.NODE_CONTROLLER, ["activate"], 30.0)
        send(2)
        probe.spin_until(lambda: len(cmds) == 2, 30.0, "command after re-activation")
        session.check("at the end of the test")  # every process still running
    assert "Traceback" not in "\n".join(lines), "\n".join(lines)


def test_a_parameter_error_fails_configure_and_is_reported_by_node(tmp_path: Path) -> None:
    files = _params(tmp_path, {names.NODE_OBSERVER: {"initial_phi_hat": 0.0, "qos_depth": 0}})
    lines: list[str] = []
    with lease() as dom, Signals() as sigs, _session(dom.domain_id, lines, sigs) as session:
        session.add(ManagedProcess(names.NODE_OBSERVER,
                                   node_argv(NODE_MODULES[names.NODE_OBSERVER], files),
                                   child_environment(dom.domain_id), echo=lines.append))
        session.launch()
        with pytest.raises(TransitionError) as err:
            session.bring_up()
    text = str(err.value)
    first = text.splitlines()[0]
    assert first.startswith("node hrsg_observer failed the lifecycle transition configure"), text
    # the node's own one-line message: file/node, key and the allowed range
    assert "configuration error: node hrsg_observer" in first and "qos_depth" in first, text
    assert "100000" in first, text
    assert err.value.node == names.NODE_OBSERVER and err.value.transition == "configure"
