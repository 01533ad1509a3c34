"""Property tests: hostile inputs never produce an unsafe command, and never crash a loader.

* Arbitrary measurement values (NaN, +-inf, huge, negative, subnormal) and arbitrary sample
  indices, state and fault estimates through MeasurementValidator + SafeController, with a
  simple inner controller and with the real controllers of hrsg_controller.factory: the command
  is always finite, within [0, u_max], moves at most rate_limit * dt per sample, and nothing
  raises.
* Arbitrary scenario YAML text, byte strings, mappings and mutated valid scenarios into
  hrsg_plant_sim.scenario.load_scenario (and --set style overrides): the only exception ever
  raised is ConfigError.
"""
from __future__ import annotations

import dataclasses
import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from hrsg_controller.safety import SafeController, load_controller_safety_config
from hrsg_core.config import ConfigError
from hrsg_core.paths import config_path
from hrsg_core.signals import Disturbances, FaultEstimate, Measurement, StateEstimate, ValveCommand
from hrsg_core.validation import MeasurementValidator, load_validation_config
from hrsg_plant_sim.model import load_model_config
from hrsg_plant_sim.scenario import load_scenario

MODEL = load_model_config()
U_MAX = MODEL.valve.u_max_kg_s
RATE = MODEL.valve.rate_limit_kg_s2
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FUZZ_LOOP = settings(FUZZ, max_examples=50)
# no shrinking for the loaders: a failing YAML example is readable as found, and shrinking it
# costs minutes of the shared CPU
FUZZ_LOADER = settings(FUZZ, max_examples=80,
                       phases=[Phase.explicit, Phase.reuse, Phase.generate])
SAFETY_CFG = load_controller_safety_config()
VALIDATION_CFG = load_validation_config("hrsg_observer", u_max_kg_s=U_MAX)

hostile = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e308, -1e308, 540.0, 2.0, 1.0, 62.0]),
    st.floats(min_value=-1e3, max_value=1e3),
)
plausible = {"x1": st.floats(400.0, 650.0), "u": st.floats(0.0, U_MAX), "dt": st.just(1.0)}


@st.composite
def measurements(draw, k: int, t_s: float) -> Measurement:
    """Mostly plausible samples, each field hostile with some probability; index may misbehave."""
    def f(good: st.SearchStrategy) -> float:
        return draw(st.one_of(good, hostile) if draw(st.integers(0, 3)) == 0 else good)

    nominal = MODEL.nominal
    d = Disturbances(*(f(st.just(v)) for v in nominal.as_tuple()))
    index = draw(st.sampled_from([k, k, k, k, k - 1, k + 3, -1, 0]))
    return Measurement(sample_index=index, t_s=f(st.just(t_s)), dt_s=f(plausible["dt"]),
                       x1_c=f(plausible["x1"]), d=d, u_cmd_kg_s=f(plausible["u"]),
                       valve_pos_kg_s=f(plausible["u"]), valve_pos_valid=draw(st.booleans()))


@st.composite
def estimates(draw, k: int) -> StateEstimate | None:
    if draw(st.integers(0, 5)) == 0:
        return None
    return StateEstimate(sample_index=draw(st.sampled_from([k, k, k, k - 1])),
                         x1_hat_c=draw(st.one_of(st.floats(500, 560), hostile)),
                         x2_hat_c=draw(st.one_of(st.floats(450, 520), hostile)),
                         e1_c=draw(st.one_of(st.floats(-2, 2), hostile)), phi_hat_used=0.0,
                         valid=draw(st.booleans()))


@st.composite
def faults(draw, k: int) -> FaultEstimate | None:
    if draw(st.integers(0, 5)) == 0:
        return None
    return FaultEstimate(sample_index=draw(st.sampled_from([k, k, k - 1, k - 10, k + 1])),
                         phi_hat=draw(st.one_of(st.floats(0, 1), hostile)),
                         confidence=draw(st.one_of(st.floats(0, 1), hostile)),
                         learning_active=draw(st.booleans()), loss=draw(hostile),
                         excitation_kg_s=draw(hostile), status=draw(st.integers(0, 3)))


class SimpleInner:
    """Stand-in inner controller that passes hostile values straight through."""

    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        v = (meas.x1_c - x1_ref_c) * 3.0
        u = v / (1.0 - phi_hat + 1e-6)
        return ValveCommand(meas.sample_index, u, v, phi_hat, "smc", False)

    def reset(self) -> None:
        pass


class SimplePI:
    def __init__(self) -> None:
        self.i = 0.0


    def step(self, meas, est, phi_hat, x1_ref_c) -> ValveCommand:
        self.i += 0.05 * (meas.x1_c - x1_ref_c) * meas.dt_s
        return ValveCommand(meas.sample_index, self.i, self.i, 0.0, "pi", False)

    def reset(self, u_init_kg_s: float | None = None) -> None:
        self.i = 0.0 if u_init_kg_s is None else u_init_kg_s


def _real_controller_pairs() -> list[tuple[str, Callable[[], Any], Callable[[], Any]]]:
    """(name, inner factory, fallback PI factory) from hrsg_controller.factory and nodes.yaml."""
    from hrsg_controller.factory import make_controller
    from hrsg_core.params import load_ros_parameters

    params = load_ros_parameters("hrsg_controller", config_path("nodes.yaml"))
    out = []
    for formulation in ("default", "paper"):
        for name in ("smc", "pid"):
            out.append((f"{name}-{formulation}",
                        lambda n=name, f=formulation: make_controller(n, f, params, MODEL),
                        lambda f=formulation: make_controller("pi", f, params, MODEL)))
    return out


INNER_VARIANTS: list[tuple[str, Callable[[], Any], Callable[[], Any]]] = [
    ("simple", SimpleInner, SimplePI)] + _real_controller_pairs()


@pytest.mark.parametrize("name,inner,fallback", INNER_VARIANTS, ids=[v[0] for v in INNER_VARIANTS])
@FUZZ_LOOP
@given(data=st.data())
def test_safe_controller_output_is_always_safe(name, inner, fallback, data) -> None:
    cfg = SAFETY_CFG
    action = data.draw(st.sampled_from(["fallback-pi", "hold", "fixed"]))
    cfg = dataclasses.replace(cfg, safety=dataclasses.replace(
        cfg.safety, safe_action=action, recovery_samples=2, hold_timeout_s=5.0))
    sc = SafeController(inner(), cfg, U_MAX, RATE, fallback)
    prev: float | None = None
    n = data.draw(st.integers(1, 20))
    now = 0.0
    for k in range(n):
        now += data.draw(st.sampled_from([1.0, 1.0, 0.0, 3.0, 50.0]))
        meas = data.draw(measurements(k, float(k)))
        ref = data.draw(st.one_of(st.just(540.0), hostile))
        if data.draw(st.integers(0, 9)) == 0:
            cmd = sc.tick(now)
            if cmd is None:
                continue
            dt_allowed = max(1.0, now)
        else:
            cmd = sc.step(meas, data.draw(estimates(k)), data.draw(faults(k)), ref, now_s=now)
            dt_allowed = None
        assert isinstance(cmd, ValveCommand)
        assert math.isfinite(cmd.u_kg_s) and 0.0 <= cmd.u_kg_s <= U_MAX, cmd
        assert math.isfinite(cmd.phi_hat_used) and math.isfinite(cmd.v_unclamped_kg_s)
        if prev is not None and dt_allowed is None:
            # the per-sample limit uses the sample's dt when valid, else the last valid one;
            # sample dt is at most validation.dt_max_s
            assert abs(cmd.u_kg_s - prev) <= RATE * cfg.validation.dt_max_s + 1e-9
        prev = cmd.u_kg_s


@FUZZ_LOOP
@given(data=st.data())
def test_rate_limit_holds_on_a_regular_clock(data) -> None:
    """With a well-formed time base (dt = 1 s) and hostile values, |du| <= rate * dt exactly."""
    cfg = SAFETY_CFG
    sc = SafeController(SimpleInner(), cfg, U_MAX, RATE, SimplePI)
    prev = None
    for k in range(data.draw(st.integers(2, 30))):
        m = data.draw(measurements(k, float(k)))
        m = dataclasses.replace(m, sample_index=k, t_s=float(k), dt_s=1.0)
        cmd = sc.step(m, data.draw(estimates(k)), data.draw(faults(k)), 540.0, now_s=float(k))
        assert 0.0 <= cmd.u_kg_s <= U_MAX
        if prev is not None:
            assert abs(cmd.u_kg_s - prev) <= RATE * 1.0 + 1e-12
        prev = cmd.u_kg_s


@FUZZ_LOOP
@given(data=st.data())
def test_validator_never_raises_and_counts_every_sample(data) -> None:
    v = MeasurementValidator(VALIDATION_CFG)
    n = data.draw(st.integers(1, 30))
    for k in range(n):
        verdict = v.check(data.draw(measurements(k, float(k))), now_s=data.draw(hostile))
        assert verdict.ok == (verdict.code == "ok")
        v.check_age(data.draw(hostile))
        v.input_age_s(data.draw(hostile))
    c = v.counters
    assert c["accepted"] + c["rejected"] == n


# ----------------------------------------------------------------------------------------------
# Scenario loader
# ----------------------------------------------------------------------------------------------

def _load_text(payload: bytes | str, overrides: list[str] | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.yaml"
        data = payload if isinstance(payload, bytes) else payload.encode("utf-8", "surrogatepass")
        path.write_bytes(data)
        try:
            load_scenario(path, overrides)
        except ConfigError:
            pass


yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(), hostile, st.text(max_size=12),
                         st.integers(min_value=-(10 ** 400), max_value=10 ** 400))
yaml_values = st.recursive(yaml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=10), inner, max_size=4)),
    max_leaves=15)
KEYS = ["name", "duration_s", "dt_s", "warmup_s", "converge_window_s", "seed", "setpoint_c",
        "initial", "disturbances", "fault", "noise", "plant_mismatch", "bogus"]


def _valid_scenario() -> dict[str, Any]:
    return yaml.safe_load(config_path("scenarios/short_test.yaml").read_text())


HUGE_INT = 10 ** 400          # YAML reads it as an int that float() cannot convert


@pytest.mark.parametrize("key,value", [
    ("duration_s", HUGE_INT), ("dt_s", HUGE_INT), ("warmup_s", -HUGE_INT), ("seed", HUGE_INT),
    ("setpoint_c", [[HUGE_INT, 540.0]]), ("setpoint_c", [[0, HUGE_INT]]),
    ("noise", {"x1_c": HUGE_INT}), ("fault", {"phi": [[0, 0.1], [5e-324, 0.2]]}),
    ("dt_s", 5e-324), ("duration_s", 1e308), ("plant_mismatch", {"K1": HUGE_INT}),
    ("initial", {"x1_c": HUGE_INT, "x2_c": 500.0}), ("disturbances", {"d1": {"scale": HUGE_INT}}),
    ("disturbances", {"drift": {"tau_s": HUGE_INT}}), ("name", HUGE_INT),
], ids=lambda v: v if isinstance(v, str) else repr(v)[:24])
def test_scenario_loader_known_hostile_values(key: str, value: Any) -> None:
    raw = _valid_scenario()
    raw[key] = value
    _load_text(yaml.safe_dump(raw))


def test_scenario_loader_invalid_utf8() -> None:
    _load_text(b"name: \x80\xff\n")


@FUZZ_LOADER
@given(st.text(max_size=300))
def test_scenario_loader_arbitrary_text(text: str) -> None:
    _load_text(text)


@FUZZ_LOADER
@given(st.binary(max_size=200))
def test_scenario_loader_arbitrary_bytes(blob: bytes) -> None:
    _load_text(blob)


@FUZZ_LOADER
@given(st.dictionaries(st.sampled_from(KEYS), yaml_values, max_size=8))
def test_scenario_loader_arbitrary_mappings(mapping: dict[str, Any]) -> None:
    _load_text(yaml.safe_dump(mapping))


@FUZZ_LOADER
@given(data=st.data())
def test_scenario_loader_mutated_valid_scenarios(data) -> None:
    raw = _valid_scenario()
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from([
            ("duration_s",), ("dt_s",), ("warmup_s",), ("seed",), ("setpoint_c",),
            ("fault", "phi"), ("fault", "leak"), ("noise", "x1_c"), ("plant_mismatch", "K1"),
            ("initial",), ("disturbances",), ("disturbances", "d1"), ("disturbances", "drift"),
            ("converge_window_s",), ("name",)]))
        node = raw
        for part in path[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[path[-1]] = data.draw(st.one_of(
            yaml_values,
            st.lists(st.lists(st.one_of(hostile, st.integers(-5, 5000),
                                        st.integers(10 ** 308, 10 ** 400)), min_size=2, max_size=2),
                     max_size=4),
            st.dictionaries(st.sampled_from(["scale", "offset", "value", "d1_rel", "tau_s", "x"]),
                            st.lists(st.lists(hostile, min_size=2, max_size=2), max_size=3),
                            max_size=2)))
    _load_text(yaml.safe_dump(raw))


@FUZZ_LOADER
@given(st.lists(st.one_of(st.text(max_size=30),
                          st.builds(lambda k, v: f"{k}={v}",
                                    st.sampled_from(KEYS + ["noise.x1_c", "fault.phi", "a..b",
                                                            "setpoint_c.x", "name.y"]),
                                    st.text(max_size=20))), max_size=4))
def test_scenario_overrides_only_raise_config_error(overrides: list[str]) -> None:
    _load_text(config_path("scenarios/short_test.yaml").read_text(), overrides)


# ----------------------------------------------------------------------------------------------
# Parameter documents (preflight)
# ----------------------------------------------------------------------------------------------

_SAFETY_DOC = yaml.safe_load(config_path("safety.yaml").read_text())


def _safety_doc() -> dict[str, Any]:
    import copy
    return copy.deepcopy(_SAFETY_DOC)


@FUZZ_LOOP
@given(data=st.data())
def test_parameter_documents_only_raise_config_error(data) -> None:
    from hrsg_harness.preflight import FILE_RUN, FILE_SAFETY, check_params_document

    doc = _safety_doc()
    node = data.draw(st.sampled_from(sorted(doc)))
    body = doc[node]["ros__parameters"]
    sub = data.draw(st.sampled_from(sorted(body)))
    if isinstance(body[sub], dict):
        key = data.draw(st.sampled_from(sorted(body[sub]) + ["bogus"]))
        body[sub][key] = data.draw(st.one_of(yaml_values, st.integers(10 ** 308, 10 ** 400)))
    else:
        body[sub] = data.draw(yaml_values)
    if data.draw(st.booleans()):
        doc[data.draw(st.text(max_size=8))] = data.draw(yaml_values)
    for kind in (FILE_SAFETY, FILE_RUN):
        try:
            check_params_document(doc, kind, "fuzz.yaml")
        except ConfigError:
            pass
