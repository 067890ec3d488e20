"""ROS adapter: declare a config dataclass's param() fields as ROS parameters and read them back.

Each leaf field becomes a parameter with a ParameterDescriptor (description with unit, and a
FloatingPointRange / IntegerRange where the field has bounds), so `ros2 param describe`
shows it. Configuration is read once at start, so every such parameter is `read_only` and
`ros2 param set` is refused with that reason; the few parameters a node applies live say when
in their description. The declaring logic (`declare_config`, `declare_value`,
`check_unknown`) is `scara_common.flat_params.ParameterSource`'s, shared with the launcher's
ROS-free check of the same declarations. Values come from the node's --params-file / -p overrides, read through
rclpy's public API (`NodeParameters`); `scara_common.config.build` then validates them exactly
as the batch engine does.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from scara_common.config import ParameterError
from scara_common.flat_params import ParameterSource

_TYPES = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
          float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING}
_ARRAYS = {bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
           float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY}


def _ros_type(typ: Any) -> tuple[Parameter.Type, Any]:
    """ROS parameter type of a field annotation, and its scalar item type."""
    if typ in _TYPES:
        return _TYPES[typ], typ
    if typing.get_origin(typ) in (tuple, list):
        (item,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        if item in _ARRAYS:
            return _ARRAYS[item], item
    raise TypeError(f"unsupported parameter type {typ!r}")


def descriptor(name: str, typ: Any, meta: typing.Mapping[str, Any], read_only: bool = True
               ) -> ParameterDescriptor:
    """ParameterDescriptor of one field: description [unit], range, choices, read_only."""
    ptype, item = _ros_type(typ)
    text = meta.get("description", "")
    if meta.get("unit"):
        text += f" [{meta['unit']}]"
    d = ParameterDescriptor(name=name, type=ptype.value, description=text,
                            read_only=read_only)
    if meta.get("choices"):
        d.additional_constraints = "one of: " + ", ".join(meta["choices"])
    low, high = meta.get("low"), meta.get("high")
    scalar = ptype in (Parameter.Type.DOUBLE, Parameter.Type.INTEGER)
    if scalar and (low is not None or high is not None):
        if item is float:
            d.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if low is None else float(low),
                to_value=math.inf if high is None else float(high), step=0.0)]
        else:
            d.integer_range = [IntegerRange(
                from_value=-(2 ** 63) if low is None else int(low),
                to_value=2 ** 63 - 1 if high is None else int(high), step=1)]
    return d


# parameters every rclpy node declares itself (an override of them is rclpy's business)
BUILTIN = ("use_sim_time", "start_type_description_service")


class NodeParameters(ParameterSource):
    """The values given to a node on its command line (--params-file, -p), public API only.

    The node is created with `automatically_declare_parameters_from_overrides=True`; this
    takes those values and undeclares them again, so that each can be declared properly (with
    its descriptor) by `declare_config` / `declare_value`. `check_unknown` then refuses a
    value that nothing declared.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self.node_name = node.get_name()
        self.given: dict[str, Parameter] = {}
        self.claimed: set[str] = set()
        for name in node.list_parameters([], 0).names:
            if name in BUILTIN:
                continue
            self.given[name] = node.get_parameter(name)
            node.undeclare_parameter(name)

    def value(self, name: str) -> Any:
        """The given value of `name`, or None."""
        p = self.given.get(name)
        return None if p is None else p.value

    def _override(self, name: str, ptype: Parameter.Type) -> Any:
        """The given value widened to the declared type (YAML writes 0 for 0.0)."""
        p = self.given.get(name)
        if p is None:
            return None
        if ptype == Parameter.Type.DOUBLE and p.type_ == Parameter.Type.INTEGER:
            return float(p.value)
        if ptype == Parameter.Type.DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
            return [float(v) for v in p.value]
        v = p.value
        return list(v) if not isinstance(v, (str, bool, int, float)) else v

    def _declare(self, name: str, typ: Any, default: Any, meta: Mapping[str, Any],
                 read_only: bool) -> Any:
        self.claimed.add(name)
        ptype = _ros_type(typ)[0]
        desc = descriptor(name, typ, meta, read_only)
        given = self._override(name, ptype)
        value = given if given is not None else default
        try:
            if value is dataclasses.MISSING:
                p = self.node.declare_parameter(name, ptype, desc)
            else:
                p = self.node.declare_parameter(name, value, desc, ignore_override=True)
        except InvalidParameterTypeException as exc:
            raise ParameterError(f"parameter '{name}' has the wrong type: {exc}") from exc
        except InvalidParameterValueException as exc:
            raise ParameterError(f"parameter '{name}' is out of range: {exc}") from exc
        if p.type_ == Parameter.Type.NOT_SET:
            return dataclasses.MISSING
        v = p.value
        return list(v) if not isinstance(v, (str, bool, int, float)) else v


SIM_TIME_REASON = ("the cell's nodes run on wall time (their timers and timeouts); the sim "
                   "time is in their messages' stamps and on /clock")


def refuse_sim_time(node: Node) -> None:
    """rclpy declares `use_sim_time` on every node, and true would switch its ROS clock to
    /clock, which no node of the cell reads (it ticks per sample, and between runs at the
    plant's idle rate): true is refused at start (ParameterError) and by `ros2 param set`."""
    if node.get_parameter("use_sim_time").value is not False:
        raise ParameterError(f"parameter 'use_sim_time' = true is refused: {SIM_TIME_REASON}")

    def check(params: list[Parameter]) -> SetParametersResult:
        if any(p.name == "use_sim_time" and p.value is not False for p in params):
            return SetParametersResult(successful=False, reason="use_sim_time = true is "
                                       f"refused: {SIM_TIME_REASON}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def make_node(name: str, context: Any, args: list[str] | None = None,
              managed: bool = False) -> tuple[Node, NodeParameters]:
    """A node whose command-line parameter values are read through NodeParameters.

    `args`: the node's own `--ros-args ...` (as a component container passes them): they
    come before the process's global arguments, which still apply (remapping, namespace).
    `managed`: a lifecycle node (scara_common.ros_lifecycle.ManagedNode)."""
    if managed:
        from scara_common.ros_lifecycle import ManagedNode

        node: Node = ManagedNode(name, context, args)
    else:
        node = Node(name, context=context, cli_args=args,
                    automatically_declare_parameters_from_overrides=True)
    try:
        refuse_sim_time(node)
    except ParameterError:
        node.destroy_node()
        raise
    return node, NodeParameters(node)
