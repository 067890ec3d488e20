"""The precomputed fuzzy surface: exact inference on a grid, linear on triangles.

`FuzzyConfig.evaluation = 'surface'` (the 1 kHz default) evaluates the exact Mamdani
surface (inference.py) once on a grid of the fuzzy input domain and interpolates linearly
on triangles whose edges follow the surface's kinks (src/scara_control/docs/fuzzy.md).
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scara_control.fuzzy.inference import MamdaniInference
from scara_control.fuzzy.rules import HALF_WIDTH

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SurfaceTable:
    """Triangle planes of the surface. Rows 2 c + t (cell c, triangle t) of `planes` hold
    [c0 (2), ca (2), cb (2)] with y = c0 + ca a + cb b, (a, b) the position in the cell and
    y = (dKp, dKd) on the fuzzy domain; `main[c]`: cell c is cut along a = b."""

    resolution: int  # grid intervals per unit of the fuzzy domain
    planes: Array  # (2 cells^2, 6)
    main: NDArray[np.bool_]  # (cells^2,)

    @property
    def cells(self) -> int:
        """Grid intervals per axis."""
        return int(2 * HALF_WIDTH) * self.resolution

    def at(self, u: Array, v: Array) -> Array:
        """Interpolated fuzzy-domain outputs (R, 2) (dKp, dKd) at fuzzy inputs u, v (R,)."""
        gu = (np.asarray(u) + HALF_WIDTH) * self.resolution
        gv = (np.asarray(v) + HALF_WIDTH) * self.resolution
        cells = self.cells
        top = cells - 1
        iu = np.minimum(gu.astype(np.int64), top)
        iv = np.minimum(gv.astype(np.int64), top)
        a, b = gu - iu, gv - iv
        cell = iu * cells + iv
        upper = np.where(self.main[cell], b > a, a + b > 1.0)
        p = self.planes[2 * cell + upper]  # (R, 6)
        return p[:, 0:2] + a[:, None] * p[:, 2:4] + b[:, None] * p[:, 4:6]


_TABLES: dict[tuple[Any, ...], SurfaceTable] = {}  # built once per process and key


def surface_table(inference: MamdaniInference, res: int) -> SurfaceTable:
    """`build_surface_table`, cached per process and on disk (`cache_dir()`): the key holds
    everything the table depends on (rules, sets, output points, resolution and the source
    of the fuzzy modules), the build is deterministic and the table read-only, so a cached
    table is the one a fresh build gives, bit for bit (tested). Saves the ~1.7 s build at
    every controller start; an unreadable cache file is rebuilt."""
    key = (inference.rules, inference.sets, inference.output_points, res)
    hit = _TABLES.get(key)
    if hit is None:
        path = cache_dir() / f"surface_{_digest(key)}.npz"
        hit = _load(path, res)
        if hit is None:
            hit = build_surface_table(inference, res)
            _save(path, hit)
        _TABLES[key] = hit
    return hit


def cache_dir() -> Path:
    """$SCARA_CACHE_DIR, else $XDG_CACHE_HOME/scara_cell, else ~/.cache/scara_cell."""
    if os.environ.get("SCARA_CACHE_DIR"):
        return Path(os.environ["SCARA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "scara_cell"


def _digest(key: tuple[Any, ...]) -> str:
    h = hashlib.sha256(repr(key).encode())
    h.update(np.__version__.encode())
    for mod in ("inference.py", "rules.py", "surface.py"):
        h.update((Path(__file__).parent / mod).read_bytes())
    return h.hexdigest()[:32]


def _load(path: Path, res: int) -> SurfaceTable | None:
    try:
        with np.load(path) as f:
            planes, main = f["planes"], f["main"]
        n = (int(2 * HALF_WIDTH) * res) ** 2
        if planes.shape == (2 * n, 6) and main.shape == (n,) and np.isfinite(planes).all():
            planes.setflags(write=False)
            main.setflags(write=False)
            return SurfaceTable(res, planes, main)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        pass
    return None


def _save(path: Path, table: SurfaceTable) -> None:
    """Write atomically; a cache that cannot be written is no error."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
        np.savez(tmp, planes=table.planes, main=table.main)
        os.replace(tmp, path)
    except OSError:
        pass


def build_surface_table(inference: MamdaniInference, res: int) -> SurfaceTable:
    """The SurfaceTable of `inference` at `res` grid intervals per unit of [-3, 3].

    Nodes: u, v = -3 + i / res. Each grid cell is cut along the diagonal that follows the
    surface's kinks (lines tu = tv in the unit cell's lower-left and upper-right quarters,
    tu + tv = 1 in the others, tu, tv = fractional parts), so the interpolation is linear
    on the pieces where the surface is smooth.
    """
    cells = int(2 * HALF_WIDTH) * res
    nodes = np.linspace(-HALF_WIDTH, HALF_WIDTH, cells + 1)
    uu, vv = (g.ravel() for g in np.meshgrid(nodes, nodes, indexing="ij"))
    f = np.empty((uu.size, 2))
    chunk = 2048  # bounds the (R, 4, output_points) temporaries of evaluate
    for t in range(2):
        for c in range(0, uu.size, chunk):
            s = slice(c, c + chunk)
            f[s, t] = inference.evaluate(uu[s], vv[s], np.full(uu[s].size, t))
    f = f.reshape(cells + 1, cells + 1, 2)
    f00, f10, f01, f11 = f[:-1, :-1], f[1:, :-1], f[:-1, 1:], f[1:, 1:]
    idx = np.arange(cells)
    low = (idx % res) < res // 2
    main = (low[:, None] == low[None, :])  # (cells, cells): cut along a = b
    planes = np.empty((cells, cells, 2, 3, 2))
    # main cut: lower triangle a >= b, upper a < b
    m0 = (f00, f10 - f00, f11 - f10)
    m1 = (f00, f11 - f01, f01 - f00)
    # anti cut: lower triangle a + b <= 1, upper a + b > 1
    a0 = (f00, f10 - f00, f01 - f00)
    a1 = (f01 + f10 - f11, f11 - f01, f11 - f10)
    for t, (pm, pa) in enumerate(((m0, a0), (m1, a1))):
        for c in range(3):
            planes[:, :, t, c] = np.where(main[:, :, None], pm[c], pa[c])
    flat_planes, flat_main = planes.reshape(2 * cells * cells, 6), main.ravel()
    flat_planes.flags.writeable = flat_main.flags.writeable = False  # shared: read-only
    return SurfaceTable(res, flat_planes, flat_main)


