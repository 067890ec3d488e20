"""float64 arrays inside JSON reports (a node's Trigger answer): every bit kept, compact.

    pack(a) -> {"shape": [...], "f8": "<base64 of little-endian float64>"}; unpack(d) -> a
"""

from __future__ import annotations

import base64
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray


class PackError(ValueError):
    """A packed array that does not decode to its stated shape."""


def pack(a: Any) -> dict[str, Any]:
    """The array as a JSON-ready dict (little-endian float64, base64)."""
    arr = np.ascontiguousarray(a, dtype="<f8")
    return {"shape": list(arr.shape), "f8": base64.b64encode(arr.tobytes()).decode("ascii")}


def unpack(d: Mapping[str, Any]) -> NDArray[np.float64]:
    """The array `pack` made; PackError when the bytes do not fit the shape."""
    try:
        shape = tuple(int(n) for n in d["shape"])
        raw = base64.b64decode(d["f8"], validate=True)
    except (KeyError, TypeError, ValueError) as exc:
        raise PackError(f"not a packed array: {exc}") from exc
    if len(raw) != 8 * int(np.prod(shape, dtype=np.int64)):
        raise PackError(f"packed array of {len(raw)} bytes does not have shape {shape}")
    return np.frombuffer(raw, dtype="<f8").reshape(shape).astype(float)
