"""hrsg_diagnosis cores without the closed loop: inversion, two-parameter estimate, trend,
isolation rules, config errors (synthetic open-loop data from the model's own equations)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hrsg_core.config import ConfigError
from hrsg_core.signals import Disturbances, Measurement
from hrsg_diagnosis.config import DiagnosisConfig, load_diagnosis_config
from hrsg_diagnosis.diagnoser import make_diagnoser
from hrsg_diagnosis.estimate import TwoParamEstimator, shrunk
from hrsg_diagnosis.isolation import HEALTHY, PASSING_VALVE, SENSOR_FAULT_X1, Isolator
from hrsg_diagnosis.residual import FitResidual, SprayInversion, SprayPoint
from hrsg_diagnosis.trend import TrendTracker, hours_to
from hrsg_diagnosis.wording import passing_valve_advice
from hrsg_plant_sim.model import load_model_config, steady_x1_c, steady_x2_c
from hrsg_plant_sim.plant import integrate_interval


def open_loop(u_of_t, phi: float, leak_kg_s: float, n: int, dt: float = 1.0,
              noise_c: float = 0.0, seed: int = 0) -> list[Measurement]:
    """Measurements of the model integrated (RK4, 20 substeps) with a given command."""
    mc = load_model_config()
    p, d = mc.params, mc.nominal
    u0 = u_of_t(0.0)
    ue0 = (1 - phi) * u0 + leak_kg_s
    x2 = steady_x2_c(p, ue0, d)
    x1 = steady_x1_c(p, x2, d)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = k * dt
        u = u_of_t(t)
        out.append(Measurement(k, t, dt, x1 + noise_c * float(rng.standard_normal()), d, u))
        x1, x2 = integrate_interval(p, x1, x2, (1 - phi) * u + leak_kg_s, d, d, dt, 20)
    return out


def steps(levels: list[float], every_s: float):
    return lambda t: levels[int(t // every_s) % len(levels)]


def test_inversion_recovers_the_effective_spray():
    mc = load_model_config()
    inv = SprayInversion(mc.params, 30.0, 3)
    pts = [inv.push(m) for m in open_loop(lambda t: 2.0 + 0.5 * math.sin(t / 200), 0.3, 0.4,
                                          400)]
    pts = [p for p in pts if p is not None]
    assert len(pts) == 400 - 30
    err = [p.u_eff_kg_s - (0.7 * p.u_kg_s + 0.4) for p in pts]
    assert max(abs(e) for e in err) < 0.02


def test_inversion_restarts_after_a_gap():
    mc = load_model_config()
    inv = SprayInversion(mc.params, 30.0, 3)
    ms = open_loop(lambda t: 2.0, 0.0, 0.0, 80)
    for m in ms[:40]:
        inv.push(m)
    assert inv.push(replace(ms[60], t_s=ms[60].t_s)) is None   # 20 s jump: window restarts


def test_fit_residual_measures_noise_and_zero_when_frozen():
    fr = FitResidual(12.0)
    ms = open_loop(lambda t: 2.0, 0.0, 0.0, 400, noise_c=0.1, seed=3)
    rms = [r[0] for r in (fr.push(m) for m in ms) if r is not None]
    assert 0.07 < float(np.median(rms)) < 0.13
    frozen = FitResidual(12.0)
    out = [frozen.push(replace(m, x1_c=540.0)) for m in ms[:30]]
    assert out[-1] is not None and out[-1][0] < 1e-9


@pytest.mark.parametrize("phi,leak", [(0.0, 0.0), (0.3, 0.0), (0.0, 0.4)])
def test_regime_estimate_finds_phi_while_spraying_and_leak_while_closed(phi, leak):
    cfg = load_diagnosis_config().estimate
    est = TwoParamEstimator(cfg, 8.0)
    rng = np.random.default_rng(1)

    def run(k0: int, n: int, spraying: bool):
        r = None
        for k in range(k0, k0 + n):
            u = 3.0 + 0.5 * math.sin(k / 50) if spraying else 0.0
            ue = (1 - phi) * u + leak + 0.05 * float(rng.standard_normal())
            r = est.update(SprayPoint(float(k), ue, u, 0.0), 1.0)
        assert r is not None
        return r

    closed = run(0, 600, False)              # closed first: the leak is seen, phi is not
    assert closed.leak_kg_s == pytest.approx(leak, abs=0.03)
    assert closed.leak_confidence > 0.5 and closed.phi_confidence < 0.5
    spray = run(600, 600, True)              # then spraying: phi is seen
    assert spray.phi == pytest.approx(phi, abs=0.03)
    assert spray.phi_confidence > 0.5
    later = run(1200, int(4 * cfg.forgetting_tau_s), False)   # long closed again
    assert later.leak_kg_s == pytest.approx(leak, abs=0.03)
    assert later.phi_confidence < spray.phi_confidence


def _feed(est: TwoParamEstimator, k0: int, n: int, u: float, ue, seed: int) -> list:
    rng = np.random.default_rng(seed)
    return [est.update(SprayPoint(float(k), ue(k) + 0.05 * float(rng.standard_normal()), u, 0.0),
                       1.0) for k in range(k0, k0 + n)]


def test_leak_appearing_while_spraying_is_learned_in_seconds_as_an_additive_excess():
    cfg = load_diagnosis_config().estimate
    est = TwoParamEstimator(cfg, 8.0)
    quiet = _feed(est, 0, 1200, 2.0, lambda k: 2.0, 2)        # healthy, steady spraying
    assert all(r.excess_kg_s == 0.0 and r.excess_std_kg_s == math.inf for r in quiet)
    assert est._phi.n_changes == est._excess.n_changes == 0   # noise alone declares no change
    after = _feed(est, 1200, 20, 2.0, lambda k: 2.0 + 1.2, 3)  # +1.2 kg/s from sample 1200
    r = after[-1]
    assert r.excess_kg_s == pytest.approx(1.2, abs=0.1)
    assert shrunk(r.excess_kg_s, r.excess_std_kg_s) == pytest.approx(1.2, abs=0.1)
    assert r.phi == pytest.approx(-0.6, abs=0.1)              # the same residual as a fraction
    closed = _feed(est, 1220, 5, 0.0, lambda k: 1.2, 4)       # valve closes: the leak itself
    assert closed[-1].excess_kg_s == 0.0 and closed[-1].leak_kg_s == pytest.approx(1.2, abs=0.1)


def test_first_closed_samples_give_a_confident_leak_at_once():
    # after a long spraying stretch the valve closes on a 0.8 kg/s leak: the first prediction
    # errors are the prior's (leak 0), not noise, and must not set the noise scale that the
    # confidence is measured against
    cfg = load_diagnosis_config().estimate
    est = TwoParamEstimator(cfg, 8.0)
    _feed(est, 0, 600, 2.0, lambda k: 2.0, 6)
    r = _feed(est, 600, 15, 0.0, lambda k: 0.8, 5)[-1]
    assert r.leak_kg_s == pytest.approx(0.8, abs=0.05) and r.leak_confidence > 0.5


def test_shrunk_weighs_an_estimate_by_its_standard_deviation():
    assert shrunk(1.2, 0.0) == 1.2 and shrunk(1.0, 1.0) == 0.5
    assert shrunk(1.0, math.inf) == 0.0 and shrunk(0.0, 0.1) == 0.0
    assert shrunk(math.nan, 0.1) == 0.0 and shrunk(0.01, 0.1) < 0.0001


def test_stroking_valve_is_not_learned():
    cfg = load_diagnosis_config().estimate
    est = TwoParamEstimator(cfg, 8.0)
    r = est.update(SprayPoint(0.0, 5.0, 2.0, cfg.u_span_max_kg_s + 0.1), 1.0)
    assert not r.updated and r.phi == 0.0 and r.leak_kg_s == 0.0


def test_trend_forecast_on_a_clean_ramp_and_held_buckets():
    tt = TrendTracker(600.0, 0.2, 72.0, 6, 2.0, 0.5, 0.5)
    rng = np.random.default_rng(0)
    for k in range(0, 20 * 3600, 10):
        conf = 0.0 if 5 * 3600 <= k < 8 * 3600 else 1.0            # held stretch
        tt.push(float(k), 10.0, 0.01 * k / 3600 + 0.005 * float(rng.standard_normal()), conf)
    f = tt.forecast
    assert f.rate_per_h == pytest.approx(0.01, rel=0.05)
    assert f.hours_to_threshold == pytest.approx((0.5 - f.value) / f.rate_per_h)
    assert f.hours_low <= f.hours_to_threshold <= f.hours_high
    assert hours_to(0.5, 0.6, 0.01) == 0.0 and hours_to(0.5, 0.1, -0.01) == math.inf


def test_passing_valve_open_loop_is_isolated_with_the_advice():
    ms = open_loop(lambda t: 0.0, 0.0, 0.8, 600, noise_c=0.1, seed=5)
    d = make_diagnoser()
    sp = ms[0].x1_c + 3.0                   # the outlet sits 3 degC below the setpoint
    hs = [d.step(m, sp) for m in ms]
    assert hs[-1].fault_class == PASSING_VALVE and hs[-1].judged
    assert hs[-1].leak_hat_kg_s == pytest.approx(0.8, abs=0.05)
    assert hs[-1].level == 2                # cold with the spray closed
    assert passing_valve_advice(ms[-1].x1_c, sp, hs[-1].leak_hat_kg_s) in hs[-1].message
    assert d.observer_leak_kg_s == pytest.approx(0.8, abs=0.05)


def test_healthy_open_loop_stays_healthy_and_frozen_is_caught_fast():
    ms = open_loop(steps([2.0, 3.0, 2.5], 200.0), 0.0, 0.0, 900, noise_c=0.1, seed=7)
    d = make_diagnoser()
    hs = [d.step(m, m.x1_c) for m in ms[:600]]
    assert {h.fault_class for h in hs if h.judged} == {HEALTHY}
    assert max(h.level for h in hs) == 0
    frozen_at = ms[600].x1_c
    t_detect = None
    for m in ms[600:]:
        h = d.step(replace(m, x1_c=frozen_at), 540.0)
        if h.fault_class == SENSOR_FAULT_X1 and t_detect is None:
            t_detect = m.t_s - ms[600].t_s
    assert t_detect is not None and t_detect <= 30.0


def test_not_judged_at_start_and_after_bad_input():
    ms = open_loop(lambda t: 2.0, 0.0, 0.0, 300, noise_c=0.1)
    d = make_diagnoser()
    first = d.step(ms[0])
    assert not first.judged and first.level == 0
    for m in ms[1:250]:
        d.step(m)
    bad = d.step(replace(ms[250], x1_c=math.nan))
    assert not bad.judged and "not judged" in bad.message


def test_isolator_debounces():
    cfg = load_diagnosis_config()
    iso = Isolator(cfg, 8.0)
    from hrsg_diagnosis.estimate import ParamEstimate
    leak = ParamEstimate(0.0, 0.01, 0.9, 1.0, 0.01, 0.9, True)
    t0 = cfg.isolation.warmup_s + 1.0
    v = iso.step(t0, t0, leak, False, 540.0, 540.0, 0.0)          # warm-up done in one step
    assert v.judged and v.fault_class == HEALTHY and v.confidence == 0.5
    v = iso.step(t0 + cfg.isolation.confirm_s / 2, 1.0, leak, False, 540.0, 540.0, 0.0)
    assert v.fault_class == HEALTHY
    v = iso.step(t0 + cfg.isolation.confirm_s, 1.0, leak, False, 540.0, 540.0, 0.0)
    assert v.fault_class == PASSING_VALVE and v.level == 2        # 1 kg/s >= 5 % of 8 kg/s


def test_config_errors_name_file_and_key(tmp_path):
    f = tmp_path / "diagnosis.yaml"
    f.write_text("hrsg_diagnosis:\n  ros__parameters:\n    setpoint_c: 900.0\n")
    with pytest.raises(ConfigError, match=r"diagnosis.yaml.*setpoint_c"):
        load_diagnosis_config(f)
    with pytest.raises(ConfigError, match="isolation.phi_warn"):
        DiagnosisConfig.from_params({**_flat(), "isolation.phi_warn": 2.0}, "x.yaml")


def _flat() -> dict[str, object]:
    from hrsg_core.params import load_ros_parameters
    from hrsg_core.paths import config_path
    from hrsg_core.schema import flatten

    return flatten(load_ros_parameters("hrsg_diagnosis", config_path("diagnosis.yaml")))


def test_disturbance_dataclass_is_the_model_input():
    # the open-loop generator above feeds the nominal disturbances: a sanity check of the
    # helper itself (a wrong helper would make every test above meaningless)
    mc = load_model_config()
    assert isinstance(mc.nominal, Disturbances)
    ms = open_loop(lambda t: 2.0, 0.0, 0.0, 50)
    assert abs(ms[-1].x1_c - ms[0].x1_c) < 1e-6     # started at the steady state: stays there
