"""A node's parameter declarations, run with or without ROS (the launcher's up-front check).

`ParameterSource` is what a node's `declare(p)` function talks to: `declare_config`,
`declare_value`, `value`, `check_unknown`. `scara_common.ros_params.NodeParameters`
implements it on a live rclpy node; `FlatParameters` here implements it on the flat values
the node would be given (its params files read as rcl reads them, then the launcher's
`-p` values), with rclpy's checks: the declared type (an integer widens to a double, as
NodeParameters does), the descriptor's range, then `scara_common.config.build`. So the
launcher runs each node's own validation before any node starts.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Mapping, TypeVar

from scara_common.config import ParameterError, check_range, build

T = TypeVar("T")
MISSING = dataclasses.MISSING


def leaves(cls: type, prefix: str) -> list[tuple[str, Any, Any, typing.Mapping[str, Any]]]:
    """(name, annotation, default or MISSING, metadata) of every leaf field of cls."""
    hints = typing.get_type_hints(cls)
    out: list[tuple[str, Any, Any, typing.Mapping[str, Any]]] = []
    for f in dataclasses.fields(cls):
        typ = hints[f.name]
        if dataclasses.is_dataclass(typ):
            out += leaves(typ, f"{prefix}{f.name}.")
            continue
        default: Any = f.default
        if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        out.append((prefix + f.name, typ, default, f.metadata))
    return out


def value_type(default: Any) -> Any:
    """The annotation `declare_value` gives a standalone parameter with this default."""
    if isinstance(default, (list, tuple)):
        return list[str] if default and isinstance(default[0], str) else list[float]
    return type(default)


class ParameterSource:
    """The declaring half of a node's parameters; `_declare` is the backend's."""

    node_name = ""
    given: dict[str, Any]
    claimed: set[str]

    def value(self, name: str) -> Any:
        """The given value of `name`, or None."""
        raise NotImplementedError

    def _declare(self, name: str, typ: Any, default: Any, meta: Mapping[str, Any],
                 read_only: bool) -> Any:
        """Declare one parameter; its value (MISSING when required and not given)."""
        raise NotImplementedError

    def declare_config(self, cls: type[T], prefix: str = "") -> T:
        """Declare every field of `cls` (under `prefix`), read-only, and build `cls` from them.

        Raises ParameterError naming the parameter for a value of the wrong type or out of
        range, or a missing required value.
        """
        flat: dict[str, Any] = {}
        for name, typ, default, meta in leaves(cls, prefix):
            if isinstance(default, tuple):
                default = list(default)
            v = self._declare(name, typ, default, meta, True)
            if v is not MISSING:
                flat[name] = v
        return build(cls, flat, prefix)

    def declare_value(self, name: str, default: Any, description: str,
                      low: float | None = None, high: float | None = None,
                      live: str = "") -> Any:
        """Declare one standalone parameter (with range) and return its value.

        `live` = '' declares it read-only; otherwise it is settable and `live` says when a new
        value takes effect (appended to the description, e.g. 'at the next ~/reset').
        """
        meta = {"description": description + (f" (applied {live})" if live else ""),
                "low": low, "high": high}
        value = self._declare(name, value_type(default), default, meta, not live)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if (low is not None and value < low) or (high is not None and value > high):
                raise ParameterError(f"parameter '{name}' = {value} is out of range")
        return value

    def check_unknown(self) -> None:
        """ParameterError for a given value that nothing declared."""
        for name in sorted(set(self.given) - self.claimed):
            raise ParameterError(f"unknown parameter '{name}' for node '{self.node_name}'")


_NAMES = {bool: "a bool", int: "an integer", float: "a double", str: "a string"}
_PLURAL = {bool: "bools", int: "integers", float: "doubles", str: "strings"}


def _kind(v: Any) -> str:
    if isinstance(v, list):
        items = {type(x) for x in v}
        return f"a list of {_PLURAL.get(items.pop(), 'values')}" if len(items) == 1 else \
            "an empty list" if not v else "a mixed list"
    return _NAMES.get(type(v), type(v).__name__)


class FlatParameters(ParameterSource):
    """The values one node would be given, checked as rclpy declares them."""

    def __init__(self, node_name: str, given: Mapping[str, Any]) -> None:
        self.node_name = node_name
        self.given = dict(given)
        self.claimed: set[str] = set()

    def value(self, name: str) -> Any:
        return self.given.get(name)

    def _declare(self, name: str, typ: Any, default: Any, meta: Mapping[str, Any],
                 read_only: bool) -> Any:
        self.claimed.add(name)
        if name not in self.given:
            return default
        v = self.given[name]
        origin = typing.get_origin(typ)
        item = None
        if origin in (tuple, list):
            (item,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        want = f"a list of {_PLURAL[item]}" if item else _NAMES[typ]
        if item is float and isinstance(v, list) and v and \
                all(type(x) is int for x in v):
            v = [float(x) for x in v]  # INTEGER_ARRAY widens (NodeParameters._override)
        elif typ is float and type(v) is int:
            v = float(v)
        ok = (isinstance(v, list) and bool(v) and all(type(x) is item for x in v)) if item \
            else type(v) is typ
        if not ok:
            raise ParameterError(f"parameter '{name}' has the wrong type: {v!r} is "
                                 f"{_kind(v)}, expected {want}")
        check_range(name, v, meta)  # the descriptor's range (build's words)
        return v


PARAMS_DIR_DESCRIPTION = (
    "params folder (a run folder's params/: the files of each node, then overrides.yaml) "
    "that configure reads this node's values from, instead of its command-line "
    "parameters; '' = the command line. Settable only while unconfigured (the coordinator "
    "sets it for an experiment goal with overrides)")


def folder_parameters(folder: str, node: str, given: Mapping[str, Any] | None = None
                      ) -> FlatParameters:
    """The values node `node` reads from params folder `folder` (its files in the order of
    scara_common.paths.NODE_FILES, then overrides.yaml, as rcl layers --params-file), with
    `given` (the launcher's -p values) last: what `declare(p)` of a live node gets from its
    command line when started on that folder."""
    from pathlib import Path

    from scara_common import ros_yaml
    from scara_common.config import load_ros_params
    from scara_common.paths import NODE_FILES

    d = Path(folder)
    flat: dict[str, Any] = {}
    for f in [d / f"{n}.yaml" for n in NODE_FILES[node]] + [d / "overrides.yaml"]:
        if f.name == "overrides.yaml" and (not f.is_file() or not ros_yaml.load(
                f.read_text())):
            continue
        flat.update(load_ros_params(f, node))
    return FlatParameters(node, {**flat, **(given or {})})
