"""The controller node with ``valve_health_input: true``, as its own process: a hand-published
passing-valve ValveHealth plus a cold outlet (measurement, state and fault estimate) give the
WARN 'passing valve, cannot heat' on /diagnostics; the commands stay those of the controller."""
from __future__ import annotations

import math
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from graph_helpers import NodeProcess, ProbeNode, controller_inputs, lease
from hrsg_controller.authority import DIAG_HEATING_AUTHORITY
from hrsg_core import names
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate
from hrsg_diagnosis.wording import passing_valve_advice
from hrsg_msgs.msg import ValveCommand as ValveCommandMsg
from hrsg_msgs.msg import ValveHealth as ValveHealthMsg
from hrsg_plant_sim.model import load_model_config
from hrsg_ros.convert import command_from_msg, fault_to_msg, measurement_to_msg, state_to_msg

STARTUP_S = 60.0
X1_COLD_C = 530.0          # 10 degC below the 540 degC setpoint of short_test


def _statuses(arrays: list) -> list:
    return [s for a in arrays for s in a.status if s.name == DIAG_HEATING_AUTHORITY]


def test_controller_reports_lost_heating_authority_with_a_passing_valve(tmp_path: Path) -> None:
    nominal = load_model_config().nominal
    params = {"scenario": "short_test", "controller": "smc", "formulation": "default",
              "valve_health_input": True, "heating_authority_margin_c": 1.0}
    with lease() as dom, NodeProcess("hrsg_controller.node", names.NODE_CONTROLLER, dom.domain_id,
                                     params, tmp_path) as proc, ProbeNode(dom.domain_id) as probe:
        pub_m, pub_e, pub_f = controller_inputs(probe)
        pub_v = probe.publisher(ValveHealthMsg, names.TOPIC_VALVE_HEALTH)
        cmds = probe.collect(ValveCommandMsg, names.TOPIC_COMMAND)
        diags = probe.collect(DiagnosticArray, names.TOPIC_DIAGNOSTICS, depth=10)
        for pub in (pub_m, pub_e, pub_f, pub_v):
            probe.wait_matched(pub, 1, STARTUP_S)

        def sample(k: int) -> None:
            m = Measurement(k, float(k), 1.0, X1_COLD_C, nominal, u_cmd_kg_s=0.0)
            pub_e.publish(state_to_msg(StateEstimate(k, X1_COLD_C, 494.0, 0.0, 0.3), m.t_s))
            pub_f.publish(fault_to_msg(FaultEstimate(k, phi_hat=0.0, confidence=1.0,
                                                     learning_active=False, loss=math.nan,
                                                     excitation_kg_s=0.0), m.t_s))
            pub_m.publish(measurement_to_msg(m))
            probe.spin_until(lambda: len(cmds) == k + 1, 20.0, f"command {k}\n{proc.output()}")

        sample(0)        # no valve health yet: OK
        probe.spin_until(lambda: bool(_statuses(diags)), 20.0, f"OK status\n{proc.output()}")
        first = _statuses(diags)[-1]
        assert first.level == DiagnosticStatus.OK and "no valve health" in first.message

        vh = ValveHealthMsg(sample_index=0, fault_class="passing_valve", class_confidence=0.9,
                            level=ValveHealthMsg.LEVEL_ERROR, judged=True, leak_hat_kg_s=1.2,
                            message="passing valve")
        pub_v.publish(vh)
        k = 1            # the valve health reaches the node some time after it is published
        while k < 30 and _statuses(diags)[-1].level != DiagnosticStatus.WARN:
            sample(k)
            deadline = time.monotonic() + 0.3
            while time.monotonic() < deadline:
                probe.executor.spin_once(timeout_sec=0.05)
            k += 1
        warn = _statuses(diags)[-1]
        assert warn.level == DiagnosticStatus.WARN, proc.output()
        assert warn.message == "passing valve, cannot heat: " + passing_valve_advice(
            X1_COLD_C, 540.0, 1.2)
        assert "10.0 degC below setpoint, spray closed, leak estimated at 1.20 kg/s: isolate " \
               "or maintain" in warn.message
        values = {kv.key: kv.value for kv in warn.values}
        assert values["valve_class"] == "passing_valve" and values["leak_kg_s"] == "1.2"
    assert all(command_from_msg(c).u_kg_s == 0.0 for c in cmds)   # the spray stays closed
