"""ILC memory: the learned, per-sample state carried from one iteration to the next.

An explicit object so the ROS controller can save it after an iteration and resume from
it. It holds named arrays of shape (N, m) (e.g. 'u' for a learned feedforward torque,
'gamma' for the adaptive parameters of Eq. 10) and the number of completed iterations.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from scara_common.config import ParameterError

Array = NDArray[np.float64]


class ILCMemoryError(ValueError):
    """Malformed memory contents or memory file."""


class ILCMemory:
    """Named (N, m) float arrays plus metadata; `iterations` counts learning updates."""

    def __init__(self, controller: str, samples: int, arrays: Mapping[str, Array],
                 iterations: int = 0) -> None:
        if samples < 1:
            raise ILCMemoryError(f"memory needs at least one sample, got {samples}")
        self.controller = str(controller)
        self.samples = int(samples)
        self.iterations = int(iterations)
        self._arrays: dict[str, Array] = {}
        for name, a in arrays.items():
            self.set(name, a)

    @classmethod
    def zeros(cls, controller: str, samples: int, shapes: Mapping[str, int]) -> "ILCMemory":
        return cls(controller, samples, {k: np.zeros((samples, m)) for k, m in shapes.items()})

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(sorted(self._arrays))

    def get(self, name: str) -> Array:
        """The stored array (a live view: controllers update it in place)."""
        try:
            return self._arrays[name]
        except KeyError:
            raise ILCMemoryError(f"memory has no array '{name}' (has: "
                               f"{', '.join(self.names) or 'none'})") from None

    def set(self, name: str, value: Array) -> None:
        a = np.array(value, dtype=float)
        if a.ndim != 2 or a.shape[0] != self.samples:
            raise ILCMemoryError(f"memory array '{name}' must have shape ({self.samples}, m), "
                               f"got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ILCMemoryError(f"memory array '{name}' is not finite")
        self._arrays[name] = a

    def copy(self) -> "ILCMemory":
        return ILCMemory(self.controller, self.samples, self._arrays, self.iterations)

    def equals(self, other: "ILCMemory") -> bool:
        return (self.controller == other.controller and self.samples == other.samples
                and self.iterations == other.iterations and self.names == other.names
                and all(np.array_equal(self._arrays[k], other._arrays[k]) for k in self.names))

    def save(self, path: str | Path) -> Path:
        """Write a .npz (arrays + JSON metadata); returns the path written."""
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_suffix(".npz")
        p.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps({"controller": self.controller, "samples": self.samples,
                           "iterations": self.iterations, "names": list(self.names)})
        tmp = p.with_name(p.stem + ".tmp.npz")
        np.savez(tmp, __meta__=np.array(meta), **{f"a_{k}": v for k, v in self._arrays.items()})
        tmp.replace(p)
        return p

    @classmethod
    def load(cls, path: str | Path, controller: str | None = None,
             samples: int | None = None) -> "ILCMemory":
        """Read a file written by `save`; optionally check controller name and samples."""
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                arrays = {k: z[f"a_{k}"] for k in meta["names"]}
        except (OSError, KeyError, ValueError) as exc:
            raise ILCMemoryError(f"cannot read ILC memory {p}: {exc}") from exc
        mem = cls(meta["controller"], int(meta["samples"]), arrays, int(meta["iterations"]))
        if controller is not None and mem.controller != controller:
            raise ILCMemoryError(f"ILC memory {p} belongs to controller '{mem.controller}', "
                               f"not '{controller}'")
        if samples is not None and mem.samples != samples:
            raise ILCMemoryError(f"ILC memory {p} has {mem.samples} samples, expected {samples}")
        return mem


def check_memory_file(path: str) -> None:
    """ParameterError unless a file can be written at `path` (its folder is made if need
    be, and a scratch file written and removed there: the real test, for root too)."""
    if not path:
        return
    p = Path(path)
    if p.is_dir():
        raise ParameterError(f"parameter 'memory.file' = {path!r} is a folder")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p.parent, prefix=f".{p.name}.", suffix=".check"):
            pass
    except OSError as exc:
        raise ParameterError(f"parameter 'memory.file' = {path!r}: cannot write there "
                             f"({exc.strerror or exc})") from exc
