"""The simulator: RK4 vs solve_ivp and vs the model's rate functions, steady state, valve, fault,
leak, mismatch, seeding, signals by blocks (step time is a benchmark: hrsg bench; memory:
test_long_run_memory.py)."""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.signal import lfilter

import hrsg_plant_sim.plant as plant_mod
from hrsg_core.config import ConfigError
from hrsg_core.signals import Disturbances
from hrsg_plant_sim.instruments import Thermowell
from hrsg_plant_sim.model import load_model_config, x1_rate_c_s, x2_rate_c_s
from hrsg_plant_sim.plant import (
    Plant,
    integrate_interval,
    nominal_initial_guess,
    signal_blocks,
    steady_state,
)
from hrsg_plant_sim.scenario import list_scenarios, load_scenario

CFG = load_model_config()
QUIET = dataclasses.replace(CFG, valve=dataclasses.replace(CFG.valve, position_noise_kg_s=0.0))
U_MAX = CFG.valve.u_max_kg_s
RATE = CFG.valve.rate_limit_kg_s2

BASE = {"name": "t", "duration_s": 200, "dt_s": 1.0, "warmup_s": 10, "seed": 3,
        "setpoint_c": 540.0, "noise": {"x1_c": 0.0}}


def scenario(tmp_path, **changes):
    data = dict(BASE)
    data.update(changes)
    p = tmp_path / f"s{abs(hash(repr(sorted(data.items())))) % 10**8}.yaml"
    p.write_text(yaml.safe_dump(data))
    return load_scenario(p)


def lerp(a: Disturbances, b: Disturbances, s: float) -> Disturbances:
    v = [x + (y - x) * s for x, y in zip(a.as_tuple(), b.as_tuple())]
    v[5] = a.d6                                    # d6 held over the interval
    return Disturbances(*v)


def test_rk4_matches_solve_ivp_with_fault_leak_drift_and_moving_input(tmp_path):
    s = scenario(
        tmp_path, duration_s=150, plant_mismatch={"K1": 1.02, "K3": 0.9},
        fault={"phi": [[0, 0.0], [40, 0.0], [40, 0.5], [150, 0.8]], "leak": [[0, 0.0], [90, 0.05]]},
        disturbances={"d1": {"scale": [[0, 1.0], [30, 1.0], [30, 1.05]]},
                      "d4": {"offset": [[0, 0.0], [50, 0.0], [100, 4.0]]},
                      "d2": {"scale": [[0, 1.0], [60, 1.0], [80, 1.03]]},
                      "drift": {"d1_rel": 0.01, "d4_c": 2.0, "tau_s": 50}})
    plant = Plant(s, CFG)
    p = plant.params
    x = np.array([plant.initial_state().x1_c, plant.initial_state().x2_c])
    worst = 0.0
    while not plant.done:
        k = plant.k
        plant.apply(2.0 + 3.0 * math.sin(0.07 * k) + (4.0 if 60 <= k < 70 else 0.0))
        u_eff = plant.u_eff_kg_s
        da, db = plant.disturbances(k), plant.disturbances(k + 1)

        def rhs(t, y, da=da, db=db, u_eff=u_eff):
            d = lerp(da, db, t / s.dt_s)
            return [x1_rate_c_s(p, y[0], y[1], d), x2_rate_c_s(p, y[1], u_eff, d)]

        sol = solve_ivp(rhs, (0.0, s.dt_s), x, method="DOP853", rtol=1e-10, atol=1e-10)
        x = sol.y[:, -1]
        worst = max(worst, abs(x[0] - plant.x1_c), abs(x[1] - plant.x2_c))
        x = np.array([plant.x1_c, plant.x2_c])     # compare per interval on the plant's state
    assert worst < 1e-8          # RK4 with 10 substeps: ~1e-10; 1 substep would give ~1e-6
    assert plant.x1_c != pytest.approx(540.0, abs=0.5)  # the trajectory really moved


def test_integrate_interval_is_the_plant_integrator(tmp_path):
    s = scenario(tmp_path, disturbances={"d4": {"offset": [[0, 0.0], [200, 5.0]]}})
    plant = Plant(s, CFG)
    x1, x2 = plant.x1_c, plant.x2_c
    plant.apply(3.0)
    assert (plant.x1_c, plant.x2_c) == integrate_interval(
        plant.params, x1, x2, plant.u_eff_kg_s, plant.disturbances(0), plant.disturbances(1),
        s.dt_s, CFG.substeps)


@pytest.mark.parametrize("changes", [
    {},
    {"plant_mismatch": {"K1": 1.02}, "fault": {"phi": 0.4}},
    {"fault": {"leak": 0.1}, "disturbances": {"d1": {"scale": 1.05}}},
])
def test_steady_state_stays_steady(tmp_path, changes):
    s = scenario(tmp_path, duration_s=1000, **changes)
    plant = Plant(s, QUIET)
    ini = plant.initial_state()
    assert not ini.saturated
    while not plant.done:
        meas, truth = plant.measure()
        plant.apply(ini.u_cmd_kg_s)
    assert abs(plant.x1_c - 540.0) < 1e-9 and abs(plant.x2_c - ini.x2_c) < 1e-9
    assert meas.valve_pos_kg_s == pytest.approx(ini.u_eff_kg_s, abs=1e-12)


def test_initial_state_default_and_explicit(tmp_path):
    plant = Plant(scenario(tmp_path, fault={"phi": 0.5}), CFG)
    ini = plant.initial_state()
    assert ini.x1_c == pytest.approx(540.0) and ini.u_eff_kg_s == pytest.approx(2.0)
    assert ini.u_cmd_kg_s == pytest.approx(4.0)                   # u_eff / (1 - phi)
    meas, truth = plant.measure()
    assert meas.u_cmd_kg_s == pytest.approx(4.0)                  # valve pre-history at k = 0
    assert truth.u_eff_kg_s == pytest.approx(2.0) and truth.phi == 0.5
    plant = Plant(scenario(tmp_path, initial={"x1_c": 545.0, "x2_c": 500.0}), CFG)
    assert (plant.x1_c, plant.x2_c) == (545.0, 500.0)
    assert plant.initial_state().u_cmd_kg_s == pytest.approx(2.0)


def test_initial_state_clamped_when_valve_cannot_hold(tmp_path):
    # phi = 0.8 leaves 1.6 kg/s of spray, less than the 2.0 needed: x1 starts above setpoint
    plant = Plant(scenario(tmp_path, fault={"phi": 0.8}), CFG)
    ini = plant.initial_state()
    assert ini.saturated and ini.u_cmd_kg_s == pytest.approx(U_MAX)
    assert ini.u_eff_kg_s == pytest.approx(1.6) and ini.x1_c > 541.0


def test_nominal_initial_guess_ignores_mismatch_fault_and_scenario():
    g = nominal_initial_guess(CFG)
    assert g.x1_c == pytest.approx(540.0) and g.u_eff_kg_s == pytest.approx(2.0)
    truth_like = steady_state(CFG.params.scaled(K1=1.02), CFG.nominal, 540.0, CFG.valve, 0.5)
    assert truth_like.x2_c != pytest.approx(g.x2_c, abs=0.5)


def test_valve_clamp_and_rate_limit(tmp_path):
    plant = Plant(scenario(tmp_path), QUIET)
    u0 = plant.initial_state().u_cmd_kg_s
    plant.apply(100.0)
    assert plant.u_cmd_kg_s == pytest.approx(u0 + RATE * 1.0)
    assert plant.u_requested_kg_s == 100.0
    for _ in range(30):
        plant.apply(100.0)
    assert plant.u_cmd_kg_s == U_MAX
    seen = []
    for _ in range(25):
        plant.apply(-5.0)
        seen.append(plant.u_cmd_kg_s)
    assert np.diff(seen).min() >= -RATE - 1e-12 and seen[-1] == 0.0
    meas, _ = plant.measure()
    assert meas.u_cmd_kg_s == 0.0 and meas.valve_pos_valid
    with pytest.raises(ValueError):
        plant.apply(float("nan"))


def test_fault_and_leak_effective_spray(tmp_path):
    plant = Plant(scenario(tmp_path, fault={"phi": [[0, 0.0], [5, 0.0], [5, 0.25]],
                                            "leak": [[0, 0.0], [20, 0.0], [20, 0.15]]}), QUIET)
    u = plant.initial_state().u_cmd_kg_s
    for _ in range(5):
        plant.apply(u)
    assert plant.u_eff_kg_s == pytest.approx(u)                   # interval [4, 5): phi = 0
    plant.apply(u)
    assert plant.u_eff_kg_s == pytest.approx(0.75 * u)            # phi jump acts from t = 5
    while plant.k < 20:
        plant.apply(0.0)
    assert plant.u_eff_kg_s == 0.0
    plant.apply(0.0)
    assert plant.u_eff_kg_s == pytest.approx(0.15 * U_MAX)        # leak flows with u = 0
    meas, truth = plant.measure()
    assert meas.valve_pos_kg_s == pytest.approx(1.2) and truth.leak_frac == 0.15
    twin = Plant(scenario(tmp_path, fault={"phi": [[0, 0.0], [5, 0.0], [5, 0.25]]}), QUIET)
    while twin.k < plant.k:
        twin.apply(u if twin.k < 6 else 0.0)
    assert twin.x1_c == pytest.approx(plant.x1_c, abs=0.05)       # leak only from t = 20
    for _ in range(60):
        plant.apply(0.0)
        twin.apply(0.0)
    assert plant.x1_c < twin.x1_c - 1.0                            # the leak cools


def test_mismatch_changes_plant_not_nominal(tmp_path):
    s0 = scenario(tmp_path)
    s1 = scenario(tmp_path, plant_mismatch={"K1": 1.02})
    p0, p1 = Plant(s0, CFG), Plant(s1, CFG)
    assert p1.params.K1 == pytest.approx(1.02 * CFG.params.K1)
    assert p1.nominal_params == CFG.params == load_model_config().params
    assert p1.initial_state().x2_c < p0.initial_state().x2_c - 0.5
    assert p1.initial_state().u_eff_kg_s > p0.initial_state().u_eff_kg_s + 0.1
    while not p0.done:
        p0.apply(2.0)
        p1.apply(2.0)
    assert p0.x1_c == pytest.approx(540.0, abs=1e-9)
    assert p1.x1_c - p0.x1_c > 0.5                                 # 2 % more heat, same spray


def test_seeded_reproducibility_and_separate_streams(tmp_path):
    kw = dict(noise={"x1_c": 0.2}, disturbances={"drift": {"d1_rel": 0.005, "d4_c": 1.0,
                                                           "tau_s": 60}})

    def run(s, cfg=CFG):
        plant, out = Plant(s, cfg), []
        while not plant.done:
            m, t = plant.measure()
            out.append((m.x1_c, m.valve_pos_kg_s, m.d.d1, m.d.d4, m.d.d6, t.x1_c))
            plant.apply(2.5)
        return np.array(out)

    a, b = run(scenario(tmp_path, **kw)), run(scenario(tmp_path, **kw))
    assert np.array_equal(a, b)
    c = run(scenario(tmp_path, seed=4, **kw))
    assert not np.allclose(a[:, 0] - a[:, 5], c[:, 0] - c[:, 5])
    assert not np.allclose(a[:, 3], c[:, 3])
    # more sensor noise changes the noise only, not the drift or the position noise
    kw2 = dict(kw, noise={"x1_c": 0.4})
    d = run(scenario(tmp_path, **kw2))
    assert np.array_equal(a[:, 1:], d[:, 1:])
    assert np.allclose(d[:, 0] - d[:, 5], 2.0 * (a[:, 0] - a[:, 5]))
    noise = a[:, 0] - a[:, 5]
    assert 0.15 < noise.std() < 0.25
    assert 0.02 < (a[:, 1] - 2.5).std() < 0.06                    # position noise 0.04 kg/s


def test_measure_idempotent_done_and_d6_from_d4(tmp_path):
    s = scenario(tmp_path, duration_s=20, disturbances={
        "d4": {"offset": [[0, 0.0], [10, 2.0]]}, "drift": {"d4_c": 0.5, "tau_s": 30}})
    plant = Plant(s, CFG)
    m1, t1 = plant.measure()
    m2, t2 = plant.measure()
    assert m1 == m2 and t1 == t2
    for k in range(s.n_samples):
        d, dn = plant.disturbances(k), plant.disturbances(k + 1)
        assert d.d6 == pytest.approx((dn.d4 - d.d4) / s.dt_s)
        plant.apply(2.0)
    assert plant.done and plant.k == 20 and plant.t_s == 20.0
    closing_meas, closing = plant.measure()          # closing sample: truth of the last interval
    assert closing.sample_index == 20 and closing.u_eff_kg_s == pytest.approx(2.0)
    with pytest.raises(RuntimeError):
        plant.apply(1.0)


def test_combined_disturbance_out_of_range_is_config_error(tmp_path):
    s = scenario(tmp_path, disturbances={"d7": {"scale": [[0, 1.0], [100, 0.0]]}})
    with pytest.raises(ConfigError) as exc:
        Plant(s, CFG)
    assert exc.value.key == "disturbances.d7" and s.source in str(exc.value)


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_scenarios_need_spray_and_valve_can_hold(name):
    plant = Plant(load_scenario(name), CFG)
    dem = plant.quasi_steady_demand()
    assert dem["u_eff_needed_kg_s"].min() > 0.3, "heat input must drive x1 above the setpoint"
    if name == "leak_15_shutdown":
        # the honest point: after shutdown the spray needed is below the leak's flow
        assert dem["u_eff_needed_kg_s"][-1] < 0.6 * dem["leak_kg_s"][-1]
    elif name == "stuck_valve":
        # stuck at 15 % from 900 s (phi = 1): the spray needed is above what the valve gives
        assert dem["u_eff_needed_kg_s"][-1] > 1.2 * dem["leak_kg_s"][-1]
        assert dem["u_cmd_needed_kg_s"][:900].max() < 0.9 * U_MAX
    else:
        assert dem["u_cmd_needed_kg_s"].max() < 0.9 * U_MAX, "valve range must hold setpoint"
    assert not plant.initial_state().saturated


def test_leak_shutdown_settles_below_setpoint_with_valve_closed():
    s = load_scenario("leak_15_shutdown")
    plant = Plant(s, CFG)
    n = s.n_samples - 1
    end = steady_state(plant.params, plant.disturbances(n), s.setpoint_at(n * s.dt_s), CFG.valve,
                       plant.phi_at(n), plant.leak_at(n))
    assert end.saturated and end.u_cmd_kg_s == 0.0
    assert end.x1_c < s.setpoint_at(n * s.dt_s) - 3.0


def _rk4_on_model(p, x1, x2, u_eff, a, b, dt, n):
    """Reference: classic RK4 on model.x1_rate_c_s / x2_rate_c_s with FOH disturbances."""
    def f(y1, y2, s):
        d = lerp(a, b, s)
        return x1_rate_c_s(p, y1, y2, d), x2_rate_c_s(p, y2, u_eff, d)
    h = dt / n
    for i in range(n):
        s0, sm, s1 = i / n, (i + 0.5) / n, (i + 1) / n
        k1 = f(x1, x2, s0)
        k2 = f(x1 + h / 2 * k1[0], x2 + h / 2 * k1[1], sm)
        k3 = f(x1 + h / 2 * k2[0], x2 + h / 2 * k2[1], sm)
        k4 = f(x1 + h * k3[0], x2 + h * k3[1], s1)
        x1 += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        x2 += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return x1, x2


_DIST = st.tuples(st.floats(5, 15), st.floats(30, 90), st.floats(-2e3, 2e3), st.floats(480, 560),
                  st.floats(120, 200), st.floats(-0.05, 0.05), st.floats(30, 90))


@settings(max_examples=200, deadline=None)
@given(x1=st.floats(450, 600), x2=st.floats(400, 560), u=st.floats(0.0, U_MAX), a=_DIST, b=_DIST,
       dt=st.sampled_from([0.5, 1.0, 2.0, 5.0, 10.0]), n=st.integers(1, 20),
       scale=st.floats(0.5, 2.0))
def test_plant_integrator_equals_rk4_on_the_model_rate_functions(x1, x2, u, a, b, dt, n, scale):
    """plant._rk4_foh (eq. 2 rearranged for speed) is RK4 on model.py's rate functions."""
    p = CFG.params.scaled(K1=scale, K3=1.0 / scale)
    da, db = Disturbances(*a), Disturbances(*b)
    got = integrate_interval(p, x1, x2, u, da, db, dt, n)
    ref = _rk4_on_model(p, x1, x2, u, da, db, dt, n)
    assert got == pytest.approx(ref, rel=1e-12, abs=1e-9)


# --- signals by blocks ------------------------------------------------------------------------

DRIFTING = dict(duration_s=2000, noise={"x1_c": 0.2, "x2_c": 0.3},
                sensor={"x2_measured": True, "x2_lag_s": 4.0}, fault={"phi": [[0, 0.0], [700, 0.0],
                                                               [700, 0.3], [1500, 0.5]]},
                setpoint_c=[[0, 540.0], [900, 540.0], [1300, 545.0]],
                disturbances={"d1": {"scale": [[0, 1.0], [300, 1.0], [300, 1.04]]},
                              "d4": {"offset": [[0, 0.0], [100, 0.0], [1800, 6.0]]},
                              "drift": {"d1_rel": 0.01, "d4_c": 2.0, "tau_s": 120}})


def _signals_up_front(s, cfg):
    """Every signal of points 0..n computed at once: one draw per stream, one lfilter each."""
    n, dt = s.n_samples, s.dt_s
    t = np.arange(n + 1) * dt
    s_noise, s_pos, s_drift, s_x2 = np.random.SeedSequence(s.seed).spawn(4)
    sig = {}
    for name in ("d1", "d2", "d3", "d4", "d5", "d6", "d7"):
        spec, nom = s.disturbances.get(name), getattr(cfg.nominal, name)
        sig[name] = spec.sample(t, nom) if spec is not None else np.full(n + 1, nom)
    z = np.random.default_rng(s_drift).standard_normal((2, n))
    a = math.exp(-dt / s.drift.tau_s)

    def ou(zz, std):
        return np.concatenate(([0.0], lfilter([std * math.sqrt(1.0 - a * a)], [1.0, -a], zz)))

    sig["d1"] = sig["d1"] * (1.0 + ou(z[0], s.drift.d1_rel))
    sig["d4"] = sig["d4"] + ou(z[1], s.drift.d4_c)
    slope = np.diff(sig["d4"]) / dt
    sig["d6"] = np.append(slope, slope[-1])
    sig["phi"], sig["leak"], sig["setpoint"] = (p.sample(t) for p in (s.phi, s.leak, s.setpoint))
    sig["noise"] = np.random.default_rng(s_noise).standard_normal(n + 1) * s.noise_x1_c
    sig["pos_noise"] = (np.random.default_rng(s_pos).standard_normal(n + 1)
                        * cfg.valve.position_noise_kg_s)
    sig["x2_noise"] = np.random.default_rng(s_x2).standard_normal(n + 1) * s.noise_x2_c
    return sig


def _joined(blocks):
    parts: dict[str, list] = {}
    k_next = 0
    for k0, sig in blocks:
        assert k0 == k_next
        k_next = k0 + len(sig["d1"])
        for c, v in sig.items():
            parts.setdefault(c, []).append(v)
    return {c: np.concatenate(v) for c, v in parts.items()}


@pytest.mark.parametrize("duration_s", [2000, 2001, 2003])    # last block of 1 or more points
def test_signals_by_blocks_are_bit_identical_to_all_at_once(tmp_path, duration_s):
    s = scenario(tmp_path, **dict(DRIFTING, duration_s=duration_s))
    ref = _signals_up_front(s, CFG)
    assert ref["d4"].std() > 1.0 and ref["noise"].std() > 0.1     # drift and noise present
    assert ref["x2_noise"].std() > 0.2
    for size in (1, 2, 7, 1000, 4096, s.n_samples + 1):
        got = _joined(signal_blocks(s, CFG, size))
        assert sorted(got) == sorted(ref)
        for c in ref:
            assert got[c].tobytes() == ref[c].tobytes(), (size, c)  # float64 bits


def test_plant_steps_across_blocks_bit_identical(tmp_path, monkeypatch):
    s = scenario(tmp_path, **DRIFTING)

    def run():
        plant, out = Plant(s, CFG), []
        while True:
            m, t = plant.measure()
            out.append((m.x1_c, m.valve_pos_kg_s, m.u_cmd_kg_s, *m.d.as_tuple(), t.x1_c,
                        t.x2_c, t.phi, t.leak_frac, t.u_eff_kg_s, t.x1_ref_c, plant.setpoint_c,
                        plant.setpoint_at(plant.k), plant.phi_at(plant.k)))
            if plant.done:
                return np.array(out), plant.quasi_steady_demand()
            plant.apply(2.0 + 1.5 * math.sin(0.01 * plant.k))

    one, dem_one = run()                          # 2001 points: a single block
    monkeypatch.setattr(plant_mod, "BLOCK_SAMPLES", 64)
    many, dem_many = run()
    assert one.tobytes() == many.tobytes()
    for key, v in dem_one.items():
        assert v.tobytes() == dem_many[key].tobytes()


def test_any_sample_reachable_and_out_of_range_index(tmp_path, monkeypatch):
    monkeypatch.setattr(plant_mod, "BLOCK_SAMPLES", 64)
    s = scenario(tmp_path, **DRIFTING)
    ref = _signals_up_front(s, CFG)
    plant = Plant(s, CFG)
    for _ in range(300):
        plant.apply(2.0)
    for k in (0, 5, 299, 300, 301, 1000, s.n_samples):      # behind, around and ahead of k
        d = plant.disturbances(k)
        assert d.as_tuple() == tuple(float(ref[f"d{i}"][k]) for i in range(1, 8))
        assert plant.phi_at(k) == ref["phi"][k] and plant.leak_at(k) == ref["leak"][k]
        assert plant.setpoint_at(k) == ref["setpoint"][k]
    for k in (-1, s.n_samples + 1):
        with pytest.raises(IndexError, match="outside 0 .. 2000"):
            plant.disturbances(k)


def test_drift_out_of_range_late_in_the_run_is_config_error_before_sample_0(tmp_path):
    # d4 is 699 degC from t = 9500 s on (a later block); the drift (std 2 degC) leaves 700 there
    s = scenario(tmp_path, duration_s=10000, disturbances={
        "d4": {"value": [[0, 500.0], [9000, 500.0], [9500, 699.0]]},
        "drift": {"d4_c": 2.0, "tau_s": 60}})
    with pytest.raises(ConfigError) as exc:
        Plant(s, CFG)
    assert exc.value.key == "disturbances.d4" and "signal with drift" in str(exc.value)
    t_bad = float(re.search(r"at t = (\S+) s", str(exc.value)).group(1))
    assert 9000 < t_bad <= 10000


# --- the attemperator-outlet (x2) transmitter -------------------------------------------------

def _x2_readings(s, u_steps):
    plant = Plant(s, CFG)
    meas, truth = [], []
    for k in range(s.n_samples):
        m, tr = plant.measure()
        meas.append(m.x2_c)
        truth.append(tr.x2_c)
        plant.apply(plant.initial_state().u_cmd_kg_s + (u_steps if k >= 60 else 0.0))
    return np.array(meas), np.array(truth)


def test_a_plant_without_an_x2_transmitter_measures_x2_as_nan(tmp_path):
    m, _ = _x2_readings(scenario(tmp_path, duration_s=120), 1.0)
    assert np.isnan(m).all()


def test_an_ideal_x2_transmitter_reads_the_true_x2(tmp_path):
    s = scenario(tmp_path, duration_s=200, noise={"x1_c": 0.1, "x2_c": 0.0},
                 sensor={"x2_measured": True})
    m, tr = _x2_readings(s, 1.0)
    assert m.tobytes() == tr.tobytes()
    assert tr[-1] < tr[0] - 5.0                  # the spray step moved x2


def test_the_x2_transmitter_lags_and_its_noise_has_the_stated_std(tmp_path):
    lag = scenario(tmp_path, duration_s=400, noise={"x2_c": 0.0},
                   sensor={"x2_measured": True, "x2_lag_s": 10.0})
    m, tr = _x2_readings(lag, 1.0)
    tw = Thermowell(10.0, 0.0, lag.dt_s, tr[0])            # the element, run beside the plant
    expect = [tw.reading_c]
    for a, b in zip(tr[:-1], tr[1:]):
        tw.step(a, b)
        expect.append(tw.reading_c)
    assert m.tolist() == expect
    assert (m[61:80] > tr[61:80]).all()                    # cooling: the reading trails above
    noisy = scenario(tmp_path, duration_s=2000, noise={"x2_c": 0.3},
                     sensor={"x2_measured": True})
    m, tr = _x2_readings(noisy, 0.0)
    assert np.std(m - tr) == pytest.approx(0.3, rel=0.1)


def test_an_x2_transmitter_leaves_every_other_signal_as_it_was(tmp_path):
    runs = []
    for sensor in (None, {"x2_measured": True, "x2_lag_s": 3.0}):
        s = scenario(tmp_path, **dict(DRIFTING, duration_s=300, sensor=sensor))
        plant = Plant(s, CFG)
        rows = []
        for _ in range(s.n_samples):
            m, tr = plant.measure()
            rows.append((m.x1_c, *m.d.as_tuple(), m.valve_pos_kg_s, tr.x1_c, tr.x2_c))
            plant.apply(plant.initial_state().u_cmd_kg_s)
        runs.append(np.array(rows))
    assert runs[0].tobytes() == runs[1].tobytes()


# --- a failing x1 transmitter -------------------------------------------------------------------

def _x1_readings(s):
    plant = Plant(s, CFG)
    out = []
    for _ in range(s.n_samples):
        m, tr = plant.measure()
        out.append((m.t_s, m.x1_c))
        plant.apply(plant.initial_state().u_cmd_kg_s + (0.5 if m.t_s > 100 else 0.0))
    return np.array(out)


def test_a_drifting_x1_transmitter_adds_its_rate_from_its_start(tmp_path):
    ok = _x1_readings(scenario(tmp_path, duration_s=300))
    bad = _x1_readings(scenario(tmp_path, duration_s=300,
                                sensor={"x1_drift_c_per_s": -0.01, "x1_drift_from_s": 120.0}))
    t = ok[:, 0]
    assert bad[t < 120, 1].tobytes() == ok[t < 120, 1].tobytes()
    late = t >= 120
    assert bad[late, 1].tolist() == (ok[late, 1] - 0.01 * (t[late] - 120.0)).tolist()


def test_a_frozen_x1_transmitter_holds_the_reading_of_its_first_frozen_sample(tmp_path):
    ok = _x1_readings(scenario(tmp_path, duration_s=300))
    bad = _x1_readings(scenario(tmp_path, duration_s=300, sensor={"x1_frozen_from_s": 150.0}))
    t = ok[:, 0]
    assert bad[t < 150, 1].tobytes() == ok[t < 150, 1].tobytes()
    assert (bad[t >= 150, 1] == ok[t == 150, 1][0]).all()
    assert np.ptp(ok[t >= 150, 1]) > 1.0                 # the true reading moved meanwhile
