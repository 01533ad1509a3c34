"""hrsg_ros.parameters.declare_specs on a real rclpy node: the given value, read with public
rclpy API, declared once with its spec's type and range; a float written as an int is widened."""
from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from hrsg_core.config import ConfigError
from hrsg_core.schema import ParamSpec
from hrsg_ros.parameters import declare_specs

SPECS = [ParamSpec("gain.k", "a gain, 1", float, 0.0, 10.0),
         ParamSpec("depth", "a depth", int, 1, 100)]


@pytest.fixture
def make_node() -> Iterator:
    context = Context()
    rclpy.init(context=context, domain_id=0)
    nodes: list[Node] = []

    def make(**given: object) -> Node:
        overrides = [Parameter(k, value=v) for k, v in given.items()]
        node = Node("hrsg_test_params", context=context, parameter_overrides=overrides,
                    start_parameter_services=False, enable_rosout=False)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)


def test_an_int_for_a_float_is_widened_and_declared_as_a_double(make_node) -> None:
    node = make_node(**{"gain.k": 2, "depth": 5})
    assert declare_specs(node, SPECS) == {"gain.k": 2.0, "depth": 5}
    param = node.get_parameter("gain.k")
    assert param.type_ == Parameter.Type.DOUBLE and param.value == 2.0
    assert node.describe_parameter("gain.k").read_only
    assert node.describe_parameter("gain.k").floating_point_range[0].to_value == 10.0


def test_a_second_declaration_only_reads(make_node) -> None:
    node = make_node(**{"gain.k": 2.5, "depth": 5})
    declare_specs(node, SPECS)
    assert declare_specs(node, SPECS) == {"gain.k": 2.5, "depth": 5}


@pytest.mark.parametrize(("given", "words"), [
    ({"depth": 5}, "gain.k: not set"),
    ({"gain.k": 11.0, "depth": 5}, "gain.k"),
    ({"gain.k": "fast", "depth": 5}, "gain.k"),
    ({"gain.k": 1.0, "depth": 2.5}, "depth"),
])
def test_a_missing_wrong_typed_or_out_of_range_value_is_refused(make_node, given, words) -> None:
    node = make_node(**given)
    with pytest.raises(ConfigError, match=words):
        declare_specs(node, SPECS)
