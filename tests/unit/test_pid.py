"""The baselines: the paper's PID (interpretation, sign, anti-windup) and the SIMC-tuned PI."""
from __future__ import annotations

import math

import numpy as np
import pytest
from _algo_sim import MiniPlant

from hrsg_controller.factory import controller_config, make_controller
from hrsg_controller.pid import (
    PidConfig,
    identify_process,
    pid_interpretation,
    simc_pi,
)
from hrsg_core.params import load_ros_parameters
from hrsg_core.signals import Disturbances, Measurement, StateEstimate
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
RAW = load_ros_parameters("hrsg_controller")
CFG = controller_config(RAW, "nodes.yaml")
PID_CFG, PI_CFG = CFG.pid, CFG.pi
UMAX = MC.valve.u_max_kg_s
REF = 540.0


def meas(x1: float, u_prev: float, k: int = 1) -> Measurement:
    return Measurement(sample_index=k, t_s=float(k), dt_s=1.0, x1_c=x1, d=MC.nominal,
                       u_cmd_kg_s=u_prev)


EST = StateEstimate(sample_index=1, x1_hat_c=REF, x2_hat_c=494.0, e1_c=0.0, phi_hat_used=0.0)


def test_identification_matches_the_model() -> None:
    ident = identify_process(MC, PI_CFG.identification_step_kg_s)
    pm, p, d = ident.process, MC.params, MC.nominal
    assert pm.T1_s == pytest.approx(1.0 / (p.K2 * d.d7), rel=1e-3)          # x1 line
    assert pm.T2_s == pytest.approx(1.0 / (p.K3 * (d.d2 + pm.u0_kg_s)), rel=1e-3)  # mixing
    assert pm.gain_c_per_kg_s < 0.0                                       # spray cools
    assert pm.step_gain_c_per_kg_s == pytest.approx(pm.gain_c_per_kg_s, rel=0.02)


def test_paper_pid_interpretation_numbers() -> None:
    """Reading A (Kp %/degC, Ti = 96 s) is a gentle stable loop; reading B (Ki = 96
    %/(degC s)) is unstable on the same plant."""
    ip = pid_interpretation(MC, PID_CFG, PI_CFG.identification_step_kg_s, 1.0)
    assert PID_CFG.kp_pct_per_c == 1.5 and PID_CFG.ti_s == 96.0 and PID_CFG.td_s == 0.0
    assert ip.kc_kg_s_per_c == pytest.approx(1.5 / 100.0 * UMAX)
    assert ip.loop_gain == pytest.approx(abs(ip.process_gain_c_per_kg_s) * ip.kc_kg_s_per_c)
    assert 0.2 < ip.loop_gain < 2.0
    assert 0.5 * ip.T1_s < ip.ti_a_s < 2.0 * ip.T1_s       # reset time ~ dominant time constant
    assert ip.a_max_real_1_s < 0.0
    assert ip.b_max_real_1_s > 0.0
    assert ip.ti_b_s == pytest.approx(1.5 / 96.0)


def simulate(name: str, n: int, d_fn=None, u_init: float | None = None, noise: float = 0.0):
    plant = MiniPlant(MC, d_fn=d_fn, noise_c=noise)
    ctrl = make_controller(name, "default", RAW, MC)
    if u_init is not None:
        ctrl.reset(u_init)
    x1, u = [], []
    for _ in range(n):
        m, truth = plant.measure()
        cmd = ctrl.step(m, EST, 0.0, REF)
        plant.apply(cmd.u_kg_s)
        x1.append(truth.x1_c)
        u.append(cmd.u_kg_s)
    return np.array(x1), np.array(u)


def step_d1(t: float) -> Disturbances:
    n = MC.nominal
    return Disturbances(n.d1 * (1.04 if t >= 50 else 1.0), n.d2, n.d3, n.d4, n.d5, n.d6, n.d7)


@pytest.mark.parametrize("name", ["pid", "pi"])
def test_rejects_a_load_step_without_offset(name: str) -> None:
    x1, u = simulate(name, 1500, d_fn=step_d1)
    assert abs(x1[49] - REF) < 1e-6                          # bumpless start at steady state
    assert x1[60:].max() > REF + 0.2                          # the step is felt
    assert abs(x1[-1] - REF) < 0.05                           # integral action: no offset
    assert u[-1] > u[0]                                       # too hot -> more spray


def test_tuned_pi_is_faster_than_the_paper_pid() -> None:
    x_pid, _ = simulate("pid", 900, d_fn=step_d1)
    x_pi, _ = simulate("pi", 900, d_fn=step_d1)
    def iae(x: np.ndarray) -> float:
        return float(np.sum(np.abs(x - REF)))
    assert iae(x_pi) < 0.5 * iae(x_pid)
    g = simc_pi(identify_process(MC, PI_CFG.identification_step_kg_s).process,
                PI_CFG.tau_c_s, 1.0)
    pi = make_controller("pi", "default", RAW, MC)
    pi.step(meas(REF, 2.0), EST, 0.0, REF)
    assert pi.gains == g and g.kc_kg_s_per_c > 1.5 / 100.0 * UMAX


def test_sign_too_hot_opens_spray() -> None:
    for name in ("pid", "pi"):
        ctrl = make_controller(name, "default", {**RAW, "apply_rate_limit": False}, MC)
        hot = ctrl.step(meas(REF + 1.0, 2.0), EST, 0.0, REF)
        ctrl.reset()
        cold = ctrl.step(meas(REF - 1.0, 2.0), EST, 0.0, REF)
        assert hot.u_kg_s > 2.0 > cold.u_kg_s


@pytest.mark.parametrize("name", ["pid", "pi"])
def test_anti_windup(name: str) -> None:
    """Saturated for 10 min at full spray: the integrator does not wind up, and the valve
    leaves saturation as soon as the error changes sign (PV filter off: the filtered error is
    the error)."""
    raw = {**RAW, "apply_rate_limit": False, "pi": {**RAW["pi"], "filter_tau_s": 0.0}}
    ctrl = make_controller(name, "default", raw, MC)
    u0 = 4.0
    ctrl.reset(u0)
    u = u0
    integ = []
    e_big = 100.0                                   # Kc e_big > u_max for both tunings
    for k in range(600):
        cmd = ctrl.step(meas(REF + e_big, u, k), EST, 0.0, REF)
        u = cmd.u_kg_s
        integ.append(ctrl.integral_kg_s)
        assert cmd.saturated and u == UMAX
    g = ctrl.gains
    assert max(integ) == pytest.approx(u0)          # frozen while saturated, not winding up
    # error flips: the valve leaves saturation at once, back near the pre-saturation output
    cmd = ctrl.step(meas(REF - 0.5, u, 600), EST, 0.0, REF)
    assert cmd.u_kg_s == pytest.approx(u0 - 0.5 * g.kc_kg_s_per_c)
    # a naive integrator would have reached the top of the range (Kc dt/Ti e per sample)
    assert u0 + g.kc_kg_s_per_c / g.ti_s * e_big * 600 > UMAX


def test_low_saturation_does_not_wind_down() -> None:
    ctrl = make_controller("pid", "default", RAW, MC)
    ctrl.reset(0.0)
    for k in range(600):
        cmd = ctrl.step(meas(REF - 20.0, 0.0, k), EST, 0.0, REF)
        assert cmd.u_kg_s == 0.0
    assert ctrl.integral_kg_s == 0.0
    cmd = ctrl.step(meas(REF + 0.5, 0.0, 600), EST, 0.0, REF)
    assert cmd.u_kg_s > 0.0


def test_bumpless_start_from_valve_command_and_hold_on_bad_input() -> None:
    ctrl = make_controller("pid", "default", RAW, MC)
    cmd = ctrl.step(meas(REF, 2.5), EST, 0.0, REF)
    assert cmd.u_kg_s == pytest.approx(2.5)
    bad = ctrl.step(meas(math.nan, 2.5, 2), EST, 0.0, REF)
    assert bad.mode == "hold" and bad.u_kg_s == pytest.approx(2.5)


def test_paper_pid_gain_is_interpreted_per_percent() -> None:
    ctrl = make_controller("pid", "default", {**RAW, "apply_rate_limit": False}, MC)
    ctrl.reset(2.0)
    cmd = ctrl.step(meas(REF + 1.0, 2.0), EST, 0.0, REF)
    assert cmd.u_kg_s - 2.0 == pytest.approx(PID_CFG.kp_pct_per_c / 100.0 * UMAX * 1.0)
    assert isinstance(PID_CFG, PidConfig)
