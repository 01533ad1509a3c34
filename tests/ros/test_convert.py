"""hrsg_ros.convert (dataclass <-> message, exact through CDR) and the node-shell kit helpers."""
from __future__ import annotations

import math

import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message

from hrsg_core.config import ConfigError
from hrsg_core.schema import ParamSpec
from hrsg_core.signals import (
    STATUS_RESTORED,
    Disturbances,
    FaultEstimate,
    Measurement,
    StateEstimate,
    Truth,
    ValveCommand,
    ValveHealth,
)
from hrsg_ros import convert as convert
from hrsg_ros import gate, lockstep, parameters

T = 1234.1 + 1e-7   # not a whole number of nanoseconds' worth in binary: checks the rounding


def _same(a: object, b: object) -> bool:
    """Dataclass equality with NaN == NaN."""
    for name in a.__dataclass_fields__:  # type: ignore[attr-defined]
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


def _cdr(msg: object) -> object:
    return deserialize_message(serialize_message(msg), type(msg))


CASES = [
    (Measurement(7, T, 0.1, 540.123456789012,
                 Disturbances(10.1, 60.2, -3.3, 505.4, 170.5, 1e-5, 62.7),
                 u_cmd_kg_s=2.000000000000001, valve_pos_kg_s=math.nan, valve_pos_valid=False,
                 source=2, setpoint_c=537.25, x2_c=494.375),
     convert.measurement_to_msg, convert.measurement_from_msg, None),
    (Truth(7, T, 540.1, 494.2, 0.571, 0.15, 2.25, 541.0),
     convert.truth_to_msg, lambda m: convert.truth_from_msg(m, T), None),
    (StateEstimate(7, 539.9, 494.1, 0.2, 0.3, valid=False),
     convert.state_to_msg, convert.state_from_msg, T),
    (FaultEstimate(7, 0.4, 0.9, True, math.nan, 3.5, STATUS_RESTORED),
     convert.fault_to_msg, convert.fault_from_msg, T),
    (ValveCommand(7, 3.25, 3.5, 0.4, "smc:phi0-fault-stale", True, shadow=True),
     convert.command_to_msg, convert.command_from_msg, T),
    (ValveHealth(7, T, "passing_valve", 0.93, 2, True, 0.1, 0.02, 0.3, 0.61, 0.05, 0.88, 0.55,
                 -0.4, math.nan, math.nan, math.inf, 10.5, 30.25,
                 "passing valve: leak 0.61 kg/s (ERROR)"),
     convert.valve_health_to_msg, lambda m: convert.valve_health_from_msg(m, T), None),
]


IDS = [type(c[0]).__name__ for c in CASES]


@pytest.mark.parametrize("value, to_msg, from_msg, t_s", CASES, ids=IDS)
def test_round_trip_is_exact_through_cdr(value, to_msg, from_msg, t_s) -> None:
    msg = to_msg(value) if t_s is None else to_msg(value, t_s)
    back = from_msg(_cdr(msg))
    assert _same(value, back), (value, back)
    stamp = msg.header.stamp
    assert convert.stamp_nanoseconds(stamp) == round(T * 1e9)
    assert 0 <= stamp.nanosec < 1_000_000_000


@pytest.mark.parametrize("value, to_msg, from_msg, t_s", CASES, ids=IDS)
def test_from_msg_reads_decoded_bag_fields_exactly(value, to_msg, from_msg, t_s) -> None:
    """The bag readers' plain fields (CDR bytes decoded by mcap_ros2, as BagSource reads them),
    seen through message_view, convert to the same dataclass as the rclpy message."""
    from mcap_ros2.decoder import DecoderFactory

    from hrsg_bags.reader import to_plain
    from hrsg_bags.schemas import message_definition, message_type_name

    msg = to_msg(value) if t_s is None else to_msg(value, t_s)
    type_name = message_type_name(msg)
    schema = type("Schema", (), {"id": 1, "name": type_name, "encoding": "ros2msg",
                                 "data": message_definition(type_name).encode()})()
    decode = DecoderFactory().decoder_for("cdr", schema)
    assert decode is not None
    fields = to_plain(decode(serialize_message(msg)))
    assert isinstance(fields["header"]["stamp"]["sec"], int)
    back = from_msg(convert.message_view(fields))
    assert _same(value, back), (value, back)


@pytest.mark.parametrize("version, missing", [(1, ("setpoint_c", "x2_c")), (2, ("x2_c",))])
def test_a_measurement_of_an_older_schema_reads_its_missing_fields_as_nan(
        version: int, missing: tuple[str, ...]) -> None:
    """A bag written before PlantMeasurement had ``setpoint_c`` (schema 1) or ``x2_c`` (schema
    2: its stored definition lacks the field) decodes with that definition, reads the missing
    fields as NaN and the rest exactly; hrsg_bags.schemas names every version."""
    from dataclasses import replace

    from mcap_ros2._dynamic import serialize_dynamic
    from mcap_ros2.decoder import DecoderFactory

    from hrsg_bags.reader import to_plain
    from hrsg_bags.schemas import message_definition, message_type_name, schema_version

    value = CASES[0][0]
    msg = convert.measurement_to_msg(value)
    type_name = message_type_name(msg)
    new_def = message_definition(type_name)
    old_def = "\n".join(ln for ln in new_def.splitlines()
                        if not any(ln.startswith(f"float64 {f} ") for f in missing))
    assert schema_version(type_name, new_def) == 3
    assert schema_version(type_name, old_def) == version
    assert schema_version("hrsg_msgs/msg/PlantTruth", message_definition(
        "hrsg_msgs/msg/PlantTruth")) == 1
    plain = to_plain(DecoderFactory().decoder_for("cdr", type(
        "Schema", (), {"id": 2, "name": type_name, "encoding": "ros2msg",
                       "data": new_def.encode()})())(serialize_message(msg)))
    for f in missing:
        del plain[f]
    old_bytes = serialize_dynamic(type_name, old_def)[type_name](plain)
    schema = type("Schema", (), {"id": 1, "name": type_name, "encoding": "ros2msg",
                                 "data": old_def.encode()})()
    decode = DecoderFactory().decoder_for("cdr", schema)
    assert decode is not None
    fields = to_plain(decode(old_bytes))
    assert not any(f in fields for f in missing)
    back = convert.measurement_from_msg(convert.message_view(fields))
    assert all(math.isnan(getattr(back, f)) for f in missing)
    assert _same(replace(value, **{f: math.nan for f in missing}), back)
    assert not any(math.isnan(getattr(value, f)) for f in ("x1_c", "setpoint_c", "x2_c"))


def test_message_view_names_a_missing_field() -> None:
    view = convert.message_view({"sample_index": 3, "header": {"stamp": {"sec": 1}}})
    assert view.sample_index == 3 and view.header.stamp.sec == 1
    with pytest.raises(AttributeError, match="nanosec"):
        convert.seconds_from_stamp(view.header.stamp)


def test_every_message_field_is_converted() -> None:
    """A field added to a .msg (or a dataclass) without a conversion fails here."""
    value, to_msg, _, _ = CASES[0]
    msg = to_msg(value)
    fields = set(msg.get_fields_and_field_types()) - {"header"}
    renamed = {"d1_kg_s", "d2_kg_s", "d3_k_kg_s", "d4_c", "d5_c", "d6_c_s", "d7_kg_s"}
    assert fields - renamed == set(Measurement.__dataclass_fields__) - {"d"}
    for value, to_msg, _, t_s in CASES[1:]:
        msg = to_msg(value) if t_s is None else to_msg(value, t_s)
        assert set(msg.get_fields_and_field_types()) - {"header"} == \
            set(value.__dataclass_fields__) - {"t_s"}


def test_truth_time_from_stamp_when_not_given() -> None:
    msg = convert.truth_to_msg(Truth(3, 3.0, 1.0, 2.0, 0.0, 0.0, 0.0, 540.0))
    assert convert.truth_from_msg(msg).t_s == 3.0


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_stamp_rejects_invalid_times(bad: float) -> None:
    with pytest.raises(ValueError):
        convert.stamp_from_seconds(bad)


def test_sample_buffer() -> None:
    buf: lockstep.SampleBuffer[str] = lockstep.SampleBuffer(3)
    for k in (2, 0, 1, 5):
        buf.put(k, f"s{k}")
    assert 0 not in buf and {1, 2, 5} == {k for k in (0, 1, 2, 5) if k in buf}
    assert buf.dropped == 1
    assert buf.latest() == (5, "s5")
    assert buf.pop(2) == "s2" and buf.pop(2) is None
    buf.discard_below(5)
    assert len(buf) == 1 and buf.get(5) == "s5"
    assert buf.latest() == (5, "s5")


def test_required_subscribers_round_trip() -> None:
    req = {"/hrsg/truth": {"hrsg_orchestrator", "hrsg_controller"}, "/clock": {"hrsg_pinn"}}
    text = gate.format_required_subscribers(req)
    assert text == "/clock=hrsg_pinn;/hrsg/truth=hrsg_controller,hrsg_orchestrator"
    assert gate.parse_required_subscribers(text) == req
    assert gate.parse_required_subscribers("") == {}
    with pytest.raises(ConfigError):
        gate.parse_required_subscribers("hrsg/truth")


def test_descriptors_carry_description_range_and_read_only() -> None:
    d = parameters.descriptor_for(ParamSpec("k", "gain, kg/s", float, 0.0, 10.0))
    assert d.read_only and d.description == "gain, kg/s"
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 10.0)
    i = parameters.descriptor_for(ParamSpec("n", "count", int, 1, 5), read_only=False)
    assert not i.read_only
    assert (i.integer_range[0].from_value, i.integer_range[0].to_value) == (1, 5)
    c = parameters.descriptor_for(ParamSpec("m", "mode", str, choices=("a", "b")))
    assert "one of: a, b" in c.description


def test_every_shell_spec_has_a_value_in_graph_yaml() -> None:
    from hrsg_core.params import load_ros_parameters
    from hrsg_core.paths import config_path
    from hrsg_core.schema import flatten

    graph_yaml = config_path("graph.yaml")
    sections = set(yaml.safe_load(graph_yaml.read_text()))
    common = flatten(load_ros_parameters("/**", graph_yaml))
    for node, specs in parameters.SHELL_SPECS_BY_NODE.items():
        own = flatten(load_ros_parameters(node, graph_yaml)) if node in sections else {}
        merged = {**common, **own}
        for spec in specs:
            assert spec.name in merged, (node, spec.name)
            spec.check(merged[spec.name], "config/graph.yaml", f"{node}.{spec.name}")
