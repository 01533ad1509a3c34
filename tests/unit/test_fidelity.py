"""Plant fidelity: valve mechanics (S/J stiction, deadband, positioner lag, resolution), the
thermowell, the lumped superheater and the spray's transport delay; their scenario keys."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from hrsg_core.config import ConfigError
from hrsg_plant_sim.instruments import (
    ActuatorSpec,
    Backlash,
    PositionerLag,
    StictionSJ,
    StictionSJBatch,
    Thermowell,
    ValveMechanics,
    quantise,
)
from hrsg_plant_sim.lumped import LumpedSuperheater
from hrsg_plant_sim.model import load_model_config, valve_spray_kg_s
from hrsg_plant_sim.plant import Plant, steady_state
from hrsg_plant_sim.scenario import load_scenario

CFG = load_model_config()
U_MAX = CFG.valve.u_max_kg_s


def ramp(*legs: tuple[float, int], start: float = 50.0) -> np.ndarray:
    """Piecewise ramp: each leg (step per sample, samples)."""
    out = [start]
    for step, count in legs:
        for _ in range(count):
            out.append(out[-1] + step)
    return np.array(out)


def run_element(el, u: np.ndarray) -> np.ndarray:
    return np.array([el.step(float(x)) for x in u])


# --- S/J stiction (Choudhury, Thornhill & Shah 2005) ------------------------------------------

def test_stiction_sticks_at_reversal_until_s_then_jumps_by_j():
    s, j, step = 4.0, 1.5, 0.01
    u = ramp((step, 1000), (-step, 1000))              # up 10 %, then down 10 %
    el = StictionSJ(s, j, 50.0)
    x = run_element(el, u)
    up = slice(400, 1000)                              # moving up: lags the input by (S-J)/2
    assert np.allclose(u[up] - x[up], (s - j) / 2, atol=1e-9)
    # after the reversal at sample 1000 the valve holds until the input fell by S ...
    rev = 1000
    held = np.flatnonzero(x[rev:] != x[rev])[0]
    assert u[rev] - u[rev + held] == pytest.approx(s, abs=1.5 * step)
    # ... then slips by J and follows (S-J)/2 above the input
    assert x[rev] - x[rev + held] == pytest.approx(j, abs=1.5 * step)
    assert np.allclose(x[rev + held + 5:] - u[rev + held + 5:], (s - j) / 2, atol=1e-9)


def test_stiction_after_rest_same_direction_needs_j_only():
    s, j, step = 4.0, 1.5, 0.01
    u = ramp((step, 500), (0.0, 20), (step, 500))
    el = StictionSJ(s, j, 50.0)
    x = run_element(el, u)
    stop = 520                                          # input rests 500..520, then moves on
    moved = np.flatnonzero(x[stop:] != x[stop])[0]
    assert u[stop + moved] - u[stop] == pytest.approx(j, abs=1.5 * step)
    assert x[stop + moved] - x[stop] == pytest.approx(j, abs=1.5 * step)


def test_stiction_limit_cases_deadband_and_no_offset():
    u = 50.0 + 8.0 * np.sin(np.linspace(0.0, 6 * math.pi, 3000))
    # J = 0: a pure deadband of width S (the paper's first case)
    x = run_element(StictionSJ(3.0, 0.0, 50.0), u)
    xb = run_element(Backlash(3.0, 50.0), u)
    assert np.max(np.abs(x[600:] - xb[600:])) < 0.02
    # J = S: the moving valve follows the input with no offset
    el = StictionSJ(2.0, 2.0, 50.0)
    x = run_element(el, u)
    moved = np.flatnonzero(np.diff(x) != 0.0) + 1
    assert moved.size > 2000 and np.allclose(x[moved], u[moved], rtol=0, atol=1e-12)
    # a sine inside the band never moves the valve
    small = 50.0 + 0.4 * np.sin(np.linspace(0.0, 6 * math.pi, 500))
    assert np.ptp(run_element(StictionSJ(1.0, 0.5, 50.0), small)) == 0.0


def test_stiction_on_sine_is_stick_slip():
    """A slow sine command: the position is a staircase of holds and jumps of size J."""
    s, j = 3.0, 2.0
    u = 50.0 + 6.0 * np.sin(np.linspace(0.0, 4 * math.pi, 4000))
    x = run_element(StictionSJ(s, j, 50.0), u)
    dx = np.diff(x)
    jumps = np.abs(dx) > 0.5 * j
    assert 3 <= jumps.sum() <= 5                        # about one slip per reversal
    # each slip after a reversal jumps by J (the first one starts from the initial rest)
    assert np.all(np.abs(np.abs(dx[jumps][1:]) - j) < 0.05)
    assert np.all((x >= 0.0) & (x <= 100.0))


# --- deadband, positioner lag, resolution ----------------------------------------------------

def test_backlash_holds_until_the_input_crosses_the_gap():
    u = ramp((0.1, 50), (-0.1, 50))
    x = run_element(Backlash(2.0, 50.0), u)
    assert np.allclose(u[20:50] - x[20:50], 1.0)
    held = np.flatnonzero(x[50:] != x[50])[0]
    assert u[50] - u[50 + held] == pytest.approx(2.0, abs=0.11)


def test_positioner_lag_step_response_is_the_interval_mean_of_a_first_order_lag():
    tau, dt = 8.0, 1.0
    lag = PositionerLag(tau, dt, 0.0)
    got = np.array([lag.step(1.0) for _ in range(40)])
    k = np.arange(40)
    # mean of 1 - exp(-t/tau) over [k, k+1]
    want = 1.0 - tau / dt * (np.exp(-k * dt / tau) - np.exp(-(k + 1) * dt / tau))
    assert np.allclose(got, want, rtol=0, atol=1e-12)
    assert lag.y == pytest.approx(1.0 - math.exp(-40 * dt / tau))


def test_resolution_quantises_the_position():
    assert quantise(12.34, 0.5) == 12.5 and quantise(12.2, 0.5) == 12.0
    assert quantise(12.34, 0.0) == 12.34
    mech = ValveMechanics(ActuatorSpec(resolution_pct=0.5), U_MAX, 1.0, 2.0)
    for u in np.linspace(1.0, 3.0, 57):
        pct = mech.step(float(u)) / U_MAX * 100.0
        assert abs(pct / 0.5 - round(pct / 0.5)) < 1e-9
        assert abs(pct - u / U_MAX * 100.0) <= 0.25 + 1e-9


def test_valve_mechanics_chain_in_kg_s():
    spec = ActuatorSpec(stiction_s_pct=2.0, stiction_j_pct=1.0, lag_s=3.0)
    mech = ValveMechanics(spec, U_MAX, 1.0, 2.0)
    assert mech.position_kg_s == 2.0
    # 1 % of range = 0.08 kg/s: a command step of 0.1 kg/s (1.25 %) is below S after reversal
    for _ in range(30):
        mech.step(2.0 - 0.1)
    assert mech.position_kg_s == 2.0
    for _ in range(30):
        mech.step(2.0 + 0.3)                    # 3.75 % opening beyond J: slips and follows
    assert mech.position_kg_s == pytest.approx(2.3 - 0.5 * 0.08, abs=1e-3)


# --- thermowell ------------------------------------------------------------------------------

def test_thermowell_lag_is_exact_on_a_ramp_and_quantises():
    tau = 20.0
    tw = Thermowell(tau, 0.0, 1.0, 0.0)
    for k in range(200):
        tw.step(float(k), float(k + 1))
    t = 200.0
    assert tw.y == pytest.approx(t - tau * (1.0 - math.exp(-t / tau)), abs=1e-9)
    tw = Thermowell(0.0, 0.25, 1.0, 540.13)
    assert tw.reading_c == 540.25
    tw.step(540.13, 540.3)
    assert tw.reading_c == 540.25


# --- lumped superheater ----------------------------------------------------------------------

@pytest.mark.parametrize("lumps", [1, 4, 10])
def test_lumped_steady_state_is_the_two_state_one(lumps):
    d = CFG.nominal
    ss = steady_state(CFG.params, d, CFG.setpoint_c, CFG.valve)
    lm = LumpedSuperheater(CFG.params, CFG.lumped, d, lumps, CFG.source)
    y = lm.steady(ss.x2_c, d)
    assert lm.x1_c(y) == pytest.approx(ss.x1_c, abs=1e-9)
    assert np.max(np.abs(lm.rates(y, ss.u_eff_kg_s, d))) < 1e-9
    y2 = lm.step(y, ss.u_eff_kg_s, d, d, 1.0, 10)
    assert np.max(np.abs(y2 - y)) < 1e-9


def _spray_step(lumps: int | None, du: float = 0.2, t_end: int = 2000) -> np.ndarray:
    """x1 after a spray step at nominal load: lumped (lumps cells) or eq. 2 (None)."""
    from hrsg_plant_sim.plant import integrate_interval

    d = CFG.nominal
    ss = steady_state(CFG.params, d, CFG.setpoint_c, CFG.valve)
    u = ss.u_eff_kg_s + du
    out = [ss.x1_c]
    if lumps is None:
        x1, x2 = ss.x1_c, ss.x2_c
        for _ in range(t_end):
            x1, x2 = integrate_interval(CFG.params, x1, x2, u, d, d, 1.0, 10)
            out.append(x1)
    else:
        lm = LumpedSuperheater(CFG.params, CFG.lumped, d, lumps, CFG.source)
        y = lm.steady(ss.x2_c, d)
        for _ in range(t_end):
            y = lm.step(y, u, d, d, 1.0, 10)
            out.append(lm.x1_c(y))
    return np.array(out)


def _area_s(x: np.ndarray) -> float:
    """Area above the normalised step response (sum of time constants / mean delay), s."""
    r = (x - x[0]) / (x[-1] - x[0])
    return float(np.sum(1.0 - 0.5 * (r[1:] + r[:-1])))


@pytest.mark.parametrize("lumps", [4, 8])
def test_lumped_matches_gain_and_time_constants_of_the_two_state_model(lumps):
    two = _spray_step(None)
    lum = _spray_step(lumps)
    assert lum[-1] - lum[0] == pytest.approx(two[-1] - two[0], rel=1e-3)      # same gain
    t1 = 1.0 / (CFG.params.K2 * CFG.nominal.d7)
    ss = steady_state(CFG.params, CFG.nominal, CFG.setpoint_c, CFG.valve)
    t2 = 1.0 / (CFG.params.K3 * (CFG.nominal.d2 + ss.u_eff_kg_s + 0.2))
    assert _area_s(two) == pytest.approx(t1 + t2, rel=0.01)
    assert _area_s(lum) == pytest.approx(t1 + t2, rel=0.02)                    # same T1 + T2
    # distributed: slower start (an apparent dead time), the same 63 % time within 20 %
    r_two, r_lum = (two - two[0]) / (two[-1] - two[0]), (lum - lum[0]) / (lum[-1] - lum[0])
    assert r_lum[15] < 0.5 * r_two[15]
    t63_two, t63_lum = np.argmax(r_two > 0.632), np.argmax(r_lum > 0.632)
    assert abs(t63_lum - t63_two) < 0.2 * t63_two


def test_lumped_substeps_keep_rk4_stable_for_many_cells():
    d = CFG.nominal
    lm = LumpedSuperheater(CFG.params, CFG.lumped, d, 50, CFG.source)
    n = lm.substeps(1.0, 1, d, 2.0)
    assert n > 1 and n * 2.0 >= lm.max_rate_per_s(d, 2.0)
    ss = steady_state(CFG.params, d, CFG.setpoint_c, CFG.valve)
    y0 = lm.steady(ss.x2_c, d)
    y1, y10 = y0, y0
    for _ in range(300):
        y1 = lm.step(y1, 2.3, d, d, 1.0, 1)           # base 1: the rate bound decides
        y10 = lm.step(y10, 2.3, d, d, 1.0, 10)
    assert np.all(np.isfinite(y1)) and np.max(np.abs(y1 - y10)) < 1e-3


def test_lumped_needs_the_plant_file_section(tmp_path):
    raw = yaml.safe_load(Path(CFG.source).read_text())
    del raw["lumped"]
    p = tmp_path / "plant.yaml"
    p.write_text(yaml.safe_dump(raw))
    cfg = load_model_config(p)
    assert cfg.lumped is None
    sc = load_scenario("short_test", ["plant.model=lumped", "plant.lumps=4"])
    with pytest.raises(ConfigError) as exc:
        Plant(sc, cfg)
    assert exc.value.key == "lumped" and str(p) in str(exc.value)
    raw = yaml.safe_load(Path(CFG.source).read_text())
    raw["lumped"]["steam_mass_kg"] = 6000.0
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="1/K2"):
        Plant(sc, load_model_config(p))
    raw["lumped"]["flow_exponent"] = 3.0
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError) as exc:
        load_model_config(p)
    assert exc.value.key == "lumped.flow_exponent"


# --- in the plant ----------------------------------------------------------------------------

def _trajectory(overrides: list[str], u_of_k=None, n: int = 300):
    sc = load_scenario("healthy", ["duration_s=400", *overrides])
    plant = Plant(sc, CFG)
    rows = []
    for k in range(n):
        meas, truth = plant.measure()
        rows.append((meas.x1_c, meas.valve_pos_kg_s, truth.x1_c, truth.x2_c, truth.u_eff_kg_s,
                     meas.u_cmd_kg_s, plant.valve_position_kg_s))
        u = 2.0 + 0.3 * math.sin(k / 20.0) if u_of_k is None else u_of_k(k)
        plant.apply(u)
    return np.array(rows)


def test_default_keys_are_bit_identical_to_no_keys():
    ideal = ["actuator.stiction_s_pct=0", "actuator.lag_s=0", "sensor.x1_lag_s=0",
             "plant.model=two_state", "plant.transport_delay_s=0"]
    a, b = _trajectory([]), _trajectory(ideal)
    assert np.array_equal(a, b)


def test_stiction_in_the_plant_reports_the_position_it_applies():
    def dithered(k):              # a slow sine with a +-0.02 kg/s dither (noise-driven moves)
        return 2.0 + 0.3 * math.sin(k / 20.0) + 0.02 * (-1) ** k
    sc_over = ["actuator.stiction_s_pct=3", "actuator.stiction_j_pct=1", "noise.x1_c=0"]
    tr = _trajectory(sc_over, dithered)
    ideal = _trajectory(["noise.x1_c=0"], dithered)
    pos = tr[:, 6]
    # the truth's effective spray is the spray through the valve's own position (phi = 0 here)
    assert np.allclose(tr[1:, 4], [valve_spray_kg_s(p, 0.0, 0.0, U_MAX) for p in pos[1:]])
    # measured valve position = that spray + transmitter noise (std 0.04 kg/s)
    assert np.std(tr[1:, 1] - tr[1:, 4]) < 0.06
    # the valve sticks: far fewer moves than the command, and the plant differs from ideal
    moves = np.count_nonzero(np.diff(pos) != 0.0)
    assert moves < 0.5 * np.count_nonzero(np.diff(tr[:, 5]) != 0.0)
    assert np.max(np.abs(tr[:, 2] - ideal[:, 2])) > 0.05


def test_thermowell_lags_the_measurement_not_the_truth():
    tr = _trajectory(["sensor.x1_lag_s=30", "noise.x1_c=0"])
    ideal = _trajectory(["noise.x1_c=0"])
    assert np.array_equal(tr[:, 2], ideal[:, 2])                    # the plant is untouched
    assert np.ptp(tr[100:, 0]) < 0.8 * np.ptp(ideal[100:, 2])       # the reading is smoothed


def test_transport_delay_shifts_the_attemperator_response():
    def u_of_k(k):
        return 2.0 if k < 50 else 2.4
    over = ["disturbances={}", "noise.x1_c=0"]
    base = _trajectory(over, u_of_k)
    late = _trajectory([*over, "plant.transport_delay_s=5"], u_of_k)
    assert np.array_equal(base[:, 4], late[:, 4])                   # spray at the valve: same
    assert np.allclose(late[60:250, 3], base[55:245, 3], atol=1e-9)  # x2 five samples later
    half = _trajectory([*over, "plant.transport_delay_s=2.5"], u_of_k)
    assert np.all(half[60:250, 3] >= base[60:250, 3] - 1e-9)     # between no delay and 5 s
    assert np.all(half[60:250, 3] <= late[60:250, 3] + 1e-9)


def test_lumped_plant_starts_steady_and_is_slower_to_respond():
    def u_of_k(k):
        return 2.0 if k < 50 else 2.4
    over = ["disturbances={}", "noise.x1_c=0"]
    base = _trajectory(over, u_of_k)
    lum = _trajectory([*over, "plant.model=lumped", "plant.lumps=6"], u_of_k)
    assert np.max(np.abs(lum[:50, 2] - base[:50, 2])) < 1e-6          # same steady start
    assert abs(lum[65, 2] - lum[50, 2]) < 0.5 * abs(base[65, 2] - base[50, 2])


# --- scenario keys ---------------------------------------------------------------------------

@pytest.mark.parametrize("override, key, words", [
    ("actuator.stiction_s_pct=30", "actuator.stiction_s_pct", "[0.0, 25.0]"),
    ("actuator.stiction_j_pct=-1", "actuator.stiction_j_pct", "[0.0, 25.0]"),
    ("actuator.stiction_j_pct=1", "actuator.stiction_j_pct", "needs stiction_s_pct > 0"),
    ("actuator.deadband_pct=true", "actuator.deadband_pct", "must be a number"),
    ("actuator.lag_s=500", "actuator.lag_s", "[0.0, 120.0]"),
    ("actuator.resolution_pct=11", "actuator.resolution_pct", "[0.0, 10.0]"),
    ("actuator.friction=1", "actuator.friction", "unknown key"),
    ("sensor.x1_lag_s=-5", "sensor.x1_lag_s", "[0.0, 600.0]"),
    ("sensor.x1_resolution_c=20", "sensor.x1_resolution_c", "[0.0, 10.0]"),
    ("sensor.x3_lag_s=1", "sensor.x3_lag_s", "unknown key"),
    ("sensor.x2_lag_s=1", "sensor.x2_lag_s", "only with sensor.x2_measured: true"),
    ("sensor.x2_measured=2", "sensor.x2_measured", "must be true or false"),
    ("sensor.x1_drift_c_per_s=2", "sensor.x1_drift_c_per_s", "[-1.0, 1.0]"),
    ("sensor.x1_drift_from_s=5", "sensor.x1_drift_from_s", "only with sensor.x1_drift_c_per_s"),
    ("sensor.x1_frozen_from_s=-1", "sensor.x1_frozen_from_s", "[0.0, 10000000.0]"),
    ("plant.model=three_state", "plant.model", "one of ['two_state', 'lumped']"),
    ("plant.lumps=4", "plant.lumps", "only with plant.model: lumped"),
    ("plant.model=lumped", "plant.lumps", "missing"),
    ("plant.transport_delay_s=700", "plant.transport_delay_s", "[0.0, 600.0]"),
    ("actuator=3", "actuator", "must be a mapping"),
])
def test_fidelity_key_errors(override, key, words):
    with pytest.raises(ConfigError) as exc:
        load_scenario("short_test", [override])
    assert exc.value.key == key, str(exc.value)
    assert words in str(exc.value) and "short_test.yaml" in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("lumps, words", [("0", "[1, 50]"), ("51", "[1, 50]"),
                                          ("2.5", "integer")])
def test_lumps_range(lumps, words):
    with pytest.raises(ConfigError) as exc:
        load_scenario("short_test", ["plant.model=lumped", f"plant.lumps={lumps}"])
    assert exc.value.key == "plant.lumps" and words in str(exc.value)


def test_keys_parse_into_the_scenario():
    sc = load_scenario("short_test", ["actuator.stiction_s_pct=2", "actuator.stiction_j_pct=0.5",
                                      "sensor.x1_lag_s=20", "plant.model=lumped",
                                      "plant.lumps=6", "plant.transport_delay_s=4"])
    assert sc.actuator == replace(ActuatorSpec(), stiction_s_pct=2.0, stiction_j_pct=0.5)
    assert sc.sensor.x1_lag_s == 20.0 and not sc.sensor.ideal
    assert (sc.plant.model, sc.plant.lumps, sc.plant.transport_delay_s) == ("lumped", 6, 4.0)
    default = load_scenario("short_test")
    assert default.actuator.ideal and default.sensor.ideal and default.plant.ideal


# --- the commands: every entry point refuses a bad key in one line, exit 2 --------------------

@pytest.mark.parametrize("argv", [
    ["sim", "--scenario", "short_test", "--controller", "pid", "--set", "actuator.lag_s=-1"],
    ["run", "--scenario", "short_test", "--controller", "pid", "--set", "actuator.lag_s=-1"],
    ["dcs-sim", "--scenario", "short_test", "--insecure", "--set", "actuator.lag_s=-1"],
], ids=["sim", "run", "dcs-sim"])
def test_commands_refuse_a_bad_fidelity_key(argv, tmp_path, capsys):
    from hrsg_bringup import cli

    if argv[0] != "dcs-sim":
        argv = [*argv, "--out", str(tmp_path / "out")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "actuator.lag_s" in err and "[0.0, 120.0]" in err
    assert not (tmp_path / "out").exists()


def test_sweep_spec_checks_fidelity_variables_at_their_extremes(tmp_path):
    from hrsg_sweep.spec import load_sweep_spec, validate_runs

    spec = yaml.safe_load(Path(CFG.source).with_name("sweeps").joinpath("fidelity.yaml")
                          .read_text())
    spec["variables"]["stiction_s"] = {"grid": [1.0, 30.0]}
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(spec))
    with pytest.raises(ConfigError) as exc:
        validate_runs(load_sweep_spec(p))
    assert "actuator.stiction_s_pct" in str(exc.value) and "[0.0, 25.0]" in str(exc.value)


def test_shipped_fidelity_sweep_expands_with_the_keys():
    from hrsg_sweep.spec import load_sweep_spec, validate_runs

    spec = load_sweep_spec(Path(CFG.source).with_name("sweeps") / "fidelity.yaml")
    validate_runs(spec)
    assert [v.name for v in spec.variants] == ["smc", "pi-ff", "pid"]


def test_virtual_dcs_runs_the_fidelity_plant():
    from hrsg_virtual_dcs.dcs import VirtualDcs

    sc = load_scenario("realistic_healthy_s4_tw30_n8", ["duration_s=120", "warmup_s=10"])
    dcs = VirtualDcs(sc)
    while not dcs.done:
        meas, truth = dcs.step()
        pos = dcs.plant.valve_position_kg_s
        assert truth.u_eff_kg_s == valve_spray_kg_s(pos, truth.phi, truth.leak_frac, U_MAX)
    out = np.asarray(dcs.record.out_kg_s)
    assert np.count_nonzero(np.diff(out)) > 0 and dcs.summary()["synthetic"] is True


def test_shipped_realistic_family_spans_the_issue_ranges():
    from hrsg_plant_sim.scenario import list_scenarios

    family = [n for n in list_scenarios() if n.startswith("realistic_")]
    assert len(family) >= 5
    faults = set()
    for name in family:
        sc = load_scenario(name)
        head = Path(sc.source).read_text().split("name:")[0]
        assert head.startswith("#") and "SYNTHETIC" in head
        assert 1.0 <= sc.actuator.stiction_s_pct <= 4.0 and sc.actuator.stiction_j_pct > 0.0
        assert 10.0 <= sc.sensor.x1_lag_s <= 30.0
        assert sc.plant.model == "lumped" and sc.plant.lumps >= 4
        faults.add(sc.phi.max() > 0.0)
        plant = Plant(sc, CFG)
        assert not plant.initial_state().saturated
    assert faults == {True, False}                      # with and without the valve faults
    s = [load_scenario(n).actuator.stiction_s_pct for n in family]
    lag = [load_scenario(n).sensor.x1_lag_s for n in family]
    assert min(s) == 1.0 and max(s) == 4.0 and min(lag) == 10.0 and max(lag) == 30.0


@pytest.mark.parametrize("s_pct,j_pct", [(1.0, 0.5), (4.0, 2.0), (2.0, 2.0), (0.5, 1.0)])
def test_scalar_stiction_model_is_the_batch_one_bit_for_bit(s_pct: float, j_pct: float) -> None:
    rng = np.random.default_rng(3)
    u = np.clip(50.0 + np.cumsum(rng.normal(0.0, 0.4, 5000)), -5.0, 105.0)   # reaches the stops
    one, batch = StictionSJ(s_pct, j_pct, 50.0), StictionSJBatch([s_pct, 1.0], [j_pct, 0.5], 50.0)
    got = [(one.step(float(v)), float(batch.step(float(v))[0])) for v in u]
    assert all(a == b for a, b in got)
