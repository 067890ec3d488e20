"""ros_params: dataclass fields as ROS parameters (descriptors, ranges) read back via build."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from scara_common.config import ParameterError, param


@dataclass(frozen=True)
class Inner:
    gain: list[float] = param([1.0, 2.0], "gains", "N m/rad", 0.0)
    mode: str = param("a", "mode", choices=("a", "b"))


@dataclass(frozen=True)
class Demo:
    rate: float = param(1.0, "rate", "Hz", 0.0, 10.0)
    count: int = param(3, "count", "", 1, 5)
    on: bool = param(True, "switch")
    inner: Inner = field(default_factory=Inner)


@pytest.fixture
def make_node():
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    made = []

    def make(**overrides):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=99, signal_handler_options=SignalHandlerOptions.NO)
        ps = [Parameter(k.replace("__", "."), value=v) for k, v in overrides.items()]
        node = rclpy.create_node("demo", context=ctx, parameter_overrides=ps)
        made.append((node, ctx))
        return node

    yield make
    for node, ctx in made:
        node.destroy_node()
        ctx.try_shutdown()


def test_declares_with_descriptors_and_reads_back(make_node):
    from scara_common.ros_params import declare_config

    node = make_node(rate=2.5, inner__gain=[3.0, 4.0])
    cfg = declare_config(node, Demo)
    assert cfg == Demo(rate=2.5, inner=Inner(gain=[3.0, 4.0]))
    d = node.describe_parameter("rate")
    assert "rate [Hz]" == d.description
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 10.0
    c = node.describe_parameter("count")
    assert (c.integer_range[0].from_value, c.integer_range[0].to_value) == (1, 5)
    assert node.describe_parameter("inner.mode").additional_constraints == "one of: a, b"
    assert not node.describe_parameter("inner.gain").floating_point_range  # arrays: no range


def test_integer_yaml_values_widen_to_double(make_node):
    from scara_common.ros_params import declare_config

    cfg = declare_config(make_node(rate=3, inner__gain=[1, 2]), Demo)
    assert cfg.rate == 3.0 and isinstance(cfg.rate, float) and cfg.inner.gain == [1.0, 2.0]


def test_ros_enforces_the_range_on_set(make_node):
    from rclpy.parameter import Parameter

    from scara_common.ros_params import declare_config

    node = make_node()
    declare_config(node, Demo)
    res = node.set_parameters([Parameter("rate", value=11.0)])[0]
    assert not res.successful
    assert node.set_parameters([Parameter("rate", value=9.0)])[0].successful


@pytest.mark.parametrize("overrides,message", [
    ({"rate": 20.0}, "parameter 'rate' is out of range"),
    ({"count": "x"}, "parameter 'count' has the wrong type"),
    ({"inner__mode": "c"}, "parameter 'inner.mode' = 'c' is not one of: a, b"),
    ({"inner__gain": [-1.0, 1.0]}, "parameter 'inner.gain' = -1.0 is below its minimum 0.0"),
])
def test_bad_values_raise_parameter_error(make_node, overrides, message):
    from scara_common.ros_params import declare_config

    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        declare_config(make_node(**overrides), Demo)


def test_unknown_parameter_is_named(make_node):
    from scara_common.ros_params import check_unknown, declare_config

    node = make_node(raet=1.0)
    declare_config(node, Demo)
    with pytest.raises(ParameterError, match="unknown parameter 'raet' for node 'demo'"):
        check_unknown(node)


def test_declare_value_range(make_node):
    from scara_common.ros_params import declare_value

    node = make_node(timeout=-1.0)
    with pytest.raises(ParameterError, match="parameter 'timeout'"):
        declare_value(node, "timeout", 1.0, "a timeout", 0.0, 10.0)
    assert math.isnan(declare_value(make_node(), "x", [float("nan")] * 2, "x")[0])
