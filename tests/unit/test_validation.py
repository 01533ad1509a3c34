"""MeasurementValidator, CommandValidator, StateEstimateMonitor and their config
(config/safety.yaml)."""
from __future__ import annotations

import dataclasses
import math

import pytest
import yaml

from hrsg_core.config import ConfigError
from hrsg_core.params import load_ros_parameters
from hrsg_core.paths import config_path
from hrsg_core.signals import Disturbances, Measurement, StateEstimate, ValveCommand
from hrsg_core.validation import (
    PARAMETER_SPECS,
    CommandValidator,
    MeasurementValidator,
    ObserverSafetyConfig,
    Reason,
    StateEstimateMonitor,
    ValidationConfig,
    ValveSafetyConfig,
    load_validation_config,
    valve_fallback_kg_s,
)
from hrsg_plant_sim.model import load_model_config

NODES = ("hrsg_observer", "hrsg_pinn", "hrsg_controller", "hrsg_plant_sim")
U_MAX = load_model_config().valve.u_max_kg_s
NOMINAL = Disturbances(10.0, 60.0, 0.0, 505.0, 170.0, 0.0, 62.0)


def meas(k: int, x1: float = 540.0, dt: float = 1.0, **kw) -> Measurement:
    d = kw.pop("d", NOMINAL)
    return Measurement(sample_index=k, t_s=k * dt, dt_s=dt, x1_c=x1, d=d,
                       u_cmd_kg_s=kw.pop("u", 2.0), **kw)


@pytest.fixture
def cfg() -> ValidationConfig:
    return load_validation_config("hrsg_controller", u_max_kg_s=U_MAX)


def noisy(k: int) -> float:
    return 540.0 + 0.01 * ((k * 7919) % 13 - 6)


def test_every_node_section_loads_with_the_callers_u_max() -> None:
    for node in NODES:
        c = load_validation_config(node, u_max_kg_s=U_MAX)
        assert c.u_max_kg_s == U_MAX
        assert c.enabled and c.frozen_samples > 0


def test_good_stream_is_accepted_and_counted(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(cfg)
    for k in range(50):
        verdict = v.check(meas(k, noisy(k)), now_s=float(k))
        assert verdict.ok and verdict.reason is Reason.OK and verdict.code == "ok"
    assert v.counters["accepted"] == 50 and v.counters["rejected"] == 0


@pytest.mark.parametrize("field,value", [
    ("x1_c", math.nan), ("x1_c", math.inf), ("u_cmd_kg_s", -math.inf), ("dt_s", math.nan),
    ("t_s", math.nan),
])
def test_non_finite_fields_are_rejected(cfg: ValidationConfig, field: str, value: float) -> None:
    v = MeasurementValidator(cfg)
    m = dataclasses.replace(meas(0), **{field: value})
    verdict = v.check(m, 0.0)
    assert not verdict.ok and verdict.reason is Reason.NON_FINITE and verdict.field == field
    assert verdict.counters["non-finite"] == 1 and verdict.counters["rejected"] == 1


@pytest.mark.parametrize("name", ["d1", "d2", "d3", "d4", "d5", "d6", "d7"])
def test_non_finite_disturbance_is_rejected(cfg: ValidationConfig, name: str) -> None:
    d = dataclasses.replace(NOMINAL, **{name: math.nan})
    verdict = MeasurementValidator(cfg).check(meas(0, d=d), 0.0)
    assert verdict.reason is Reason.NON_FINITE and verdict.field == name


@pytest.mark.parametrize("kw,field", [
    ({"x1": 750.0}, "x1_c"), ({"x1": -5.0}, "x1_c"), ({"u": -0.1}, "u_cmd_kg_s"),
    ({"u": 8.5}, "u_cmd_kg_s"), ({"d": dataclasses.replace(NOMINAL, d1=-1.0)}, "d1"),
    ({"d": dataclasses.replace(NOMINAL, d7=0.0)}, "d7"),
    ({"d": dataclasses.replace(NOMINAL, d2=-3.0)}, "d2"),
    ({"d": dataclasses.replace(NOMINAL, d4=800.0)}, "d4"),
    ({"d": dataclasses.replace(NOMINAL, d6=50.0)}, "d6"),
    ({"dt": 0.0}, "dt_s"),
])
def test_out_of_range_is_rejected(cfg: ValidationConfig, kw: dict, field: str) -> None:
    verdict = MeasurementValidator(cfg).check(meas(0, **kw), 0.0)
    assert verdict.reason is Reason.OUT_OF_RANGE and verdict.field == field


def test_valve_position_checked_only_when_valid(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(cfg)
    assert v.check(meas(0, valve_pos_kg_s=math.nan, valve_pos_valid=False), 0.0).ok
    assert v.check(meas(1, valve_pos_kg_s=-0.05, valve_pos_valid=True), 1.0).ok  # noise near 0
    bad = v.check(meas(2, valve_pos_kg_s=math.nan, valve_pos_valid=True), 2.0)
    assert bad.reason is Reason.NON_FINITE and bad.field == "valve_pos_kg_s"
    bad = v.check(meas(3, valve_pos_kg_s=9.0, valve_pos_valid=True), 3.0)
    assert bad.reason is Reason.OUT_OF_RANGE and bad.field == "valve_pos_kg_s"


def test_frozen_x1_rejected_from_the_nth_identical_sample(cfg: ValidationConfig) -> None:
    c = dataclasses.replace(cfg, frozen_samples=5)
    v = MeasurementValidator(c)
    verdicts = [v.check(meas(k, 541.25), float(k)) for k in range(8)]
    assert [x.ok for x in verdicts] == [True] * 4 + [False] * 4
    assert all(x.reason is Reason.FROZEN for x in verdicts[4:])
    assert v.check(meas(8, 541.3), 8.0).ok          # the value moves again: accepted
    assert v.counters["frozen"] == 4


def test_frozen_check_can_be_disabled(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(dataclasses.replace(cfg, frozen_samples=0))
    assert all(v.check(meas(k, 540.0), float(k)).ok for k in range(500))


def test_noisy_stream_never_trips_default_frozen_check(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(cfg)
    assert all(v.check(meas(k, noisy(k)), float(k)).ok for k in range(3 * cfg.frozen_samples))


def test_duplicate_and_out_of_order_and_gaps(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(cfg)
    assert v.check(meas(0, noisy(0)), 0.0).ok
    assert v.check(meas(1, noisy(1)), 1.0).ok
    assert v.check(meas(1, noisy(1)), 1.1).reason is Reason.DUPLICATE
    assert v.check(meas(0, noisy(0)), 1.2).reason is Reason.OUT_OF_ORDER
    assert v.check(meas(5, noisy(5)), 5.0).ok          # forward gap accepted, counted
    c = v.counters
    assert c["duplicate"] == 1 and c["out-of-order"] == 1 and c["gaps"] == 1
    assert c["missed_samples"] == 3 and c["accepted"] == 3
    bad = v.check(dataclasses.replace(meas(6), sample_index=-1), 6.0)
    assert bad.reason is Reason.OUT_OF_RANGE and bad.field == "sample_index"


def test_stale_stream_on_the_callers_clock(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(cfg)
    assert v.check_age(0.0).reason is Reason.NO_DATA
    assert v.input_age_s(0.0) == math.inf
    assert v.check(meas(0, dt=2.0), now_s=100.0).ok
    limit = cfg.stale_multiple * 2.0
    assert v.check_age(100.0 + limit).ok
    verdict = v.check_age(100.0 + limit + 0.01)
    assert verdict.reason is Reason.STALE and not verdict.ok
    assert v.input_age_s(103.0) == pytest.approx(3.0)
    # a rejected sample does not refresh the stream
    v.check(meas(1, math.nan, dt=2.0), now_s=120.0)
    assert v.check_age(120.0).reason is Reason.STALE


def test_sample_lag_check(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(dataclasses.replace(cfg, sample_lag_multiple=3.0))
    assert v.check(meas(0), now_s=10.0, stamp_s=8.0).ok
    assert v.check(meas(1), now_s=20.0, stamp_s=10.0).reason is Reason.STALE_SAMPLE
    # without a stamp the lag check is skipped
    assert v.check(meas(2), now_s=30.0).ok


def test_validator_does_not_mutate_measurement(cfg: ValidationConfig) -> None:
    m = meas(0, math.nan)
    before = dataclasses.asdict(m)
    MeasurementValidator(cfg).check(m, 0.0)
    after = dataclasses.asdict(m)
    assert str(before) == str(after)


def test_disabled_validator_passes_everything_but_ordering(cfg: ValidationConfig) -> None:
    v = MeasurementValidator(dataclasses.replace(cfg, enabled=False))
    assert v.check(meas(0, math.nan), 0.0).ok
    assert v.check(meas(0, 540.0), 1.0).reason is Reason.DUPLICATE


def test_config_rejects_unknown_missing_and_out_of_range_keys() -> None:
    params = load_ros_parameters("hrsg_controller", config_path("safety.yaml"))
    good = dict(params["validation"])
    ValidationConfig.from_mapping(good, 8.0)
    with pytest.raises(ConfigError, match=r"validation\.frozen_sample\b.*unknown"):
        ValidationConfig.from_mapping({**good, "frozen_sample": 3}, 8.0, node="n")
    missing = {k: v for k, v in good.items() if k != "stale_multiple"}
    with pytest.raises(ConfigError, match=r"stale_multiple.*missing"):
        ValidationConfig.from_mapping(missing, 8.0)
    with pytest.raises(ConfigError, match=r"stale_multiple.*\[1\.0, 10000\.0\]"):
        ValidationConfig.from_mapping({**good, "stale_multiple": 0.5}, 8.0)
    with pytest.raises(ConfigError, match=r"x1_min_c.*below"):
        ValidationConfig.from_mapping({**good, "x1_min_c": 800.0, "x1_max_c": 700.0}, 8.0)
    with pytest.raises(ConfigError, match="frozen_samples"):
        ValidationConfig.from_mapping({**good, "frozen_samples": 2.5}, 8.0)
    with pytest.raises(ConfigError, match="enabled"):
        ValidationConfig.from_mapping({**good, "enabled": "yes"}, 8.0)


def test_every_spec_has_description_and_range_and_is_in_safety_yaml() -> None:
    raw = yaml.safe_load(config_path("safety.yaml").read_text())
    for node in NODES:
        section = raw[node]["ros__parameters"]["validation"]
        assert set(section) == {s.name.split(".", 1)[1] for s in PARAMETER_SPECS}
    for spec in PARAMETER_SPECS:
        assert spec.description and spec.name.startswith("validation.")
        if spec.kind in (int, float):
            assert spec.min is not None and spec.max is not None and spec.min < spec.max


def test_safety_yaml_is_accepted_by_the_rcl_parameter_parser(tmp_path) -> None:
    """ROS parameter files do not support YAML aliases etc.: parse the file with rcl itself."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(args=["--ros-args", "--params-file", str(config_path("safety.yaml"))], context=ctx)
    try:
        node = Node("hrsg_controller", context=ctx,
                    automatically_declare_parameters_from_overrides=True)
        try:
            assert node.get_parameter("validation.frozen_samples").value == \
                load_validation_config("hrsg_controller", u_max_kg_s=U_MAX).frozen_samples
            assert node.get_parameter("safety.safe_action").value == "fallback-pi"
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_command_validator() -> None:
    v = CommandValidator(u_max_kg_s=8.0, stale_multiple=3.0)
    cmd = ValveCommand(sample_index=0, u_kg_s=2.0, v_unclamped_kg_s=2.0, phi_hat_used=0.0,
                       mode="smc", saturated=False)
    assert v.check_age(0.0, 1.0).reason is Reason.NO_DATA
    assert v.check(cmd, 0.0).ok
    assert v.check(cmd, 0.5).reason is Reason.DUPLICATE
    assert v.check(dataclasses.replace(cmd, sample_index=1, u_kg_s=math.nan),
                   1.0).reason is Reason.NON_FINITE
    assert v.check(dataclasses.replace(cmd, sample_index=2, u_kg_s=9.0),
                   2.0).reason is Reason.OUT_OF_RANGE
    assert v.check(dataclasses.replace(cmd, sample_index=1), 2.0).reason is Reason.OUT_OF_ORDER
    assert v.check_age(3.0, 1.0).ok
    assert v.check_age(3.5, 1.0).reason is Reason.STALE


def test_valve_fallback() -> None:
    params = load_ros_parameters("hrsg_plant_sim", config_path("safety.yaml"))
    cfg = ValveSafetyConfig.from_params(params, "safety.yaml")
    assert cfg.command_loss_action == "hold"
    assert valve_fallback_kg_s(cfg, 3.3, 8.0) == 3.3
    assert valve_fallback_kg_s(cfg, math.nan, 8.0) == cfg.command_fixed_kg_s
    fixed = dataclasses.replace(cfg, command_loss_action="fixed", command_fixed_kg_s=9.0)
    assert valve_fallback_kg_s(fixed, 3.3, 8.0) == 8.0


def test_state_estimate_monitor() -> None:
    params = load_ros_parameters("hrsg_observer", config_path("safety.yaml"))
    cfg = dataclasses.replace(ObserverSafetyConfig.from_params(params), reinit_after_samples=3)
    mon = StateEstimateMonitor(cfg)
    good = StateEstimate(sample_index=0, x1_hat_c=540.0, x2_hat_c=494.0, e1_c=0.1, phi_hat_used=0.0)
    assert mon.check(good).ok
    far = dataclasses.replace(good, e1_c=cfg.max_abs_e1_c + 1.0)
    assert mon.check(far).reason is Reason.OUT_OF_RANGE and not mon.should_reinit
    assert mon.check(dataclasses.replace(good, x2_hat_c=math.nan)).reason is Reason.NON_FINITE
    assert not mon.should_reinit
    mon.check(far)
    assert mon.should_reinit
    mon.acknowledge_reinit()
    assert not mon.should_reinit and mon.counters["reinits"] == 1
    # an estimate flagged invalid by the observer (bad input) is not a divergence
    assert mon.check(dataclasses.replace(far, valid=False)).ok


# --- hrsg_core.schema: one declaration per parameter -----------------------------------------

def test_every_table_is_its_dataclass() -> None:
    """Each core's PARAMETER_SPECS is derived from its config dataclass's fields (one
    declaration): same names in field order, kinds from the annotations."""
    from hrsg_controller.factory import PARAMETER_SPECS as CTRL
    from hrsg_controller.safety import PARAMETER_SPECS as CTRL_SAFETY
    from hrsg_controller.safety import SafetyConfig
    from hrsg_core.schema import specs
    from hrsg_observer.smo import PARAMETER_SPECS as SMO
    from hrsg_observer.smo import SmoConfig
    from hrsg_pinn.config import PARAMETER_SPECS as PINN
    from hrsg_pinn.config import PinnConfig
    from hrsg_pinn.guard import PARAMETER_SPECS as GUARD
    from hrsg_pinn.guard import GuardConfig
    assert SMO == specs(SmoConfig) and [s.name for s in SMO] == [
        f.name for f in dataclasses.fields(SmoConfig)]
    assert PINN == specs(PinnConfig) and "default.sg_window_s" in [s.name for s in PINN]
    assert GUARD == GuardConfig.specs() and CTRL_SAFETY == SafetyConfig.specs()
    assert PARAMETER_SPECS == specs(ValidationConfig, "validation.")
    assert "u_max_kg_s" not in [s.name.split(".")[-1] for s in PARAMETER_SPECS]
    kinds = {s.name: s.kind for s in CTRL}
    assert kinds["formulation"] is str and kinds["smc.default.model_feedforward"] is bool
    assert kinds["smc.paper.k_kg_s"] is float and {"pid.ti_s", "pi.tau_c_s"} <= set(kinds)


def test_schema_errors_name_file_key_and_range() -> None:
    from hrsg_observer.smo import SmoConfig
    raw = load_ros_parameters("hrsg_observer")
    with pytest.raises(ConfigError) as exc:
        SmoConfig.from_params({**raw, "substeps": 2.5}, "nodes.yaml")
    assert exc.value.key == "hrsg_observer.substeps" and "an int in [1, 1000]" in str(exc.value)
    with pytest.raises(ConfigError, match=r"lam1_c_s: missing \(must be a float in \[0\.0001, 100"):
        SmoConfig.from_params({k: v for k, v in raw.items() if k != "lam1_c_s"}, "nodes.yaml")
    with pytest.raises(ConfigError, match="hrsg_pinn.default: must be a mapping"):
        from hrsg_pinn.config import PinnConfig
        PinnConfig.from_params({**load_ros_parameters("hrsg_pinn"), "default": 3}, "nodes.yaml")


def test_directly_built_tables_are_checked() -> None:
    from hrsg_pinn.guard import load_guard_config
    cfg = load_guard_config()
    with pytest.raises(ConfigError, match=r"safety\.phi_max.*outside the allowed range"):
        dataclasses.replace(cfg, phi_max=2.0)
    with pytest.raises(ConfigError, match="x1_min_c"):
        dataclasses.replace(load_validation_config("hrsg_observer", u_max_kg_s=U_MAX),
                            x1_min_c=5000.0)


def test_duplicated_key_in_a_parameter_file_is_refused(tmp_path) -> None:
    p = tmp_path / "safety.yaml"
    p.write_text("hrsg_observer:\n  ros__parameters:\n    validation:\n      enabled: true\n"
                 "      enabled: false\n")
    with pytest.raises(ConfigError) as exc:
        load_ros_parameters("hrsg_observer", p)
    assert exc.value.file == str(p) and exc.value.key == "enabled"
    assert "given twice (second time on line 5)" in exc.value.problem
