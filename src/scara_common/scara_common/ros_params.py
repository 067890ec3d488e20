"""ROS adapter: declare a config dataclass's param() fields as ROS parameters and read them back.

Each leaf field becomes a parameter with a ParameterDescriptor (description with unit, and a
FloatingPointRange / IntegerRange where the field has bounds), so `ros2 param describe`
shows it. Configuration is read once at start, so every such parameter is `read_only` and
`ros2 param set` is refused with that reason; the few parameters a node applies live say when
in their description. Values come from the node's --params-file / -p overrides, read through
rclpy's public API (`NodeParameters`); `scara_common.config.build` then validates them exactly
as the batch engine does.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from scara_common.config import ParameterError, build

T = TypeVar("T")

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


def _leaves(cls: type, prefix: str) -> list[tuple[str, Any, Any, typing.Mapping[str, Any]]]:
    """(name, annotation, default or MISSING, metadata) of every leaf field of cls."""
    hints = typing.get_type_hints(cls)
    out: list[tuple[str, Any, Any, typing.Mapping[str, Any]]] = []
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        if dataclasses.is_dataclass(typ):
            out += _leaves(typ, f"{prefix}{f.name}.")
            continue
        default: Any = f.default
        if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        out.append((prefix + f.name, typ, default, f.metadata))
    return out


# parameters every rclpy node declares itself (an override of them is rclpy's business)
BUILTIN = ("use_sim_time", "start_type_description_service")


class NodeParameters:
    """The values given to a node on its command line (--params-file, -p), public API only.

    The node is created with `automatically_declare_parameters_from_overrides=True`; this
    takes those values and undeclares them again, so that each can be declared properly (with
    its descriptor) by `declare_config` / `declare_value`. `check_unknown` then refuses a
    value that nothing declared.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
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

    def _declare(self, name: str, ptype: Parameter.Type, default: Any,
                 desc: ParameterDescriptor) -> Parameter:
        self.claimed.add(name)
        given = self._override(name, ptype)
        value = given if given is not None else default
        try:
            if value is dataclasses.MISSING:
                return self.node.declare_parameter(name, ptype, desc)
            return self.node.declare_parameter(name, value, desc, ignore_override=True)
        except InvalidParameterTypeException as exc:
            raise ParameterError(f"parameter '{name}' has the wrong type: {exc}") from exc
        except InvalidParameterValueException as exc:
            raise ParameterError(f"parameter '{name}' is out of range: {exc}") from exc

    def declare_config(self, cls: type[T], prefix: str = "") -> T:
        """Declare every field of `cls` (under `prefix`), read-only, and build `cls` from them.

        Raises ParameterError naming the parameter for a value of the wrong type or out of
        range, or a missing required value.
        """
        flat: dict[str, Any] = {}
        for name, typ, default, meta in _leaves(cls, prefix):
            ptype, _ = _ros_type(typ)
            if isinstance(default, tuple):
                default = list(default)
            p = self._declare(name, ptype, default, descriptor(name, typ, meta))
            if p.type_ != Parameter.Type.NOT_SET:
                v = p.value
                flat[name] = list(v) if not isinstance(v, (str, bool, int, float)) else v
        return build(cls, flat, prefix)

    def declare_value(self, name: str, default: Any, description: str,
                      low: float | None = None, high: float | None = None,
                      live: str = "") -> Any:
        """Declare one standalone parameter (with range) and return its value.

        `live` = '' declares it read-only; otherwise it is settable and `live` says when a new
        value takes effect (appended to the description, e.g. 'at the next ~/reset').
        """
        typ: Any = type(default)
        if isinstance(default, (list, tuple)):
            typ = list[str] if default and isinstance(default[0], str) else list[float]
        meta = {"description": description + (f" (applied {live})" if live else ""),
                "low": low, "high": high}
        desc = descriptor(name, typ, meta, read_only=not live)
        value = self._declare(name, _ros_type(typ)[0], default, desc).value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if (low is not None and value < low) or (high is not None and value > high):
                raise ParameterError(f"parameter '{name}' = {value} is out of range")
        return value

    def check_unknown(self) -> None:
        """ParameterError for a given value that nothing declared."""
        for name in sorted(set(self.given) - self.claimed):
            raise ParameterError(f"unknown parameter '{name}' for node '{self.node.get_name()}'")


def make_node(name: str, context: Any, args: list[str] | None = None
              ) -> tuple[Node, NodeParameters]:
    """A node whose command-line parameter values are read through NodeParameters.

    `args`: the node's own `--ros-args ...` (as a component container passes them): they
    come before the process's global arguments, which still apply (remapping, namespace)."""
    node = Node(name, context=context, cli_args=args,
                automatically_declare_parameters_from_overrides=True)
    return node, NodeParameters(node)
