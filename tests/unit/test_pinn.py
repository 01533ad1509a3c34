"""Online PINN fault estimator (paper eq. 4-6): default formulation behaviour and guards, and the
paper formulation's documented failure mode (weight decay pulls phi_hat to 0.5)."""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import torch
from _algo_sim import MiniPlant, excitation

from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.signals import STATUS_HOLD, STATUS_INVALID_INPUT, STATUS_OK, StateEstimate
from hrsg_observer.smo import SlidingModeObserver, load_smo_config
from hrsg_pinn.estimator import (
    PinnConfig,
    PinnFaultEstimator,
    load_pinn_config,
    make_estimator,
    savgol_coefficients,
)
from hrsg_pinn.network import loss_and_grad
from hrsg_plant_sim.instruments import Thermowell
from hrsg_plant_sim.model import load_model_config

torch.set_num_threads(1)
MC = load_model_config()
CFG = load_pinn_config()
SMO = load_smo_config()
UMAX = MC.valve.u_max_kg_s


def run(est: PinnFaultEstimator, plant: MiniPlant, n: int, u_fn, *, x2_bias_c: float = 0.0,
        phi_to_smo: bool = True, x2_noise_c: float | None = None, x2_lag_s: float = 0.0):
    """Open-loop run with the SMO in front; returns (phi_hat, phi, FaultEstimates).
    ``x2_noise_c``: the plant measures x2 (the truth through a first-order lag ``x2_lag_s``
    plus this noise std, seeded)."""
    m, truth = plant.measure()
    obs = SlidingModeObserver(SMO, MC.params, m.x1_c, truth.x2_c)
    out, phis, faults = [], [], []
    phi_prev = est.phi_hat
    x2_noise = np.random.default_rng(11).standard_normal(n) * (x2_noise_c or 0.0)
    element = Thermowell(x2_lag_s, 0.0, m.dt_s, truth.x2_c)
    x2_prev = truth.x2_c
    for k in range(n):
        m, truth = plant.measure()
        element.step(x2_prev, truth.x2_c)
        x2_prev = truth.x2_c
        if x2_noise_c is not None:
            m = dataclasses.replace(m, x2_c=element.reading_c + x2_noise[k])
        se = obs.step(m, phi_prev if phi_to_smo else 0.0)
        if x2_bias_c:
            se = dataclasses.replace(se, x2_hat_c=se.x2_hat_c + x2_bias_c)
        f = est.step(m, se)
        phi_prev = f.phi_hat
        out.append(f.phi_hat)
        phis.append(truth.phi)
        faults.append(f)
        plant.apply(u_fn(plant.t_s))
    return np.array(out), np.array(phis), faults


def test_savgol_coefficients_differentiate_polynomials_exactly() -> None:
    t = np.arange(-15, 16) * 2.0                    # dt = 2 s
    x = 3.0 + 0.5 * t - 0.02 * t ** 2 + 1e-4 * t ** 3
    assert savgol_coefficients(31, 3, 0, 2.0) @ x == pytest.approx(3.0)
    assert savgol_coefficients(31, 3, 1, 2.0) @ x == pytest.approx(0.5)
    assert savgol_coefficients(31, 3, 2, 2.0) @ x == pytest.approx(-0.04)


def test_default_converges_on_excited_data() -> None:
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=1, phi_fn=lambda t: 0.4, u0_kg_s=4.0)
    ph, phi, faults = run(est, plant, 300, excitation)
    assert ph[0] == pytest.approx(CFG.default.phi_init)
    err = ph[200:] - phi[200:]
    assert float(np.sqrt(np.mean(err ** 2))) < 0.03
    assert faults[-1].learning_active and faults[-1].status == STATUS_OK
    assert faults[-1].confidence > 0.5


def test_default_abrupt_fault_converges_within_150_s() -> None:
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    t_fault = 120.0
    plant = MiniPlant(MC, noise_c=0.1, seed=2, phi_fn=lambda t: 0.571 if t >= t_fault else 0.0,
                      u0_kg_s=4.0)
    ph, phi, _ = run(est, plant, 350, excitation)
    k0 = int(t_fault)
    assert np.all(np.abs(ph[60:k0] - phi[60:k0]) < 0.05)       # healthy: no wandering
    late = np.abs(ph[k0 + 150:] - phi[k0 + 150:])
    assert np.all(late < 0.05), late.max()


def test_default_residual_does_not_use_the_observer_x2() -> None:
    """A biased x2_hat (the SMO's) must not bias the default estimate (residual from x1)."""
    plant = MiniPlant(MC, noise_c=0.1, seed=4, phi_fn=lambda t: 0.3, u0_kg_s=4.0)
    ph, _, _ = run(make_estimator(MC, load_ros_parameters("hrsg_pinn")), plant, 250, excitation,
                   x2_bias_c=8.0)
    assert abs(float(np.mean(ph[150:])) - 0.3) < 0.03
    # the paper formulation's residual is built on x2_hat: the same bias moves its estimate
    paper = make_estimator(MC, load_ros_parameters("hrsg_pinn"), formulation="paper")
    plant = MiniPlant(MC, noise_c=0.1, seed=4, phi_fn=lambda t: 0.3, u0_kg_s=4.0)
    pp, _, _ = run(paper, plant, 250, excitation, x2_bias_c=8.0)
    assert abs(float(np.mean(pp[150:])) - 0.3) > abs(float(np.mean(ph[150:])) - 0.3)


def test_a_measured_x2_gives_the_residual_without_differentiating_x1_twice() -> None:
    """With an x2 transmitter the default residual is the SG fit of the measured x2: a noisy x1
    (0.5 degC) no longer spoils the estimate through x1'', and the estimate after an abrupt
    fault is closer to the truth than from x1 alone."""
    rmse = {}
    for x2_noise in (None, 0.1):
        plant = MiniPlant(MC, noise_c=0.5, seed=2, u0_kg_s=4.0,
                          phi_fn=lambda t: 0.571 if t >= 120.0 else 0.0)
        ph, phi, _ = run(make_estimator(MC, load_ros_parameters("hrsg_pinn")), plant, 400,
                         excitation, x2_noise_c=x2_noise)
        rmse[x2_noise] = float(np.sqrt(np.mean((ph[250:] - phi[250:]) ** 2)))
    assert rmse[0.1] < 0.03 and rmse[0.1] < 0.5 * rmse[None], rmse


def test_a_measured_x2_sees_an_abrupt_fault_sooner() -> None:
    """The measured x2's own short fit (x2_sg_window_s 11 s, evaluated 3 s back, against x1's
    30 s / 12 s) moves phi_hat sooner after an abrupt fault and brings it within 0.1 of the
    truth sooner (measured: 11 s against 18 s, 24 s against 36 s)."""
    def after_fault(x2_noise):
        plant = MiniPlant(MC, noise_c=0.1, seed=2, u0_kg_s=4.0,
                          phi_fn=lambda t: 0.571 if t >= 120.0 else 0.0)
        ph, phi, _ = run(make_estimator(MC, load_ros_parameters("hrsg_pinn")), plant, 350,
                         excitation, x2_noise_c=x2_noise)
        err = np.abs(ph - phi)
        moved = next(k for k in range(120, 350) if ph[k] > 0.05) - 120
        within = next(k for k in range(120, 350) if (err[k:] < 0.1).all()) - 120
        return moved, within
    x1_only, measured = after_fault(None), after_fault(0.1)
    assert measured[0] <= x1_only[0] - 5 and measured[1] <= x1_only[1] - 8, (x1_only, measured)


def test_the_measured_x2_window_is_checked() -> None:
    params = load_ros_parameters("hrsg_pinn")
    for key, value, words in (("x2_sg_window_s", 40.0, "at most default.sg_window_s"),
                              ("x2_sg_delay_s", 6.0, "x2_sg_window_s / 2"),
                              ("x2_sg_order", 7, "[1, 6]")):
        bad = {**params, "default": {**params["default"], key: value}}
        with pytest.raises(ConfigError, match=re.escape(words)):
            PinnConfig.from_params(bad)


def test_a_stated_transmitter_lag_is_undone_in_the_residual() -> None:
    """A 10 s thermowell on x2 delays what the residual sees; with ``default.x2_lag_s`` stated
    the estimate after an abrupt fault converges as with an ideal transmitter."""
    worst = {}
    for stated in (0.0, 10.0):
        params = load_ros_parameters("hrsg_pinn")
        params["default"]["x2_lag_s"] = stated
        plant = MiniPlant(MC, noise_c=0.1, seed=2, u0_kg_s=4.0,
                          phi_fn=lambda t: 0.571 if t >= 120.0 else 0.0)
        ph, phi, _ = run(make_estimator(MC, params), plant, 400, excitation, x2_noise_c=0.1,
                         x2_lag_s=10.0)
        worst[stated] = float(np.abs(ph[200:] - phi[200:]).max())
    assert worst[10.0] < 0.02 and worst[10.0] < 0.5 * worst[0.0], worst


def test_default_holds_while_valve_closed() -> None:
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=5, phi_fn=lambda t: 0.5, u0_kg_s=4.0)
    t_close = 150.0
    ph, _, faults = run(est, plant, 400, lambda t: 0.0 if t >= t_close else excitation(t))
    k0 = int(t_close) + 1
    held = ph[k0:]
    assert np.max(np.abs(held - ph[k0 - 1])) < 0.02
    assert not any(f.learning_active for f in faults[k0 + 1:])
    assert all(f.status == STATUS_HOLD for f in faults[k0 + 1:])
    assert faults[-1].confidence < faults[k0].confidence
    assert faults[-1].excitation_kg_s == 0.0


def test_output_is_always_inside_0_1() -> None:
    rng = np.random.default_rng(0)
    for formulation in ("default", "paper"):
        est = make_estimator(MC, load_ros_parameters("hrsg_pinn"), formulation=formulation)
        plant = MiniPlant(MC, noise_c=2.0, seed=6, phi_fn=lambda t: 0.9, u0_kg_s=8.0)
        ph, _, _ = run(est, plant, 100, lambda t: float(rng.uniform(0.0, UMAX)))
        assert np.all((ph > 0.0) & (ph < 1.0))
        with torch.no_grad():
            extreme = est.phi_of(torch.tensor([-1e4, 1e4]), torch.tensor([1e4, -1e4]),
                                 torch.tensor([0.0, 1e3]))
        assert torch.all((extreme >= 0.0) & (extreme <= 1.0))


def test_nan_input_does_not_corrupt_weights() -> None:
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=7, phi_fn=lambda t: 0.4, u0_kg_s=4.0)
    run(est, plant, 100, excitation)
    theta, phi_before = est.theta.clone(), est.phi_hat
    m, _ = plant.measure()
    se = StateEstimate(m.sample_index, m.x1_c, 494.0, 0.0, phi_before)
    for bad in (dataclasses.replace(m, x1_c=math.nan),
                dataclasses.replace(m, u_cmd_kg_s=math.inf),
                dataclasses.replace(m, d=dataclasses.replace(m.d, d7=math.nan))):
        f = est.step(bad, se)
        assert f.status == STATUS_INVALID_INPUT and not f.learning_active
        assert f.phi_hat == phi_before
        assert torch.equal(est.theta, theta)
    f = est.step(m, dataclasses.replace(se, x2_hat_c=math.nan))
    assert f.status == STATUS_INVALID_INPUT and torch.equal(est.theta, theta)
    # and it keeps learning afterwards
    ph, _, _ = run(est, plant, 80, excitation)
    assert np.all(np.isfinite(ph)) and abs(ph[-1] - 0.4) < 0.05


def test_non_finite_loss_restores_last_good_state() -> None:
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=8, phi_fn=lambda t: 0.4, u0_kg_s=4.0)
    run(est, plant, 80, excitation)
    good = est.theta.clone()
    est._reg_w[0] = math.inf                      # poison the loss
    m, _ = plant.measure()
    f = est.step(m, StateEstimate(m.sample_index, m.x1_c, 494.0, 0.0, est.phi_hat))
    assert f.status == 2 and torch.equal(est.theta, good) and est.n_restored == 1


def test_step_size_is_bounded_by_max_phi_step() -> None:
    raw = load_ros_parameters("hrsg_pinn")
    raw["default"] = {**raw["default"], "lr": 3.0}
    est = make_estimator(MC, raw)
    plant = MiniPlant(MC, noise_c=0.1, seed=9, phi_fn=lambda t: 0.8, u0_kg_s=4.0)
    ph, _, _ = run(est, plant, 100, excitation)
    assert np.max(np.abs(np.diff(ph))) <= CFG.default.max_phi_rate_per_s * plant.dt_s + 1e-9
    assert est.n_clipped > 0


def test_state_dict_round_trip_reproduces_the_run() -> None:
    a = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=10, phi_fn=lambda t: 0.4, u0_kg_s=4.0)
    run(a, plant, 60, excitation)
    b = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    b.load_state_dict(a.state_dict())
    m, _ = plant.measure()
    se = StateEstimate(m.sample_index, m.x1_c, 494.0, 0.0, a.phi_hat)
    fa, fb = a.step(m, se), b.step(m, se)
    assert fa == fb
    b.reset()
    assert b.phi_hat == pytest.approx(CFG.default.phi_init) and b.n_updates == 0


def test_paper_weight_decay_pulls_toward_one_half_when_u_is_zero() -> None:
    """Documented failure mode of eq. 5-6: with u = 0 only lam_reg ||W||^2 acts."""
    raw = load_ros_parameters("hrsg_pinn")
    raw["paper"] = {**raw["paper"], "lam_reg": 0.05}
    est = make_estimator(MC, raw, formulation="paper")
    plant = MiniPlant(MC, noise_c=0.1, seed=11, u0_kg_s=0.0)
    ph, _, _ = run(est, plant, 200, lambda t: 0.0)
    assert abs(ph[-1] - 0.5) < abs(ph[0] - 0.5)
    assert abs(ph[-1] - 0.5) < 0.05
    # the default formulation holds instead
    dflt = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=11, u0_kg_s=0.0)
    pd, _, _ = run(dflt, plant, 200, lambda t: 0.0)
    assert np.allclose(pd, CFG.default.phi_init, rtol=0, atol=1e-12)


def test_config_validation() -> None:
    raw = load_ros_parameters("hrsg_pinn")
    with pytest.raises(ConfigError, match="hrsg_pinn.default.learning_rate"):
        PinnConfig.from_params({**raw, "default": {**raw["default"], "learning_rate": 0.1}})
    with pytest.raises(ConfigError,
                       match=r"sg_window_s: 20\.0 s gives 3 samples at dt_s = 10\.0 s"):
        PinnConfig.from_params({**raw, "default": {**raw["default"], "sg_window_s": 20.0}})
    with pytest.raises(ConfigError, match="formulation"):
        PinnConfig.from_params({**raw, "formulation": "both"})


@pytest.mark.parametrize("formulation", ["default", "paper"])
def test_closed_form_loss_and_gradient_match_autograd(formulation: str) -> None:
    """The update's closed-form loss/gradient (numpy) equals torch autograd of eq. 5."""
    est = make_estimator(MC, load_ros_parameters("hrsg_pinn"), formulation=formulation)
    rng = np.random.default_rng(3)
    n = 25
    x1 = 540.0 + rng.normal(0, 3, n)
    x2 = 494.0 + rng.normal(0, 5, n)
    x2dot = rng.normal(0, 0.2, n)
    u = rng.uniform(0.5, UMAX, n)
    d2, d4 = rng.uniform(40, 60, n), rng.uniform(520, 540, n)
    d5, d6 = rng.uniform(150, 180, n), rng.normal(0, 0.01, n)
    theta = est.theta.clone() + torch.from_numpy(rng.normal(0, 0.3, est.theta.numel()))
    pre = np.array([(*est._feature_row(x1[i], x2[i], u[i]),
                     *est._row_coefficients(x2[i], x2dot[i], u[i], d2[i], d4[i], d5[i], d6[i]))
                    for i in range(n)])
    loss, grad = loss_and_grad(theta.numpy(), pre[:, :3], pre[:, 3], pre[:, 4],
                               est._reg_w.numpy(), est._anchor.numpy(), est.cfg.hidden)
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    from hrsg_core.signals import Disturbances
    d = Disturbances(0.0, t(d2), 0.0, t(d4), t(d5), t(d6), 1.0)
    loss_fn = est._physics_loss(est.features(t(x1), t(x2), t(u)), t(x2), t(x2dot), t(u), d)
    th = theta.clone().requires_grad_(True)
    ref = loss_fn(th)
    (ref_grad,) = torch.autograd.grad(ref, th)
    assert loss == pytest.approx(float(ref.detach()), rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(grad, ref_grad.numpy(), rtol=1e-9, atol=1e-13)


def test_state_dict_round_trip_after_window_restart_and_many_samples() -> None:
    """The numpy windows (rebuilt by load_state_dict) stay in step with the buffered rows,
    across an SG-window restart (time gap) and well past the window capacities."""
    a = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    plant = MiniPlant(MC, noise_c=0.1, seed=12, phi_fn=lambda t: 0.3, u0_kg_s=4.0)
    run(a, plant, 150, excitation)
    m, _ = plant.measure()
    gap = dataclasses.replace(m, t_s=m.t_s + 5.0)      # a hole in time: restart the SG window
    a.step(gap, StateEstimate(m.sample_index, m.x1_c, 494.0, 0.0, a.phi_hat))
    run(a, plant, 60, excitation)
    b = make_estimator(MC, load_ros_parameters("hrsg_pinn"))
    b.load_state_dict(a.state_dict())
    for _ in range(40):
        m, _ = plant.measure()
        se = StateEstimate(m.sample_index, m.x1_c, 494.0, 0.0, a.phi_hat)
        assert a.step(m, se) == b.step(m, se)
        plant.apply(excitation(plant.t_s))


def test_savgol_off_centre_coefficients_are_exact_for_polynomials() -> None:
    t = np.arange(-15, 16) * 1.0
    x = 3.0 + 0.5 * t - 0.02 * t ** 2 + 1e-4 * t ** 3
    tc = 3.0                                          # 3 samples after the centre (delay 12)
    assert savgol_coefficients(31, 3, 0, 1.0, 3) @ x == pytest.approx(
        3.0 + 0.5 * tc - 0.02 * tc ** 2 + 1e-4 * tc ** 3)
    assert savgol_coefficients(31, 3, 1, 1.0,
                               3) @ x == pytest.approx(0.5 - 0.04 * tc + 3e-4 * tc ** 2)
    assert savgol_coefficients(31, 3, 2, 1.0, 3) @ x == pytest.approx(-0.04 + 6e-4 * tc)
    np.testing.assert_array_equal(savgol_coefficients(31, 3, 1, 1.0, 0),
                                  savgol_coefficients(31, 3, 1, 1.0))
    raw = load_ros_parameters("hrsg_pinn")
    with pytest.raises(ConfigError, match="sg_delay_s: 16.0 s must be at most"):
        PinnConfig.from_params({**raw, "default": {**raw["default"], "sg_delay_s": 16.0}})


def _fault_after_healthy(phi_floor: float, seed: int = 13):
    raw = load_ros_parameters("hrsg_pinn")
    raw["default"] = {**raw["default"], "phi_floor": phi_floor}
    est = make_estimator(MC, raw)
    plant = MiniPlant(MC, noise_c=0.1, seed=seed, phi_fn=lambda t: 0.5 if t >= 500.0 else 0.0,
                      u0_kg_s=4.0)
    b2 = []
    orig_step = est.step

    def step(m, se):
        f = orig_step(m, se)
        b2.append(float(est.theta[-1]))
        return f
    est.step = step
    ph, phi, _ = run(est, plant, 650, excitation)
    return ph, np.array(b2)


def test_phi_floor_bounds_the_output_bias_and_speeds_up_a_new_fault() -> None:
    """With phi = 0 the unbounded output bias sinks deep into the sigmoid's flat tail and a
    later fault must first climb back out; the floor keeps it at logit(phi_floor)."""
    floor = CFG.default.phi_floor
    assert floor > 0.0
    ph_f, b2_f = _fault_after_healthy(floor)
    ph_0, b2_0 = _fault_after_healthy(0.0)
    assert np.all(b2_f >= math.log(floor / (1 - floor)) - 1e-12)
    assert b2_0[:500].min() < math.log(floor / (1 - floor)) - 1.0     # sinks without the floor
    assert np.all(ph_f[200:500] < 0.03)                                 # healthy: no false phi
    reach = lambda ph: int(np.argmax(ph[500:] > 0.25))                  # noqa: E731
    assert reach(ph_f) < reach(ph_0), (reach(ph_f), reach(ph_0))
    assert abs(ph_f[-1] - 0.5) < 0.05


def test_recency_weighting_follows_a_change_sooner() -> None:
    def estimate(tau: float) -> np.ndarray:
        raw = load_ros_parameters("hrsg_pinn")
        raw["default"] = {**raw["default"], "window_tau_s": tau}
        plant = MiniPlant(MC, noise_c=0.1, seed=14, phi_fn=lambda t: 0.5 if t >= 200.0 else 0.2,
                          u0_kg_s=4.0)
        return run(make_estimator(MC, raw), plant, 300, excitation)[0]
    flat, near_flat, recent = estimate(0.0), estimate(1e5), estimate(5.0)
    assert np.max(np.abs(flat - near_flat)) < 1e-3        # tau >> window: equal weights
    k = 200 + 25
    assert abs(recent[k] - 0.5) < abs(flat[k] - 0.5)
    assert abs(recent[-1] - 0.5) < 0.05


def test_sample_plan_at_one_second_is_the_seconds() -> None:
    """At dt = 1 s the second-valued settings give the sample counts the bags were made with."""
    from hrsg_pinn.config import sample_plan
    p = sample_plan(CFG, 1.0)
    assert (p.sg_window, p.sg_delay, p.min_samples, p.steps, p.paper_window) == (31, 12, 10, 2, 30)
    assert p.max_phi_step == 0.05
    p5 = sample_plan(CFG, 5.0)
    assert (p5.sg_window, p5.sg_delay, p5.min_samples, p5.steps, p5.paper_window) == (7, 2, 2, 10,
                                                                                      6)


def test_phi_rmse_at_five_second_samples_is_close_to_one_second() -> None:
    """Windows in seconds: the abrupt fault is learned at dt = 5 s about as well as at 1 s."""
    from hrsg_harness.closed_loop import run_closed_loop
    from hrsg_plant_sim.scenario import load_scenario
    m1 = run_closed_loop(load_scenario("abrupt_571"), "smc").metrics
    m5 = run_closed_loop(load_scenario("abrupt_571", ["dt_s=5"]), "smc").metrics
    assert m5["phi_rmse"] < 1.5 * m1["phi_rmse"], (m5["phi_rmse"], m1["phi_rmse"])
    assert m5["phi_converge_s"] is not None and m5["phi_converge_s"] < 2 * m1["phi_converge_s"]
