"""One-sided SMC (paper eq. 7) in both formulations, the variants, and the factory."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _algo_sim import MiniPlant

from hrsg_controller.factory import CONTROLLER_NAMES, controller_config, make_controller
from hrsg_controller.smc import OneSidedSmc
from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.signals import FaultEstimate, Measurement, StateEstimate
from hrsg_observer.smo import SlidingModeObserver, load_smo_config
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
RAW = load_ros_parameters("hrsg_controller")
SMC = controller_config(RAW, "nodes.yaml").smc
PAPER, DEFAULT = SMC.paper, SMC.default
UMAX = MC.valve.u_max_kg_s
REF = 540.0


def no_rate_limit() -> dict:
    return {**RAW, "apply_rate_limit": False}


def meas(x1: float, u_prev: float = 0.0, k: int = 1) -> Measurement:
    return Measurement(sample_index=k, t_s=float(k), dt_s=1.0, x1_c=x1, d=MC.nominal,
                       u_cmd_kg_s=u_prev)


def est(x1h: float, x2h: float | None = None) -> StateEstimate:
    """An estimate at x1h; x2h defaults to the steady x2 (x1_hat not changing)."""
    if x2h is None:
        x2h = x1h - (MC.params.K1 * MC.nominal.d1 - MC.nominal.d3) / MC.nominal.d7
    return StateEstimate(sample_index=1, x1_hat_c=x1h, x2_hat_c=x2h, e1_c=0.0, phi_hat_used=0.0)


def test_paper_never_sprays_at_or_below_reference() -> None:
    rng = np.random.default_rng(0)
    ctrl = make_controller("smc", "paper", no_rate_limit(), MC)
    for _ in range(500):
        x1 = REF - float(rng.exponential(3.0))
        phi = float(rng.uniform(0.0, 1.0))
        cmd = ctrl.step(meas(x1, u_prev=float(rng.uniform(0, UMAX))), est(x1 + 1.0), phi, REF)
        assert cmd.u_kg_s == 0.0 and cmd.v_unclamped_kg_s == 0.0
    assert ctrl.step(meas(REF), est(REF), 0.3, REF).u_kg_s == 0.0
    # with the valve's rate limit the command can only close while x1 <= ref
    limited = make_controller("smc", "paper", RAW, MC)
    cmd = limited.step(meas(REF - 0.1, u_prev=5.0), est(REF), 0.0, REF)
    assert cmd.u_kg_s == pytest.approx(5.0 - MC.valve.rate_limit_kg_s2) and cmd.saturated


def test_paper_law_and_fault_compensation() -> None:
    ctrl = make_controller("smc", "paper", no_rate_limit(), MC)
    s = 0.4 * PAPER.delta_c                                  # inside the boundary layer
    v = PAPER.k_kg_s * s / PAPER.delta_c
    for phi in (0.0, 0.3, 0.571):
        cmd = ctrl.step(meas(REF + s), est(REF), phi, REF)
        assert cmd.u_kg_s == pytest.approx(v / (1.0 - phi + PAPER.eps))
        assert cmd.u_kg_s * (1.0 - phi) == pytest.approx(v, rel=PAPER.eps / (1 - phi) + 1e-9)
        assert cmd.phi_hat_used == phi
    big = ctrl.step(meas(REF + 10 * PAPER.delta_c), est(REF), 0.0, REF)
    assert big.v_unclamped_kg_s == pytest.approx(PAPER.k_kg_s / (1 + PAPER.eps))


def test_clamping_to_valve_range() -> None:
    ctrl = make_controller("smc", "paper", no_rate_limit(), MC)
    cmd = ctrl.step(meas(REF + 50.0), est(REF), 0.99, REF)
    assert cmd.v_unclamped_kg_s > UMAX and cmd.u_kg_s == UMAX and cmd.saturated
    dflt = make_controller("smc", "default", no_rate_limit(), MC)
    cmd = dflt.step(meas(REF + 50.0), est(REF + 50.0), 0.99, REF)
    assert cmd.u_kg_s == UMAX and cmd.saturated


def test_variants_oracle_nofault_and_fault_estimate_input() -> None:
    s = 0.5 * PAPER.delta_c
    nofault = make_controller("smc-nofault", "paper", no_rate_limit(), MC)
    oracle = make_controller("smc-oracle", "paper", no_rate_limit(), MC)
    fe = FaultEstimate(sample_index=1, phi_hat=0.5, confidence=1.0, learning_active=True,
                       loss=0.0, excitation_kg_s=2.0)
    a = nofault.step(meas(REF + s), est(REF), fe, REF)
    b = oracle.step(meas(REF + s), est(REF), fe, REF)
    assert a.phi_hat_used == 0.0 and a.mode == "smc-nofault"
    assert b.phi_hat_used == 0.5 and b.mode == "smc-oracle"
    assert b.u_kg_s == pytest.approx(a.u_kg_s * (1 + PAPER.eps) / (0.5 + PAPER.eps))


@pytest.mark.parametrize("cold_ratio", [0.0, DEFAULT.cold_ratio])
def test_default_rule_r1_switching_term_never_adds_spray_for_nonpositive_s(
        cold_ratio: float) -> None:
    """R1: for s <= 0 the boundary-layer term is <= 0 (it only takes spray away); with
    ``cold_ratio`` = 0 it is exactly 0 (the one-sided switching term of eq. 7), with the shipped
    ratio it is the mirror image of the term above the setpoint, outside the gap."""
    cfg = dataclasses.replace(DEFAULT, cold_ratio=cold_ratio, x1_filter_tau_s=0.0)
    for x1 in (REF - 3.0, REF - 0.01, REF):
        ctrl = OneSidedSmc("smc", "default", PAPER, cfg, MC.params,
                           make_controller("smc", "default", no_rate_limit(), MC).output)
        ctrl.reset(0.0)
        ctrl.step(meas(x1), est(x1), 0.2, REF)
        s = x1 - REF
        assert ctrl.last_s_c == pytest.approx(s) and ctrl.last_v_sw_kg_s <= 0.0
        want = (cfg.k_kg_s * cold_ratio * max(-1.0, (s + cfg.gap_c) / cfg.delta_c)
                if s < -cfg.gap_c else 0.0)
        assert ctrl.last_v_sw_kg_s == pytest.approx(want, abs=1e-12)
    if cold_ratio > 0.0:
        assert want == 0.0 and DEFAULT.gap_c > 0.0     # inside the gap: no action either way


def test_default_rule_r2_held_spray_closes_when_below_reference() -> None:
    ctrl = make_controller("smc", "default", no_rate_limit(), MC)
    ctrl.reset(3.0)
    e0 = 1.0
    z0 = 3.0 * (1.0 + DEFAULT.eps)                          # bumpless: u = z / (1 - 0 + eps)
    t_close = z0 / (DEFAULT.ki_kg_s2_per_c * e0)
    u: list[float] = []
    for k in range(int(1.5 * t_close) + 5):
        cmd = ctrl.step(meas(REF - e0, u_prev=u[-1] if u else 3.0, k=k), est(REF - e0), 0.0, REF)
        u.append(cmd.u_kg_s)
    u = np.array(u)
    # the first sample: the held spray less the boundary-layer term below the setpoint
    v_sw0 = -DEFAULT.k_kg_s * DEFAULT.cold_ratio * min(1.0, (e0 - DEFAULT.gap_c) / DEFAULT.delta_c)
    assert u[0] == pytest.approx((z0 + v_sw0) / (1.0 + DEFAULT.eps))
    assert np.all(np.diff(u) <= 1e-12)                      # never opens while below ref
    assert u[int(math.ceil(t_close)) + 1] == 0.0
    assert u[int(0.5 * t_close)] > 0.0                       # it is the integral that closes it


def test_default_rule_r3_never_opens_from_closed_when_cold() -> None:
    rng = np.random.default_rng(1)
    ctrl = make_controller("smc", "default", no_rate_limit(), MC)
    ctrl.reset(0.0)
    for k in range(300):
        x1 = REF - float(rng.exponential(1.0))
        # x2_hat at or below its steady value: x1_hat not rising
        cmd = ctrl.step(meas(x1, k=k), est(x1, x2h=None), float(rng.uniform(0, 1)), REF)
        assert cmd.u_kg_s == 0.0


def closed_loop(name: str, formulation: str, phi: float, n: int = 900, noise: float = 0.1,
                seed: int = 0):
    """SMO + controller (oracle phi) on the mini plant, from steady state; x1 errors and u."""
    plant = MiniPlant(MC, noise_c=noise, seed=seed, phi_fn=lambda t: phi)
    m, truth = plant.measure()
    obs = SlidingModeObserver(load_smo_config(), MC.params, m.x1_c, truth.x2_c)
    ctrl = make_controller(name, formulation, RAW, MC)
    errs, us = [], []
    for _ in range(n):
        m, truth = plant.measure()
        e = obs.step(m, phi)
        cmd = ctrl.step(m, e, phi, REF)
        plant.apply(cmd.u_kg_s)
        errs.append(truth.x1_c - REF)
        us.append(cmd.u_kg_s)
    return np.array(errs), np.array(us)


def test_paper_has_steady_offset_default_does_not() -> None:
    phi = 0.4
    err_p, u_p = closed_loop("smc-oracle", "paper", phi, n=400, noise=0.0)
    v_needed = (1 - phi) * u_p[-1]
    expected = PAPER.delta_c * v_needed * (1 - phi + PAPER.eps) / (1 - phi) / PAPER.k_kg_s
    assert err_p[-1] == pytest.approx(expected, rel=0.05)
    assert err_p[-1] > 0.5
    err_d, _ = closed_loop("smc-oracle", "default", phi, noise=0.0)
    assert abs(err_d[-1]) < 0.05
    # the integral (ki 0.003 kg/s per degC per s) settles the noisy start within ~800 s
    err_n, _ = closed_loop("smc-oracle", "default", phi, n=1500, noise=0.1, seed=3)
    assert abs(float(np.mean(err_n[1000:]))) < 0.1


def test_default_moves_the_valve_less_than_paper_under_noise() -> None:
    _, u_p = closed_loop("smc-oracle", "paper", 0.3, n=600, seed=4)
    _, u_d = closed_loop("smc-oracle", "default", 0.3, n=600, seed=4)
    assert np.sum(np.abs(np.diff(u_d[100:]))) < 0.5 * np.sum(np.abs(np.diff(u_p[100:])))


def test_factory_names_and_errors() -> None:
    for name in CONTROLLER_NAMES:
        for f in ("paper", "default"):
            c = make_controller(name, f, RAW, MC)
            cmd = c.step(meas(REF + 1.0, u_prev=2.0), est(REF + 1.0), 0.1, REF)
            assert 0.0 <= cmd.u_kg_s <= UMAX and math.isfinite(cmd.u_kg_s)
            c.reset()
    with pytest.raises(ConfigError, match="controller"):
        make_controller("mpc", "default", RAW, MC)
    with pytest.raises(ConfigError, match="formulation"):
        make_controller("smc", "both", RAW, MC)
    bad = {**RAW, "smc": {**RAW["smc"], "default": {**RAW["smc"]["default"], "gain": 1.0}}}
    with pytest.raises(ConfigError, match="hrsg_controller.smc.default.gain"):
        make_controller("smc", "default", bad, MC)
    bad = {**RAW, "smc": {**RAW["smc"], "paper": {**RAW["smc"]["paper"], "eps": 0.0}}}
    with pytest.raises(ConfigError, match="eps.*allowed range"):
        make_controller("smc", "paper", bad, MC)


def test_non_finite_input_holds_last_command() -> None:
    ctrl = make_controller("smc", "default", no_rate_limit(), MC)
    ctrl.step(meas(REF + 2.0), est(REF + 2.0), 0.0, REF)
    last = ctrl.output.last_u_kg_s
    cmd = ctrl.step(meas(math.nan), dataclasses.replace(est(REF), valid=False), 0.0, REF)
    assert cmd.mode == "hold" and cmd.u_kg_s == last


def test_default_equivalent_control_answers_a_measured_load_step() -> None:
    """v_ff = model spray for the setpoint under the measured d: a fuel step raises the spray at
    the same sample, before x1 moves; with model_feedforward off it does not."""
    n = MC.nominal
    hot_d = dataclasses.replace(n, d1=n.d1 * 1.04)
    m0 = meas(REF, u_prev=2.0, k=1)
    m1 = dataclasses.replace(m0, sample_index=2, t_s=2.0, d=hot_d)
    ff_on = make_controller("smc", "default", no_rate_limit(), MC)
    ff_on.step(m0, est(REF), 0.0, REF)
    u_on = ff_on.step(m1, est(REF), 0.0, REF).u_kg_s
    from hrsg_plant_sim.model import spray_for_setpoint_kg_s
    # the feedforward's play operator passes the move less its half-width
    jump = (spray_for_setpoint_kg_s(MC.params, REF, hot_d)
            - spray_for_setpoint_kg_s(MC.params, REF, n)
            - DEFAULT.feedforward_band_kg_s) / (1.0 + DEFAULT.eps)
    assert u_on - 2.0 == pytest.approx(jump, rel=1e-6) and jump > 0.3
    raw_off = {**no_rate_limit(), "smc": {**RAW["smc"], "default": {
        **RAW["smc"]["default"], "model_feedforward": False}}}
    ff_off = make_controller("smc", "default", raw_off, MC)
    ff_off.step(m0, est(REF), 0.0, REF)
    assert ff_off.step(m1, est(REF), 0.0, REF).u_kg_s == pytest.approx(2.0)
