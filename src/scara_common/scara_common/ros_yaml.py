"""Parameter YAML read as ROS 2 reads it (rcl_yaml_param_parser, `get_value` in parse.c).

PyYAML's YAML 1.1 resolver disagrees with rcl on plain scalars: it reads `5e-2` as a
string and `8_388_608` or `0b11` as integers, where rcl reads a double, a string and a
string. rcl's rule per plain (unquoted) scalar: one of Y y yes Yes YES true True TRUE on On
ON (or the N/no/false/off set) is a bool; else a full `strtol(value, 0)` parse (decimal,
0x hex, 0 octal; int64 range) an integer; else a full `strtod` parse (or .nan / .inf) a
double; else a string. strtol and strtod are the C library's own (ctypes), as rcl calls
them. Quoted scalars are strings; an empty plain scalar is refused; the
items of a sequence must all have one type. `load` applies that rule to every scalar, so
the launcher's check and the batch engine see exactly the values the nodes get.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import yaml

_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_SPECIAL = {".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan}
_SPECIAL.update({f"{s}.{w}": (-math.inf if s == "-" else math.inf)
                 for s in ("", "+", "-") for w in ("inf", "Inf", "INF")})
_LIBC = ctypes.CDLL(None, use_errno=True)
_LIBC.strtol.restype = ctypes.c_long
_LIBC.strtol.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p), ctypes.c_int]
_LIBC.strtod.restype = ctypes.c_double
_LIBC.strtod.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]


class RosYamlError(ValueError):
    """A document rcl would refuse (empty value, mixed sequence, nested sequence)."""


def _full(fn: Any, raw: bytes, *base: int) -> Any:
    """fn(raw, &end, *base) when it parses all of `raw` without ERANGE, else None (the
    C library's own strtol / strtod, as rcl calls them)."""
    buf = ctypes.create_string_buffer(raw)
    end = ctypes.c_char_p()
    ctypes.set_errno(0)
    value = fn(buf, ctypes.byref(end), *base)
    if ctypes.get_errno() != 0:
        return None
    used = ctypes.cast(end, ctypes.c_void_p).value - ctypes.addressof(buf)
    return value if 0 < used == len(raw) else None


def scalar(text: str, quoted: bool = False) -> Any:
    """The value rcl gives one scalar (`quoted`: written in quotes)."""
    if quoted:
        return text
    if text == "":
        raise RosYamlError("no value")
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raw = text.encode()
    if b"\0" in raw:
        return text
    i = _full(_LIBC.strtol, raw, 0)
    if i is not None:
        return int(i)
    d = _SPECIAL.get(text)
    if d is None:
        d = _full(_LIBC.strtod, raw)
    return float(d) if d is not None else text


def _at(where: str) -> str:
    return f"'{where}': " if where else ""


def _convert(node: yaml.Node, where: str) -> Any:
    if isinstance(node, yaml.ScalarNode):
        try:
            return scalar(node.value, node.style in ("'", '"'))
        except RosYamlError as exc:
            raise RosYamlError(f"{_at(where)}{exc} (line {node.start_mark.line + 1})"
                               ) from None
    if isinstance(node, yaml.SequenceNode):
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode):
                raise RosYamlError(f"{_at(where)}a sequence may hold only scalars (line "
                                   f"{item.start_mark.line + 1})")
            items.append(_convert(item, where))
        kinds = {type(v) for v in items}
        if len(kinds) > 1:
            raise RosYamlError(f"{_at(where)}sequence items of different types ("
                               f"{', '.join(sorted(k.__name__ for k in kinds))}): ROS "
                               "needs one type (write 1.0, not 1, among doubles)")
        return items
    out: dict[str, Any] = {}
    for key, value in node.value:
        name = str(key.value)
        out[name] = _convert(value, f"{where}.{name}" if where else name)
    return out


def load(text: str) -> Any:
    """The document in `text` with rcl's scalar types (None for an empty document)."""
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    return None if node is None else _convert(node, "")


class _Dumper(yaml.SafeDumper):
    """Writes every string quoted, so rcl (and `load`) read it back as a string."""


_Dumper.add_representer(str, lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s,
                                                             style="'"))


def dump(doc: Any) -> str:
    """YAML of `doc` that `load` (and so rcl) reads back as `doc`."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False)
