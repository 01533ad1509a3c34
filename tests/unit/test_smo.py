"""Sliding mode observer (paper eq. 3, e1 in both injections) and the section-4 gain checker."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _algo_sim import MiniPlant
from hypothesis import given, settings
from hypothesis import strategies as st

from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.signals import Disturbances
from hrsg_observer.smo import (
    SlidingModeObserver,
    SmoConfig,
    check_gain_conditions,
    load_smo_config,
    make_observer,
    sat,
)
from hrsg_plant_sim.model import load_model_config

MC = load_model_config()
CFG = load_smo_config()


def run_observer(plant: MiniPlant, obs: SlidingModeObserver, n: int, u_kg_s: float,
                 phi_hat: float = 0.0) -> np.ndarray:
    """x2_hat - x2 after each sample."""
    err = []
    for _ in range(n):
        m, truth = plant.measure()
        est = obs.step(m, phi_hat)
        err.append(est.x2_hat_c - truth.x2_c)
        plant.apply(u_kg_s)
    return np.array(err)


def test_converges_from_wrong_x2_noise_free() -> None:
    plant = MiniPlant(MC)
    m, truth = plant.measure()
    obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c + 20.0)
    err = run_observer(plant, obs, 300, plant.u_prev)
    assert abs(err[0]) > 19.0
    first = int(np.argmax(np.abs(err) < 0.5))
    # the model alone (no injection) forgets an x2 error with the mixing time constant
    # T2 = 1/(K3 (d2 + u)): 20 -> 0.5 degC takes T2 ln 40 (36 s); the e1 injection must beat it
    # (measured 18 s; with lam2 = 0 or a wrong-signed injection it takes 36 / 115 s).
    d = MC.nominal
    open_loop_s = math.log(20.0 / 0.5) / (MC.params.K3 * (d.d2 + plant.u_prev))
    assert 0 < first < 0.85 * open_loop_s, f"took {first} s to get within 0.5 C"
    assert np.all(np.abs(err[first:]) < 0.5)
    assert abs(err[-1]) < 0.01


def test_converges_with_noise_and_fault_known() -> None:
    plant = MiniPlant(MC, noise_c=0.1, seed=3, phi_fn=lambda t: 0.4)
    m, truth = plant.measure()
    obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c - 20.0)
    err = run_observer(plant, obs, 400, 4.0, phi_hat=0.4)
    rms = float(np.sqrt(np.mean(err[150:] ** 2)))
    assert rms < 0.5, rms


def test_second_injection_is_driven_by_e1() -> None:
    """Eq. 3's x2 line injects lam2 sat(e1/delta2) (e2 is not measurable)."""
    obs = SlidingModeObserver(CFG, MC.params, 540.0, 494.0)
    d = MC.nominal
    open_loop = obs.rhs(540.0, 494.0, None, 2.0, 0.0, d)
    for e1 in (0.3, -0.7, 5.0):
        f1, f2 = obs.rhs(540.0, 494.0, 540.0 + e1, 2.0, 0.0, d)
        assert f1 - open_loop[0] == pytest.approx(CFG.lam1_c_s * sat(e1 / CFG.delta1_c))
        assert f2 - open_loop[1] == pytest.approx(CFG.lam2_c_s * sat(e1 / CFG.delta2_c))


def _x2_measured(plant: MiniPlant, obs: SlidingModeObserver, n: int, u_kg_s: float,
                 reading=lambda k, x2: x2, phi_hat: float = 0.0) -> np.ndarray:
    """x2_hat - x2 after each sample, the observer given ``reading(k, true x2)`` as x2_c."""
    err = []
    for k in range(n):
        m, truth = plant.measure()
        est = obs.step(dataclasses.replace(m, x2_c=reading(k, truth.x2_c)), phi_hat)
        err.append(est.x2_hat_c - truth.x2_c)
        plant.apply(u_kg_s)
    return np.array(err)


def test_a_measured_x2_is_injected_and_tracked_faster_than_e1_alone() -> None:
    """With the x2 transmitter's reading, x2_hat follows it (e2 injection, eq. 3 as printed):
    a 5 degC error is gone in a few seconds instead of the e1 injection's 18 s for 20 degC;
    under an unknown fault (phi 0.4 true, 0 assumed) the e1-driven estimate is biased by 5 degC,
    the measured one by the model's rate error over the injection's linear gain (0.88 degC/s /
    2.5 1/s = 0.35 degC)."""
    plant = MiniPlant(MC)
    m, truth = plant.measure()
    obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c + 5.0)
    err = _x2_measured(plant, obs, 60, plant.u_prev)
    assert int(np.argmax(np.abs(err) < 0.1)) <= 5 and np.all(np.abs(err[5:]) < 0.1), err[:8]
    runs = []
    noise = np.random.default_rng(5).standard_normal(400) * 0.1
    for reading in (lambda k, x2: math.nan, lambda k, x2: x2 + noise[k]):
        plant = MiniPlant(MC, noise_c=0.1, seed=3, phi_fn=lambda t: 0.4)
        m, truth = plant.measure()
        obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c)
        runs.append(_x2_measured(plant, obs, 400, 4.0, reading))
    biased, measured = (float(np.sqrt(np.mean(e[150:] ** 2))) for e in runs)
    assert measured < 0.4 and biased > 4.0, (measured, biased)


def test_a_reading_the_check_rejects_leaves_the_e1_observer_bit_for_bit() -> None:
    """A measured x2 farther than x2_check_c from x2_hat is not used: the estimate is exactly
    the one without a transmitter; NaN readings likewise."""
    out = []
    for reading in (lambda k, x2: math.nan, lambda k, x2: x2 + 3.0 + CFG.x2_check_c + 0.5,
                    lambda k, x2: x2 - 40.0):
        plant = MiniPlant(MC, noise_c=0.1, seed=4)
        m, truth = plant.measure()
        obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c + 3.0)
        out.append(_x2_measured(plant, obs, 120, plant.u_prev, reading).tobytes())
    assert out[0] == out[1] == out[2]


def test_make_observer_starts_x2_hat_at_a_measured_x2() -> None:
    plant = MiniPlant(MC)
    m, _ = plant.measure()
    assert make_observer(MC, dataclasses.replace(m, x2_c=488.25), CFG).x2_hat_c == 488.25


def test_stiff_gains_take_more_substeps_and_stay_stable() -> None:
    stiff = dataclasses.replace(CFG, lam1_c_s=50.0, delta1_c=0.1, lam2_c_s=200.0, delta2_c=0.5)
    plant = MiniPlant(MC)
    m, truth = plant.measure()
    obs = SlidingModeObserver(stiff, MC.params, m.x1_c, truth.x2_c + 5.0)
    err = run_observer(plant, obs, 200, plant.u_prev)
    assert obs.last_substeps > stiff.substeps
    assert np.all(np.isfinite(err)) and abs(err[-1]) < 0.5


def test_invalid_sample_propagates_open_loop_and_is_flagged() -> None:
    plant = MiniPlant(MC)
    m, truth = plant.measure()
    obs = SlidingModeObserver(CFG, MC.params, m.x1_c, truth.x2_c)
    obs.step(m, 0.0)
    plant.apply(plant.u_prev)
    m, truth = plant.measure()
    bad = dataclasses.replace(m, x1_c=math.nan)
    est = obs.step(bad, 0.0)
    assert not est.valid and math.isnan(est.e1_c)
    assert math.isfinite(est.x1_hat_c) and abs(est.x2_hat_c - truth.x2_c) < 0.1


def test_make_observer_starts_from_first_sample() -> None:
    plant = MiniPlant(MC, phi_fn=lambda t: 0.3)
    m, truth = plant.measure()
    obs = make_observer(MC, m, load_ros_parameters("hrsg_observer"))
    assert obs.x1_hat_c == m.x1_c
    # steady x2 implied by x1 through eq. 2's first line (independent of phi)
    assert obs.x2_hat_c == pytest.approx(truth.x2_c, abs=1e-6)


def test_gain_conditions_nominal_and_violations() -> None:
    p, d, umax = MC.params, MC.nominal, MC.valve.u_max_kg_s
    g = check_gain_conditions(CFG, p, d, umax)
    assert g.lam1_min == pytest.approx(p.K2 * d.d7 + p.K3 * (d.d2 + umax))
    assert g.lam2_min == pytest.approx(p.K3 * (d.d4 - d.d5) * umax)
    assert g.k2_d7_sq == pytest.approx(p.K2 * d.d7 ** 2)
    assert g.all_ok
    weak = dataclasses.replace(CFG, lam2_c_s=0.9 * g.lam2_min, lam1_c_s=0.9 * g.lam1_min)
    gw = check_gain_conditions(weak, p, d, umax)
    assert not gw.lam1_ok and not gw.lam2_ok and not gw.all_ok
    heavy = dataclasses.replace(d, d7=1.01 / math.sqrt(p.K2))
    assert not check_gain_conditions(CFG, p, heavy, umax).assumption3_ok


def test_config_rejects_unknown_and_out_of_range_keys() -> None:
    raw = load_ros_parameters("hrsg_observer")
    with pytest.raises(ConfigError, match="hrsg_observer.lam3_c_s"):
        SmoConfig.from_params({**raw, "lam3_c_s": 1.0})
    with pytest.raises(ConfigError, match="delta1_c.*allowed range"):
        SmoConfig.from_params({**raw, "delta1_c": -1.0})
    with pytest.raises(ConfigError, match="disturbance_interp"):
        SmoConfig.from_params({**raw, "disturbance_interp": "cubic"})


@pytest.mark.parametrize("interp", ["foh", "previous", "current"])
def test_disturbance_holds_track_a_load_ramp(interp: str) -> None:
    """All three documented disturbance reconstructions track a fuel ramp; FOH best."""
    n = MC.nominal

    def d_fn(t: float):
        return dataclasses.replace(n, d1=n.d1 * (1.0 + 0.05 * min(1.0, max(0.0, (t - 50) / 100))))

    plant = MiniPlant(MC, d_fn=d_fn)
    m, truth = plant.measure()
    cfg = dataclasses.replace(CFG, disturbance_interp=interp)
    obs = SlidingModeObserver(cfg, MC.params, m.x1_c, truth.x2_c)
    err = run_observer(plant, obs, 300, plant.u_prev)
    assert np.max(np.abs(err)) < 1.0


_DIST = st.tuples(st.floats(5, 15), st.floats(30, 90), st.floats(-2e3, 2e3), st.floats(480, 560),
                  st.floats(120, 200), st.floats(-0.05, 0.05), st.floats(30, 90))


@settings(max_examples=200, deadline=None)
@given(x1=st.floats(450, 600), x2=st.floats(400, 560), y0=st.floats(450, 600),
       y1=st.floats(450, 600), u=st.floats(0.0, 8.0), phi=st.floats(0.0, 1.0), a=_DIST, b=_DIST,
       h=st.sampled_from([0.5, 1.0, 2.0, 5.0, 10.0]),
       y2=st.one_of(st.none(), st.tuples(st.floats(400, 560), st.floats(400, 560))))
def test_propagation_is_rk4_on_rhs_bit_for_bit(x1, x2, y0, y1, u, phi, a, b, h, y2) -> None:
    """_propagate's inlined right-hand side is :meth:`rhs` (model.py's rate functions plus the
    injections, with and without a measured x2), evaluated at FOH-interpolated disturbances and
    outputs: same floats exactly."""
    obs = SlidingModeObserver(CFG, MC.params, x1, x2)
    da, db = Disturbances(*a), Disturbances(*b)
    obs._propagate(h, u, phi, da, db, y0, y1, y2)
    n = obs.last_substeps

    def f(z1: float, z2: float, al: float) -> tuple[float, float]:
        d = Disturbances(*(va + al * (vb - va) for va, vb in zip(a, b)))
        return obs.rhs(z1, z2, y0 + al * (y1 - y0), u, phi, d,
                       y2_c=None if y2 is None else y2[0] + al * (y2[1] - y2[0]))
    r1, r2, hs = x1, x2, h / n
    for j in range(n):
        a0, am, al1 = j / n, (j + 0.5) / n, (j + 1) / n
        k1 = f(r1, r2, a0)
        k2 = f(r1 + 0.5 * hs * k1[0], r2 + 0.5 * hs * k1[1], am)
        k3 = f(r1 + 0.5 * hs * k2[0], r2 + 0.5 * hs * k2[1], am)
        k4 = f(r1 + hs * k3[0], r2 + hs * k3[1], al1)
        r1 += hs / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        r2 += hs / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    assert (obs.x1_hat_c, obs.x2_hat_c) == (r1, r2)
