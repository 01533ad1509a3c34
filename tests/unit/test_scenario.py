"""Scenario schema, loader, validation, --set overrides and PWL profiles."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from hrsg_core.config import ConfigError
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import (
    DEFAULT_SCENARIO,
    Profile,
    list_scenarios,
    load_scenario,
    resolve_scenario,
)

CFG = load_model_config()
SHIPPED = ["healthy", "abrupt_571", "pareh_sar_valve_degradation_1h", "load_inlet_steps_phi04",
           "leak_15_shutdown", "mismatch_2pct", "short_test"]

BASE = {
    "name": "t", "duration_s": 100, "dt_s": 1.0, "warmup_s": 10, "seed": 3, "setpoint_c": 540.0,
    "fault": {"phi": [[0, 0.0], [50, 0.0], [50, 0.5]], "leak": [[0, 0.0]]},
    "noise": {"x1_c": 0.1},
}


def write(tmp_path: Path, data=None, text: str | None = None, name: str = "sc.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text if text is not None else yaml.safe_dump(data if data is not None else BASE))
    return p


def err(tmp_path, data=None, overrides=None, text=None) -> ConfigError:
    p = write(tmp_path, data, text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p, overrides)
    assert str(p) in str(exc.value), "error must name the file"
    return exc.value


def with_(**changes):
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    d.update(changes)
    return d


# --- PWL profiles ---------------------------------------------------------------------------

def test_profile_linear_and_held_outside():
    p = Profile((10.0, 20.0), (1.0, 3.0))
    assert p.at(0.0) == 1.0 and p.at(10.0) == 1.0
    assert p.at(15.0) == pytest.approx(2.0)
    assert p.at(20.0) == 3.0 and p.at(1e6) == 3.0
    assert p.slope_at(15.0) == pytest.approx(0.2)
    assert p.slope_at(5.0) == 0.0 and p.slope_at(20.0) == 0.0


def test_profile_jump_is_right_continuous():
    p = Profile((0.0, 100.0, 100.0, 200.0), (0.0, 0.0, 0.5, 0.7))
    assert p.at(99.999) == 0.0
    assert p.at(100.0) == 0.5                       # the later point's value at the jump
    assert p.at(150.0) == pytest.approx(0.6)
    assert p.slope_at(100.0) == pytest.approx(0.002)
    assert p.sample(np.array([99.0, 100.0, 150.0, 300.0])).tolist() == pytest.approx(
        [0.0, 0.5, 0.6, 0.7])


def test_profile_jump_listing_with_threshold():
    p = Profile((0.0, 100.0, 100.0, 200.0, 200.0, 300.0, 300.0),
                (0.0, 0.0, 0.04, 0.04, 0.6, 0.6, 0.0))
    assert [(j.t_s, j.before, j.after) for j in p.jumps()] == [
        (100.0, 0.0, 0.04), (200.0, 0.04, 0.6), (300.0, 0.6, 0.0)]
    assert [j.t_s for j in p.jumps(0.05)] == [200.0, 300.0]
    assert Profile((0.0, 10.0), (0.0, 1.0)).jumps() == []     # a steep ramp is not a jump


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1000), st.floats(-5, 5)), min_size=1, max_size=8),
       st.lists(st.floats(-10, 1100), min_size=1, max_size=20))
def test_profile_sample_matches_at(points, ts):
    points = sorted(points, key=lambda p: p[0])
    # at most two points per time
    pts = [pt for i,
           pt in enumerate(points) if i < 2 or not (pt[0] == points[i - 1][0] == points[i - 2][0])]
    p = Profile(tuple(t for t, _ in pts), tuple(v for _, v in pts))
    vec = p.sample(np.array(ts))
    for t, v in zip(ts, vec):
        assert v == pytest.approx(p.at(t), abs=1e-9)
        assert p.min() - 1e-9 <= v <= p.max() + 1e-9


# --- loading --------------------------------------------------------------------------------

def test_minimal_scenario_and_defaults(tmp_path):
    s = load_scenario(write(tmp_path))
    assert s.n_samples == 100 and s.dt_s == 1.0 and s.converge_window_s == 300.0
    assert s.warmup_s == 10.0 and s.seed == 3
    assert s.setpoint_at(33.0) == 540.0
    assert dict(s.plant_mismatch) == {"K1": 1.0, "K2": 1.0, "K3": 1.0}
    assert s.initial is None and not s.drift.active
    assert [j.t_s for j in s.phi_jumps()] == [50.0]
    d = s.disturbances_at(10.0, CFG.nominal)
    assert d == CFG.nominal                                # no disturbances given: nominal
    assert s.source == str(tmp_path / "sc.yaml")


def test_disturbance_specs_and_derived_d6(tmp_path):
    data = with_(disturbances={
        "d1": {"scale": [[0, 1.0], [10, 1.0], [20, 1.1]]},
        "d4": {"offset": [[0, 0.0], [40, 0.0], [60, 4.0]]},
        "d2": {"value": 55.0},
        "d5": {"scale": 1.0, "offset": 5.0},
    })
    s = load_scenario(write(tmp_path, data))
    d = s.disturbances_at(50.0, CFG.nominal)
    assert d.d1 == pytest.approx(11.0) and d.d2 == 55.0 and d.d5 == pytest.approx(175.0)
    assert d.d4 == pytest.approx(507.0)
    assert d.d6 == pytest.approx(0.2)                       # slope of d4: 4 degC / 20 s
    assert s.disturbances_at(70.0, CFG.nominal).d6 == 0.0
    assert d.d7 == CFG.nominal.d7                           # d7 stays nominal by default


def test_explicit_d6_wins(tmp_path):
    data = with_(disturbances={"d4": {"offset": [[0, 0.0], [100, 10.0]]}, "d6": {"value": 0.0}})
    assert load_scenario(write(tmp_path, data)).disturbances_at(50.0, CFG.nominal).d6 == 0.0


def test_overrides(tmp_path):
    p = write(tmp_path)
    s = load_scenario(p, ["noise.x1_c=0.2", "fault.phi=[[0,0.3]]", "plant_mismatch.K1=1.02",
                          "disturbances.drift.d4_c=0.5", "setpoint_c=[[0, 540], [50, 545]]"])
    assert s.noise_x1_c == 0.2 and s.phi.at(99.0) == 0.3
    assert s.plant_mismatch["K1"] == 1.02 and s.drift.d4_c == 0.5
    assert s.setpoint_at(25.0) == pytest.approx(542.5)
    assert s.overrides[0] == "noise.x1_c=0.2"
    assert load_scenario(p).noise_x1_c == 0.1                 # file untouched


# --- validation errors: each names file, key and (where there is one) the allowed range -------

@pytest.mark.parametrize("data, key, words", [
    (with_(bogus=1), "bogus", "unknown key"),
    (with_(noise={"x1_c": 0.1, "x3_c": 0.1}), "noise.x3_c", "unknown key"),
    (with_(noise={"x2_c": 11.0}), "noise.x2_c", "[0.0, 10.0]"),
    (with_(sensor={"x2_measured": "yes"}), "sensor.x2_measured", "true or false"),
    (with_(sensor={"x2_lag_s": 5.0}), "sensor.x2_lag_s", "only with sensor.x2_measured"),
    (with_(disturbances={"d8": {"value": 1.0}}), "disturbances.d8", "unknown key"),
    (with_(disturbances={"d1": {"factor": 1.0}}), "disturbances.d1.factor", "unknown key"),
    (with_(fault={"phi": [[0, 0.0], [10, 1.2]]}), "fault.phi[1].value", "[0.0, 1.0]"),
    (with_(fault={"leak": -0.1}), "fault.leak", "[0.0, 1.0]"),
    (with_(dt_s=0), "dt_s", "[0.5, 10.0]"),
    (with_(dt_s=20), "dt_s", "20 is outside the allowed range [0.5, 10.0]"),
    (with_(dt_s="one"), "dt_s", "must be a number"),
    (with_(duration_s=1.0), "duration_s", "must be > dt_s"),
    (with_(warmup_s=100), "warmup_s", "must be < duration_s"),
    (with_(setpoint_c=800.0), "setpoint_c", "[0.0, 700.0]"),
    (with_(initial={"x1_c": 540.0, "x2_c": -5.0}), "initial.x2_c", "[0.0, 700.0]"),
    (with_(initial={"x1_c": 540.0}), "initial.x2_c", "missing"),
    (with_(disturbances={"d2": {"value": -1.0}}), "disturbances.d2.value", "[0.0, 1000.0]"),
    (with_(disturbances={"d4": {"value": 750.0}}), "disturbances.d4.value", "[0.0, 700.0]"),
    (with_(disturbances={"d1": {"value": 1.0, "scale": 1.0}}), "disturbances.d1", "alone"),
    (with_(disturbances={"drift": {"d1_rel": 0.5}}), "disturbances.drift.d1_rel", "[0.0, 0.2]"),
    (with_(plant_mismatch={"K1": 3.0}), "plant_mismatch.K1", "[0.5, 2.0]"),
    (with_(plant_mismatch={"K1": True}), "plant_mismatch.K1", "must be a number"),
    (with_(fault={"phi": [[0, 0.0], [50, 0.2], [40, 0.3]]}), "fault.phi[2]", "non-decreasing"),
    (with_(fault={"phi": [[10, 0.0], [10, 0.2], [10, 0.3]]}), "fault.phi[2]", "more than two"),
    (with_(fault={"phi": [[0, 0.0, 1.0]]}), "fault.phi[0]", "pair"),
    (with_(fault={"phi": "high"}), "fault.phi", "[0.0, 1.0]"),
    (with_(fault={"phi": []}), "fault.phi", "non-empty"),
    (with_(seed=1.5), "seed", "integer"),
    (with_(name=""), "name", "string"),
    ({k: v for k, v in BASE.items() if k != "setpoint_c"}, "setpoint_c", "missing"),
])
def test_validation_errors(tmp_path, data, key, words):
    e = err(tmp_path, data)
    assert e.key == key, str(e)
    assert words in str(e)


def test_missing_file_names_file(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert str(p) in str(exc.value) and "not found" in str(exc.value)


def test_unknown_scenario_name_lists_shipped():
    with pytest.raises(ConfigError) as exc:
        resolve_scenario("no_such_scenario")
    assert "no_such_scenario" in str(exc.value) and "healthy" in str(exc.value)


def test_invalid_yaml_names_file(tmp_path):
    e = err(tmp_path, text="name: [unclosed\nduration_s: 10\n")
    assert e.key == "(file)" and "invalid YAML" in str(e)
    e = err(tmp_path, text="- just\n- a list\n")
    assert "mapping" in str(e)


@pytest.mark.parametrize("override, key, words", [
    ("noise.x1_c", "--set noise.x1_c", "key=value"),
    ("noise.x1_c=[unclosed", "noise.x1_c", "not valid YAML"),
    ("noise.x1_c=", "noise.x1_c", "missing"),
    ("noise.x1_c=-1", "noise.x1_c", "[0.0, 10.0]"),
    ("fault.phi=[[0, 2]]", "fault.phi[0].value", "[0.0, 1.0]"),
    ("fault.phi.x=1", "fault.phi", "not a mapping"),
    ("nosuch.key=1", "nosuch", "unknown key"),
    ("bad key=1", "--set bad key=1", "invalid key"),
])
def test_bad_overrides(tmp_path, override, key, words):
    e = err(tmp_path, overrides=[override])
    assert e.key == key, str(e)
    assert words in str(e)


def test_check_against_nominal_names_key(tmp_path):
    s = load_scenario(write(tmp_path, with_(disturbances={"d2": {"offset": [[0, 0.0], [50,
                                                                                       -70.0]]}})))
    with pytest.raises(ConfigError) as exc:
        s.check_against(CFG)
    assert exc.value.key == "disturbances.d2" and "[0.1, 1000.0]" in str(exc.value)


# --- shipped scenarios ----------------------------------------------------------------------

def test_resolve_by_name():
    p = resolve_scenario("healthy")
    assert p.name == "healthy.yaml" and p.parent.name == "scenarios" and p.is_file()
    assert resolve_scenario(p) == p


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_are_labelled(name):
    assert name in list_scenarios()
    s = load_scenario(name)
    assert s.name == name
    s.check_against(CFG)
    text = Path(s.source).read_text()
    assert text.startswith("#") and "SYNTHETIC" in text.split("\n\n")[0].split("name:")[0]
    assert 1800 <= s.duration_s <= 3600 or name == "short_test"


def test_default_and_fault_shapes():
    assert DEFAULT_SCENARIO in list_scenarios()
    deg = load_scenario(DEFAULT_SCENARIO)
    assert deg.duration_s == 3600 and deg.phi_jumps() == []
    assert deg.phi.at(600) == 0.0 and deg.phi.at(3600) == pytest.approx(0.6)
    ab = load_scenario("abrupt_571")
    [j] = ab.phi_jumps()
    assert j.t_s == 900.0 and j.after == pytest.approx(0.571)
    assert load_scenario("healthy").phi.max() == 0.0
    assert load_scenario("leak_15_shutdown").leak.max() == pytest.approx(0.15)
    assert load_scenario("mismatch_2pct").plant_mismatch["K1"] == pytest.approx(1.02)
    assert load_scenario("load_inlet_steps_phi04").phi.min() == pytest.approx(0.4)
    short = load_scenario("short_test")
    assert short.duration_s == 400 and short.warmup_s == 50 and len(short.phi_jumps()) == 1


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_breakpoints_on_sample_grid(name):
    """So the plant's interval slope of d4 equals the profile's d6 (scenario.py docstring)."""
    s = load_scenario(name)
    profiles = [s.setpoint, s.phi, s.leak] + [p for spec in s.disturbances.values()
                                              for p in (spec.value, spec.scale, spec.offset) if p]
    for p in profiles:
        for t in p.times_s:
            assert abs(t / s.dt_s - round(t / s.dt_s)) < 1e-9


def test_jump_is_a_tuple_for_the_metrics():
    [j] = load_scenario("abrupt_571").phi_jumps()
    t, before, after = j
    assert (t, before, after) == (900.0, 0.0, 0.571) and j.size == pytest.approx(0.571)


def test_duplicated_key_is_refused_with_its_line(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("name: t\nduration_s: 100\ndt_s: 1.0\nsetpoint_c: 540.0\nnoise:\n  x1_c: 0.1\n"
                 "  x1_c: 0.3\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert exc.value.key == "x1_c" and str(p) in str(exc.value)
    assert "given twice" in str(exc.value) and "line 7" in str(exc.value)


def test_directory_as_scenario_says_directory(tmp_path):
    with pytest.raises(ConfigError) as exc:
        load_scenario(tmp_path)
    assert "is a directory" in str(exc.value) and "expected a scenario YAML file" in str(exc.value)
    assert "not found" not in str(exc.value)


def test_sampled_profile_equals_the_plants_setpoint_bit_for_bit():
    """SampledProfile (the diagnosis node's setpoint) = Plant.setpoint_at, across its blocks."""
    from hrsg_plant_sim.model import load_model_config
    from hrsg_plant_sim.plant import Plant
    from hrsg_plant_sim.scenario import SampledProfile

    sc = load_scenario(resolve_scenario("short_test"),
                       ["duration_s=300", "setpoint_c=[[0,540],[37.3,541.7],[100,541.7],"
                        "[100,539.1],[250,540.3]]"])
    plant = Plant(sc, load_model_config())
    sampled = SampledProfile(sc.setpoint, sc.dt_s, block=7)
    ks = list(range(sc.n_samples)) + [5, 299, 0]          # forwards, then back
    assert [sampled.at_sample(k) for k in ks] == [plant.setpoint_at(k) for k in ks]
    assert len({plant.setpoint_at(k) for k in range(sc.n_samples)}) > 100   # ramps were hit
