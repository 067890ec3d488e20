"""ROS adapter: declare a config dataclass's param() fields as ROS parameters and read them back.

Each leaf field becomes a parameter with a ParameterDescriptor (description with unit, and a
FloatingPointRange / IntegerRange where the field has bounds), so `ros2 param describe`
shows it and `ros2 param set` enforces it. Values come from the node's --params-file
overrides; `scara_sim.config.build` then validates them exactly as the batch engine does.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Iterable, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from scara_sim.config import ParameterError, build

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


def descriptor(name: str, typ: Any, meta: typing.Mapping[str, Any]) -> ParameterDescriptor:
    """ParameterDescriptor of one field: description [unit], range, choices."""
    ptype, item = _ros_type(typ)
    text = meta.get("description", "")
    if meta.get("unit"):
        text += f" [{meta['unit']}]"
    d = ParameterDescriptor(name=name, type=ptype.value, description=text)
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


def _coerce_override(node: Node, name: str, ptype: Parameter.Type) -> None:
    """YAML writes 0 for 0.0 and [1, 2] for [1.0, 2.0]: widen such overrides to doubles."""
    overrides = node._parameter_overrides  # rclpy keeps --params-file values here
    p = overrides.get(name)
    if p is None:
        return
    if ptype == Parameter.Type.DOUBLE and p.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(p.value))
    elif ptype == Parameter.Type.DOUBLE_ARRAY and p.type_ == Parameter.Type.INTEGER_ARRAY:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                    [float(v) for v in p.value])


def declare_config(node: Node, cls: type[T], prefix: str = "") -> T:
    """Declare every field of `cls` (under `prefix`) on `node` and build `cls` from them.

    Raises ParameterError naming the parameter for a value of the wrong type or out of
    range, a missing required value, or (via `check_unknown`) an undeclared name.
    """
    flat: dict[str, Any] = {}
    for name, typ, default, meta in _leaves(cls, prefix):
        ptype, _ = _ros_type(typ)
        _coerce_override(node, name, ptype)
        desc = descriptor(name, typ, meta)
        try:
            if default is dataclasses.MISSING:
                p = node.declare_parameter(name, ptype, desc)
            else:
                value = list(default) if isinstance(default, tuple) else default
                p = node.declare_parameter(name, value, desc)
        except InvalidParameterTypeException as exc:
            raise ParameterError(f"parameter '{name}' has the wrong type: {exc}") from exc
        except InvalidParameterValueException as exc:
            raise ParameterError(f"parameter '{name}' is out of range: {exc}") from exc
        if p.type_ != Parameter.Type.NOT_SET:
            v = p.value
            flat[name] = list(v) if not isinstance(v, (str, bool, int, float)) else v
    return build(cls, flat, prefix)


def check_unknown(node: Node, prefixes: Iterable[str] = ("",)) -> None:
    """ParameterError for a --params-file value under `prefixes` that nothing declared."""
    declared = set(node._parameters)
    for name in sorted(node._parameter_overrides):
        if name == "use_sim_time" or name in declared:
            continue
        if any(name.startswith(p) for p in prefixes):
            raise ParameterError(f"unknown parameter '{name}' for node '{node.get_name()}'")


def declare_value(node: Node, name: str, default: Any, description: str,
                  low: float | None = None, high: float | None = None) -> Any:
    """Declare one standalone parameter (with range) and return its value."""
    typ = type(default) if not isinstance(default, (list, tuple)) else list[float]
    if isinstance(default, (list, tuple)) and default and isinstance(default[0], str):
        typ = list[str]
    _coerce_override(node, name, _ros_type(typ)[0])
    desc = descriptor(name, typ, {"description": description, "low": low, "high": high})
    try:
        value = node.declare_parameter(name, default, desc).value
    except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
        raise ParameterError(f"parameter '{name}': {exc}") from exc
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if (low is not None and value < low) or (high is not None and value > high):
            raise ParameterError(f"parameter '{name}' = {value} is out of range")
    return value
