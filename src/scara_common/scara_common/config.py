"""Typed configuration: frozen dataclasses built from ROS 2 parameter YAML files.

One source for nodes and batch engine: a `params/*.yaml` file in the ROS 2 format
(`node_name: ros__parameters: {...}`, with `/**` for parameters shared by all nodes).
Nested mappings flatten to dotted names (`robot.a_x`), as rclpy does.

Each dataclass field carries its description, unit and range in `field(metadata=...)`,
so nodes can declare ROS parameters with a ParameterDescriptor from the same source.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import typing
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

T = TypeVar("T")


class ParameterError(ValueError):
    """A parameter file or value is malformed, missing or out of range."""


def param(default: Any, description: str, unit: str = "", low: float | None = None,
          high: float | None = None, choices: tuple[str, ...] | None = None) -> Any:
    """A dataclass field with the metadata a ROS ParameterDescriptor needs."""
    meta = {"description": description, "unit": unit, "low": low, "high": high,
            "choices": choices}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings to dotted names: {'a': {'b': 1}} -> {'a.b': 1}."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


@functools.lru_cache(maxsize=64)
def _parse_yaml(text: str) -> Any:
    """The document with rcl's scalar types (scara_common.ros_yaml: `5e-2` is a double,
    `8_388_608` a string, as the nodes get them), memoised by the text (a sweep resolves
    hundreds of points from the same few files; callers get a deep copy)."""
    from scara_common.ros_yaml import load

    return load(text)


def load_ros_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """Flat parameters of `node_name` from a ROS 2 params file (`/**` merged first)."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"parameter file not found: {path}")
    from scara_common.ros_yaml import RosYamlError

    try:
        doc = copy.deepcopy(_parse_yaml(path.read_bytes().decode("utf-8")))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"parameter file {path} is not UTF-8 text (byte {exc.start})"
                             ) from None
    except yaml.YAMLError as exc:
        first = str(exc).replace("\n", " ")
        raise ParameterError(f"parameter file {path} is not valid YAML: {first}") from None
    except RosYamlError as exc:
        raise ParameterError(f"parameter file {path}: {exc}") from None
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: expected a mapping of node names")
    out: dict[str, Any] = {}
    for key in ("/**", node_name, "/" + node_name):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(f"{path}: section '{key}' has no 'ros__parameters'")
        body = section["ros__parameters"] or {}
        if not isinstance(body, Mapping):
            raise ParameterError(f"{path}: '{key}.ros__parameters' must be a mapping")
        out.update(flatten(body))
    return out


def _coerce(name: str, value: Any, typ: Any) -> Any:
    origin = typing.get_origin(typ)
    if typ is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{name}' must be a bool, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"parameter '{name}' must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"parameter '{name}' must be finite, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ParameterError(f"parameter '{name}' must be a string, got {value!r}")
        return value
    if origin in (tuple, list):
        (item,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{name}' must be a list, got {value!r}")
        items = [_coerce(f"{name}[{i}]", v, item) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    raise TypeError(f"unsupported parameter type {typ!r} for '{name}'")


def check_range(name: str, value: Any, meta: Mapping[str, Any]) -> None:
    """ParameterError unless value (or each entry) is within the descriptor's low/high
    and among its choices (`meta`: a param(...) field's metadata)."""
    low, high, choices = meta.get("low"), meta.get("high"), meta.get("choices")
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if low is not None and v < low:
                raise ParameterError(f"parameter '{name}' = {v} is below its minimum {low}")
            if high is not None and v > high:
                raise ParameterError(f"parameter '{name}' = {v} is above its maximum {high}")
    if choices is not None and value not in choices:
        raise ParameterError(
            f"parameter '{name}' = {value!r} is not one of: {', '.join(choices)}")


def build(cls: type[T], params: Mapping[str, Any], prefix: str = "",
          strict: bool = True, require_all: bool = False) -> T:
    """Build frozen dataclass `cls` from flat `params` under `prefix` (e.g. 'robot.').

    Missing names take the field default (or are an error with `require_all`); a field
    without a default is always required. With `strict`, unknown names under the prefix
    are an error naming them.
    """
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        typ = hints[f.name]
        if dataclasses.is_dataclass(typ):
            kwargs[f.name] = build(typ, params, name + ".", strict, require_all)
            continue
        if name in params:
            value = _coerce(name, params[name], typ)
        elif require_all or (f.default is dataclasses.MISSING
                             and f.default_factory is dataclasses.MISSING):  # type: ignore[misc]
            raise ParameterError(f"missing required parameter '{name}'")
        else:
            continue
        check_range(name, value, f.metadata)
        kwargs[f.name] = value
    if strict and prefix:
        known = {prefix + n for n in field_names(cls)}
        unknown = sorted(k for k in params if k.startswith(prefix) and k not in known)
        if unknown:
            raise ParameterError(f"unknown parameter '{unknown[0]}'")
    obj = cls(**kwargs)
    for f in dataclasses.fields(cls):
        if not dataclasses.is_dataclass(hints[f.name]):
            check_range(prefix + f.name, getattr(obj, f.name), f.metadata)
    return obj


def field_names(cls: type) -> list[str]:
    """Dotted names of all leaf fields of dataclass `cls`."""
    hints = typing.get_type_hints(cls)
    out: list[str] = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out += [f"{f.name}.{n}" for n in field_names(hints[f.name])]
        else:
            out.append(f.name)
    return out


def leaf_fields(obj: Any, prefix: str = "") -> list[tuple[str, Any, Mapping[str, Any]]]:
    """(dotted name, value, metadata) of every leaf field of a dataclass instance."""
    out: list[tuple[str, Any, Mapping[str, Any]]] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out += leaf_fields(value, f"{prefix}{f.name}.")
        else:
            out.append((prefix + f.name, value, f.metadata))
    return out


def to_dict(obj: Any) -> dict[str, Any]:
    """Nested plain-dict form of a config dataclass (for summary.json)."""
    return dataclasses.asdict(obj)


def check_fields(obj: Any, prefix: str = "") -> None:
    """Range/choice checks of every leaf field (for `__post_init__` of direct construction)."""
    for name, value, meta in leaf_fields(obj, prefix):
        check_range(name, value, meta)
