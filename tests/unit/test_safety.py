"""SafeController: clamp, rate limit, safe actions, phi_hat handling, hysteresis, never raising."""
from __future__ import annotations

import dataclasses
import math

import pytest

from hrsg_controller.safety import (
    ControllerSafetyConfig,
    SafeController,
    SafetyConfig,
    load_controller_safety_config,
)
from hrsg_core.config import ConfigError
from hrsg_core.signals import (
    STATUS_INVALID_INPUT,
    STATUS_OK,
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    ValveCommand,
)

U_MAX = 8.0
RATE = 0.4          # kg/s per s, config/plant.yaml
DT = 1.0
NOMINAL = Disturbances(10.0, 60.0, 0.0, 505.0, 170.0, 0.0, 62.0)


class Proportional:
    """Simple inner controller: u = 2.0 + gain (x1 - ref) / (1 - phi); records the phi it got."""

    def __init__(self, gain: float = 1.0, mode: str = "smc") -> None:
        self.gain = gain
        self.mode = mode
        self.phis: list[float] = []
        self.resets = 0
        self.steps = 0

    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        self.steps += 1
        self.phis.append(phi_hat)
        v = 2.0 + self.gain * (meas.x1_c - x1_ref_c)
        u = v / (1.0 - phi_hat + 1e-3)
        return ValveCommand(meas.sample_index, u, u, phi_hat, self.mode, False)

    def reset(self) -> None:
        self.resets += 1


class BumplessPI:
    """PI stand-in with hrsg_controller's reset(u_init_kg_s) (integrator = u_init)."""

    instances: list[BumplessPI] = []

    def __init__(self) -> None:
        self.integral = 0.0
        self.bumpless_from: float | None = None
        BumplessPI.instances.append(self)

    def reset(self, u_init_kg_s: float | None = None) -> None:
        self.bumpless_from = u_init_kg_s
        self.integral = 0.0 if u_init_kg_s is None else u_init_kg_s

    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        e = meas.x1_c - x1_ref_c
        self.integral += 0.01 * e * meas.dt_s
        u = 0.1 * e + self.integral
        return ValveCommand(meas.sample_index, u, u, 0.0, "pi", False)


class NaNInner(Proportional):
    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        return ValveCommand(meas.sample_index, math.nan, math.nan, phi_hat, "smc", False)


class RaisingInner(Proportional):
    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        raise ZeroDivisionError("boom")


def meas(k: int, x1: float = 540.0, u_cmd: float = 2.0) -> Measurement:
    return Measurement(sample_index=k, t_s=k * DT, dt_s=DT, x1_c=x1 + 0.01 * (k % 7), d=NOMINAL,
                       u_cmd_kg_s=u_cmd)


def est(k: int, valid: bool = True, e1: float = 0.05) -> StateEstimate:
    return StateEstimate(sample_index=k, x1_hat_c=540.0, x2_hat_c=494.0, e1_c=e1,
                         phi_hat_used=0.0, valid=valid)


def fault(k: int, phi: float = 0.3, status: int = STATUS_OK) -> FaultEstimate:
    return FaultEstimate(sample_index=k, phi_hat=phi, confidence=1.0, learning_active=True,
                         loss=0.1, excitation_kg_s=2.0, status=status)


@pytest.fixture
def cfg() -> ControllerSafetyConfig:
    return load_controller_safety_config()


def make(cfg: ControllerSafetyConfig, inner=None, **safety) -> SafeController:
    c = dataclasses.replace(cfg, safety=dataclasses.replace(cfg.safety,
                                                            **safety)) if safety else cfg
    BumplessPI.instances.clear()
    return SafeController(inner or Proportional(), c, U_MAX, RATE, BumplessPI)


def run_good(sc: SafeController, k0: int, n: int, x1: float = 540.0) -> list[ValveCommand]:
    return [sc.step(meas(k, x1), est(k), fault(k), 540.0) for k in range(k0, k0 + n)]


def test_config_defaults_from_safety_yaml(cfg: ControllerSafetyConfig) -> None:
    s = cfg.safety
    assert s.safe_action == "fallback-pi" and 0 < s.recovery_samples
    assert 0.0 <= s.fixed_opening_kg_s <= U_MAX and s.phi_max < 1.0


def test_normal_operation_passes_the_inner_command(cfg: ControllerSafetyConfig) -> None:
    inner = Proportional()
    sc = make(cfg, inner)
    cmds = run_good(sc, 0, 5)
    assert all(c.mode == "smc" for c in cmds)
    assert all(c.phi_hat_used == pytest.approx(0.3) for c in cmds)
    assert inner.phis == [pytest.approx(0.3)] * 5
    assert not sc.degraded and not sc.fallback_engaged


def test_first_command_is_bumpless_from_the_valve(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg, Proportional(gain=100.0))
    cmd = sc.step(meas(0, 550.0, u_cmd=3.0), est(0), fault(0), 540.0)
    assert cmd.u_kg_s == pytest.approx(3.0 + RATE * DT)
    assert cmd.saturated


def test_clamp_and_rate_limit_hold_for_wild_inner_outputs(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg, Proportional(gain=50.0))
    prev = 2.0
    for k in range(60):
        x1 = 600.0 if k < 30 else 400.0      # inner asks for +60 / -140 kg/s (/(1 - phi))
        c = sc.step(meas(k, x1), est(k), fault(k), 540.0)
        assert 0.0 <= c.u_kg_s <= U_MAX
        assert abs(c.u_kg_s - prev) <= RATE * DT + 1e-12
        prev = c.u_kg_s
    assert sc.counters["clamped"] > 0 and sc.counters["rate_limited"] > 0
    assert prev == 0.0                  # reached the lower bound and stayed there


@pytest.mark.parametrize("bad_fault,reason", [
    (None, "fault-missing"),
    (fault(0, phi=math.nan), "fault-non-finite"),
    (fault(0, status=STATUS_INVALID_INPUT), "fault-invalid"),
])
def test_unusable_fault_estimate_means_no_compensation(cfg, bad_fault, reason) -> None:
    inner = Proportional()
    sc = make(cfg, inner)
    cmd = sc.step(meas(0), est(0), bad_fault, 540.0)
    assert inner.phis == [0.0]
    assert cmd.phi_hat_used == 0.0 and cmd.mode == f"smc:phi0-{reason}"
    assert not sc.degraded


def test_stale_fault_estimate_is_dropped_not_held(cfg: ControllerSafetyConfig) -> None:
    inner = Proportional()
    sc = make(cfg, inner)
    age = cfg.safety.fault_max_age_samples
    run_good(sc, 0, 3)
    f_old = fault(3, phi=0.6)
    for k in range(3, 3 + age + 3):
        cmd = sc.step(meas(k), est(k), f_old, 540.0)
        if k - 3 <= age:
            assert cmd.phi_hat_used == pytest.approx(0.6) and cmd.mode == "smc"
        else:
            assert cmd.phi_hat_used == 0.0 and cmd.mode == "smc:phi0-fault-stale"


def test_phi_hat_is_capped(cfg: ControllerSafetyConfig) -> None:
    inner = Proportional()
    sc = make(cfg, inner)
    sc.step(meas(0), est(0), fault(0, phi=0.999), 540.0)
    assert inner.phis == [pytest.approx(cfg.safety.phi_max)]


def test_invalid_measurement_holds_last_command(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg)
    cmds = run_good(sc, 0, 5, x1=541.0)
    last = cmds[-1].u_kg_s
    bad = dataclasses.replace(meas(5), x1_c=math.nan)
    cmd = sc.step(bad, est(5, valid=False), fault(5), 540.0)
    assert cmd.mode == "hold:measurement-non-finite" and cmd.u_kg_s == last
    assert cmd.sample_index == 5 and sc.degraded


def test_diagnosed_x1_fault_makes_a_good_looking_measurement_unusable(
        cfg: ControllerSafetyConfig) -> None:
    """x1_diagnosed_faulty (the valve diagnosis's sensor_fault_x1): the sample the validator
    accepts is treated as unusable (hold, no fallback PI on that x1), then recovery."""
    sc = make(cfg, recovery_samples=2)
    last = run_good(sc, 0, 5, x1=541.0)[-1].u_kg_s
    cmds = [sc.step(meas(k, x1=541.0), est(k), fault(k), 540.0, x1_diagnosed_faulty=True)
            for k in range(5, 8)]
    assert {c.mode for c in cmds} == {"hold:measurement-x1-diagnosed"}
    assert all(c.u_kg_s == last for c in cmds) and sc.degraded
    modes = [c.mode for c in run_good(sc, 8, 3, x1=541.0)]
    assert modes[0].endswith(":recovering") and modes[-1] == "smc" and not sc.degraded


def test_estimate_problem_switches_to_fallback_pi_bumplessly(cfg: ControllerSafetyConfig) -> None:
    inner = Proportional()
    sc = make(cfg, inner)
    last = run_good(sc, 0, 5, x1=541.0)[-1].u_kg_s
    steps_before = inner.steps
    cmd = sc.step(meas(5, 541.0), est(5, valid=False), fault(5), 540.0)
    assert cmd.mode == "fallback-pi:estimate-invalid"
    assert sc.fallback_engaged and len(BumplessPI.instances) == 1
    assert BumplessPI.instances[0].bumpless_from == pytest.approx(last)
    # bumpless: the PI's integrator starts at the last command, so only its proportional part
    # and one integration step (0.1 + 0.01 kg/s per degC in the stub) show at the switch
    assert abs(cmd.u_kg_s - last) <= 0.11 * (meas(5, 541.0).x1_c - 540.0) + 1e-9
    assert inner.steps == steps_before              # the inner controller was not asked
    assert cmd.phi_hat_used == 0.0


@pytest.mark.parametrize("bad_est,reason", [
    (None, "estimate-missing"),
    (est(3), "estimate-stale"),                     # belongs to another sample
    (dataclasses.replace(est(5), x2_hat_c=math.inf), "estimate-non-finite"),
    (est(5, e1=500.0), "estimate-diverged"),
])
def test_estimate_problems(cfg, bad_est, reason) -> None:
    sc = make(cfg)
    run_good(sc, 0, 5)
    cmd = sc.step(meas(5), bad_est, fault(5), 540.0)
    assert cmd.mode == f"fallback-pi:{reason}"


def test_recovery_after_m_good_samples(cfg: ControllerSafetyConfig) -> None:
    m = 4
    inner = Proportional()
    sc = make(cfg, inner, recovery_samples=m)
    run_good(sc, 0, 3)
    sc.step(meas(3), est(3, valid=False), fault(3), 540.0)
    modes = [c.mode for c in run_good(sc, 4, m + 2)]
    assert modes == ["fallback-pi:recovering"] * (m - 1) + ["smc"] * 3
    assert sc.counters["recoveries"] == 1 and inner.resets >= 2 and not sc.degraded
    # a bad sample during recovery restarts the count
    sc.step(meas(10), est(10, valid=False), fault(10), 540.0)
    run_good(sc, 11, 2)
    sc.step(meas(13), None, fault(13), 540.0)
    modes = [c.mode for c in run_good(sc, 14, m)]
    assert modes == ["fallback-pi:recovering"] * (m - 1) + ["smc"]


def test_inner_failure_goes_to_safe_action(cfg: ControllerSafetyConfig) -> None:
    for inner, action in ((NaNInner(), "fallback-pi"), (RaisingInner(), "hold")):
        sc = make(cfg, inner, safe_action=action)
        cmds = run_good(sc, 0, 3)
        assert all(c.mode == f"{action}:inner-failure" or c.mode == f"{action}:recovering"
                   for c in cmds), [c.mode for c in cmds]
        assert all(math.isfinite(c.u_kg_s) and 0.0 <= c.u_kg_s <= U_MAX for c in cmds)
        assert sc.counters["inner_failures"] >= 1


def test_fixed_action_ramps_to_the_fixed_opening(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg, safe_action="fixed", fixed_opening_kg_s=6.0)
    u0 = sc.step(meas(0, u_cmd=2.0), est(0), fault(0), 540.0).u_kg_s
    us = [sc.step(meas(k), None, fault(k), 540.0) for k in range(1, 20)]
    assert all(c.mode == "fixed:estimate-missing" for c in us)
    assert [c.u_kg_s for c in us][:3] == pytest.approx([u0 + 0.4, u0 + 0.8, u0 + 1.2])
    assert us[-1].u_kg_s == pytest.approx(6.0)


def test_hold_timeout_goes_to_fixed_opening(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg, safe_action="hold", hold_timeout_s=5.0, fixed_opening_kg_s=1.0)
    last = run_good(sc, 0, 3, x1=541.5)[-1].u_kg_s
    modes, us = [], []
    for k in range(3, 20):
        c = sc.step(dataclasses.replace(meas(k), x1_c=math.nan), None, None, 540.0)
        modes.append(c.mode)
        us.append(c.u_kg_s)
    # held while now - first_unusable <= 5 s (k = 3..8), then ramps to the fixed opening
    assert modes[:6] == ["hold:measurement-non-finite"] * 6
    assert us[:6] == [last] * 6
    assert all(m == "fixed:measurement-non-finite" for m in modes[6:])
    assert us[-1] == pytest.approx(1.0)


def test_tick_reports_stale_measurements(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg)
    assert sc.tick(100.0) is None                    # no data yet: nothing to take over from
    last = run_good(sc, 0, 3)[-1].u_kg_s
    assert sc.tick(2.5) is None                      # fresh
    stale_after = cfg.validation.stale_multiple * DT
    cmd = sc.tick(2.0 + stale_after + 0.5)
    assert cmd is not None and cmd.mode == "hold:measurement-stale"
    assert cmd.u_kg_s == last and cmd.sample_index == 2


def test_bad_setpoint_is_unusable(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg)
    run_good(sc, 0, 2)
    cmd = sc.step(meas(2), est(2), fault(2), math.nan)
    assert cmd.mode == "hold:setpoint-non-finite"


def test_construction_errors(cfg: ControllerSafetyConfig) -> None:
    with pytest.raises(ConfigError, match="fixed_opening_kg_s"):
        make(cfg, fixed_opening_kg_s=U_MAX + 1.0)
    with pytest.raises(ConfigError, match="fallback_factory"):
        SafeController(Proportional(), cfg, U_MAX, RATE, None)
    with pytest.raises(ConfigError, match="rate_limit"):
        SafeController(Proportional(), cfg, U_MAX, 0.0, BumplessPI)
    with pytest.raises(ConfigError, match="safe_action"):
        SafetyConfig.from_params({"safety": {**dataclasses.asdict(cfg.safety),
                                             "safe_action": "panic"}})
    SafeController(Proportional(), dataclasses.replace(
        cfg, safety=dataclasses.replace(cfg.safety, safe_action="hold")), U_MAX, RATE, None)


def test_reset_forgets_everything(cfg: ControllerSafetyConfig) -> None:
    sc = make(cfg)
    run_good(sc, 0, 3)
    sc.step(meas(3), None, None, 540.0)
    assert sc.degraded
    sc.reset()
    assert not sc.degraded and sc.last_command_kg_s is None
    assert sc.step(meas(0), est(0), fault(0), 540.0).mode == "smc"   # index 0 is new again


def _closed_loop(wrap: bool, controller: str, n: int) -> list[ValveCommand]:
    """Plant + SMO + PINN + controller in the order of docs/CONTRACTS.md, optionally wrapped."""
    import torch

    from hrsg_controller.factory import make_controller
    from hrsg_observer.smo import make_observer
    from hrsg_pinn.estimator import make_estimator
    from hrsg_plant_sim.model import load_model_config
    from hrsg_plant_sim.plant import Plant
    from hrsg_plant_sim.scenario import load_scenario

    torch.set_num_threads(1)
    mc = load_model_config()
    scen = load_scenario("short_test", [f"duration_s={n}"])
    plant = Plant(scen, mc)
    pinn = make_estimator(mc)
    ctrl = make_controller(controller, "default", None, mc)
    if wrap:
        ctrl = SafeController(ctrl, load_controller_safety_config(), mc.valve.u_max_kg_s,
                              mc.valve.rate_limit_kg_s2,
                              lambda: make_controller("pi", "default", None, mc))
    smo, phi_prev, out = None, pinn.phi_hat, []
    for _ in range(scen.n_samples):
        m, _truth = plant.measure()
        smo = smo or make_observer(mc, m)
        e = smo.step(m, phi_prev)
        f = pinn.step(m, e)
        phi_prev = f.phi_hat
        cmd = ctrl.step(m, e, f, scen.setpoint_at(m.t_s))
        plant.apply(cmd.u_kg_s)
        out.append(cmd)
    return out


@pytest.mark.parametrize("controller", ["smc", "pid"])
def test_wrapper_is_transparent_when_inputs_are_good(controller: str) -> None:
    """On a healthy closed loop the safety layer must not change a single command."""
    plain = _closed_loop(False, controller, 250)
    safe = _closed_loop(True, controller, 250)
    assert [c.u_kg_s for c in safe] == [c.u_kg_s for c in plain]
    assert [c.mode for c in safe] == [c.mode for c in plain]
    assert any(c.u_kg_s > 0.5 for c in plain)
