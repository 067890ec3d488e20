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

    from scara_common.ros_params import NodeParameters

    made = []

    def make(**overrides):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=99, signal_handler_options=SignalHandlerOptions.NO)
        ps = [Parameter(k.replace("__", "."), value=v) for k, v in overrides.items()]
        node = rclpy.create_node("demo", context=ctx, parameter_overrides=ps,
                                 automatically_declare_parameters_from_overrides=True)
        made.append((node, ctx))
        return NodeParameters(node)

    yield make
    for node, ctx in made:  # noqa: B007
        node.destroy_node()
        ctx.try_shutdown()


def test_declares_with_descriptors_and_reads_back(make_node):
    node = make_node(rate=2.5, inner__gain=[3.0, 4.0])
    cfg = node.declare_config(Demo)
    assert cfg == Demo(rate=2.5, inner=Inner(gain=[3.0, 4.0]))
    d = node.node.describe_parameter("rate")
    assert "rate [Hz]" == d.description
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 10.0
    c = node.node.describe_parameter("count")
    assert (c.integer_range[0].from_value, c.integer_range[0].to_value) == (1, 5)
    assert node.node.describe_parameter("inner.mode").additional_constraints == "one of: a, b"
    assert not node.node.describe_parameter("inner.gain").floating_point_range  # arrays: no range


def test_integer_yaml_values_widen_to_double(make_node):
    cfg = make_node(rate=3, inner__gain=[1, 2]).declare_config(Demo)
    assert cfg.rate == 3.0 and isinstance(cfg.rate, float) and cfg.inner.gain == [1.0, 2.0]


def test_ros_enforces_the_range_on_set_of_a_live_value(make_node):
    from rclpy.parameter import Parameter

    p = make_node()
    p.declare_value("rate", 1.0, "rate", 0.0, 10.0, live="at once")
    assert not p.node.set_parameters([Parameter("rate", value=11.0)])[0].successful
    assert p.node.set_parameters([Parameter("rate", value=9.0)])[0].successful


@pytest.mark.parametrize("overrides,message", [
    ({"rate": 20.0}, "parameter 'rate' is out of range"),
    ({"count": "x"}, "parameter 'count' must be an integer, got 'x'"),
    ({"inner__mode": "c"}, "parameter 'inner.mode' = 'c' is not one of: a, b"),
    ({"inner__gain": [-1.0, 1.0]}, "parameter 'inner.gain' = -1.0 is below its minimum 0.0"),
])
def test_bad_values_raise_parameter_error(make_node, overrides, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make_node(**overrides).declare_config(Demo)


def test_unknown_parameter_is_named(make_node):
    node = make_node(raet=1.0)
    node.declare_config(Demo)
    with pytest.raises(ParameterError, match="unknown parameter 'raet' for node 'demo'"):
        node.check_unknown()


def test_declare_value_range(make_node):
    node = make_node(timeout=-1.0)
    with pytest.raises(ParameterError, match="parameter 'timeout'"):
        node.declare_value("timeout", 1.0, "a timeout", 0.0, 10.0)
    assert math.isnan(make_node().declare_value("x", [float("nan")] * 2, "x")[0])


def test_read_only_refused_live_value_settable(make_node):
    from rclpy.parameter import Parameter

    p = make_node()
    p.declare_config(Demo)
    p.declare_value("run_id", "", "run id", live="at the next ~/reset")
    res = p.node.set_parameters([Parameter("count", value=4)])[0]
    assert not res.successful and "read-only" in res.reason
    assert p.node.describe_parameter("count").read_only
    assert p.node.set_parameters([Parameter("run_id", value="s-1")])[0].successful
    assert p.node.describe_parameter("run_id").description == \
        "run id (applied at the next ~/reset)"


def test_builtin_parameters_are_left_to_rclpy(make_node):
    p = make_node(use_sim_time=True)
    p.declare_config(Demo)
    p.check_unknown()  # use_sim_time is rclpy's own
    assert p.node.get_parameter("use_sim_time").value is True
