"""A sweep folder: results.parquet (one row per point and iteration), points/<hash>/
summary.json (the engine's summary of each point) and the sweep's own summary.json.

Every finished point is written at once; the table is rewritten whole through a temporary
file and a rename, so an interrupted sweep (Ctrl-C, a kill) leaves the last consistent
table. A point's summary.json is written before its rows: a row always has its summary.
A write that fails (a full disk, a quota, a read-only folder) is a SweepWriteError naming
the file; `reserve` keeps room on the disk for the sweep's last summary.json ("failed").
"""

from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from scara_common.files import atomic_write_text
from scara_control.engine import ENGINE_NAME, scenario_dict
from scara_control.metrics import SUMMARY_FILE, write_summary
from scara_study.sweep.point import ERROR, FAILED, OK, PointResult, summary_fields
from scara_study.sweep.spec import Point, Spec

TABLE_FILE = "results.parquet"
POINTS_DIR = "points"
KIND = "sweep"
RESERVE_FILE = ".space_reserve"  # dropped when a write fails, to finalise summary.json
METRICS = ("e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s", "e_true_max_deg",
           "e_true_rms_deg", "e_cont_max_deg", "e_cont_rms_deg")  # IterationErrors fields


class SweepFolderError(ValueError):
    """The output folder holds something other than this sweep's results."""


class SweepWriteError(OSError):
    """A file of the sweep folder could not be written (errno kept: ENOSPC, EDQUOT, ...);
    an OSError, not a ValueError: the spec and the folder were fine."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


@contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn an OSError while writing `path` into a one-line SweepWriteError."""
    try:
        yield
    except SweepWriteError:
        raise
    except OSError as exc:
        err = SweepWriteError(f"cannot write {path}: {exc.strerror or exc}")
        err.errno = exc.errno
        raise err from exc


def schema(spec: Spec, points: Sequence[Point]) -> pa.Schema:
    """Columns: point, law, draw, the swept parameters, iteration, status, reason, per
    metric its maximum over the joints and the joints 1-4, seconds and worker."""
    cols = [("point", pa.string()), ("law", pa.string()), ("draw", pa.int64())]
    for name in spec.parameter_names:
        vals = [p.values[name] for p in points]
        if all(isinstance(v, bool) for v in vals):
            typ = pa.bool_()
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            typ = pa.float64()
        else:
            typ = pa.string()  # JSON text of lists, strings, mixed
        cols.append((name, typ))
    cols += [("iteration", pa.int64()), ("status", pa.string()), ("reason", pa.string())]
    for m in METRICS:
        cols += [(m, pa.float64())] + [(f"{m}_{j}", pa.float64()) for j in range(1, 5)]
    cols += [("seconds", pa.float64()), ("worker", pa.string())]
    return pa.schema(cols)


def rows(res: PointResult, sch: pa.Schema) -> pa.Table:
    """The table rows of one point: one per iteration done (one row, iteration 0, when it
    failed before finishing any)."""
    p = res.point
    head: dict[str, Any] = {"point": p.key, "law": p.law, "draw": p.draw}
    for name in p.values:
        v = p.values[name]
        head[name] = json.dumps(v) if pa.types.is_string(sch.field(name).type) else v
    w = res.extra.get("worker", {})
    tail = {"status": res.status, "reason": res.reason, "seconds": res.seconds,
            "worker": f"{w.get('host', '')}:{w.get('pid', '')}"}
    out = []
    for it in res.iterations or [None]:
        row = {**head, **tail, "iteration": it.iteration if it else 0}
        for m in METRICS:
            vals = (getattr(it, m) if it else None) or (math.nan,) * 4
            row[m] = max(vals)
            row.update({f"{m}_{j}": v for j, v in enumerate(vals, 1)})
        out.append(row)
    return pa.Table.from_pylist(out, schema=sch)


class Store:
    """The results of one sweep in `folder`; refuses a folder of another sweep."""

    def __init__(self, folder: str | Path, spec: Spec, points: Sequence[Point]):
        self.folder = Path(folder)
        self.path = self.folder / TABLE_FILE
        self.schema = schema(spec, points)
        keys = {p.key for p in points}
        self.blocks: dict[str, pa.Table] = {}
        self.on_disk: set[str] = set()  # the points of the last table written
        if self.folder.exists() and any(self.folder.iterdir()):
            _check_sweep_folder(self.folder)
        if self.path.is_file():
            table = pq.read_table(self.path)
            if table.schema != self.schema:
                raise SweepFolderError(
                    f"{self.path} has other columns than this spec's ({', '.join(table.schema.names)}"
                    f" vs {', '.join(self.schema.names)}); write to another --out")
            for key in pc.unique(table["point"]).to_pylist():
                if key not in keys:
                    raise SweepFolderError(
                        f"{self.path} holds point {key}, which is not a point of this spec "
                        "(another spec, or changed params files); write to another --out")
                self.blocks[key] = table.filter(pc.equal(table["point"], key))
            self.on_disk = set(self.blocks)
        with writing(self.folder):
            self.folder.mkdir(parents=True, exist_ok=True)
        if not self.path.is_file():
            self.write()  # an empty table: there is always a consistent one

    def status(self, key: str) -> str | None:
        block = self.blocks.get(key)
        return None if block is None else block["status"][0].as_py()

    def finished(self) -> set[str]:
        """Points with a result that is a pure function of the point (ok or failed)."""
        return {k for k in self.blocks if self.status(k) in (OK, FAILED)}

    def add(self, res: PointResult, flush: bool = True) -> None:
        """Write the point's summary.json, then its rows into the table (atomically; with
        flush False the table is rewritten at the next `write`: a crash before it only
        costs re-running those points on resume)."""
        p = res.point
        with writing(self.folder / POINTS_DIR / p.key / SUMMARY_FILE):
            write_summary(self.folder / POINTS_DIR / p.key, p.law, ENGINE_NAME, res.dt,
                          res.samples, scenario_dict(p.config), res.iterations,
                          summary_fields(res))
        self.blocks[p.key] = rows(res, self.schema)
        if flush:
            self.write()

    def write(self) -> None:
        table = pa.concat_tables(list(self.blocks.values())) if self.blocks else \
            self.schema.empty_table()
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            with writing(self.path):
                pq.write_table(table, tmp)
                with open(tmp, "rb") as fh:
                    os.fsync(fh.fileno())
                os.replace(tmp, self.path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self.on_disk = set(self.blocks)

    def reserve(self, nbytes: int) -> None:
        """Hold `nbytes` of the disk in RESERVE_FILE (SweepWriteError when there is no
        room even for that)."""
        path = self.folder / RESERVE_FILE
        with writing(path), open(path, "wb") as fh:
            fh.write(bytes(nbytes))  # written, not sparse: the blocks are really taken
            fh.flush()
            os.fsync(fh.fileno())

    def release(self) -> None:
        (self.folder / RESERVE_FILE).unlink(missing_ok=True)

    def counts(self, keys: Any = None) -> dict[str, int]:
        """ok / failed / error over the points in memory (or over `keys`)."""
        out = {OK: 0, FAILED: 0, ERROR: 0}
        for k in self.blocks if keys is None else keys:
            out[self.status(k)] += 1
        return out


def _check_sweep_folder(folder: Path) -> None:
    f = folder / SUMMARY_FILE
    try:
        kind = json.loads(f.read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None
    if kind != KIND:
        raise SweepFolderError(f"{folder} is not empty and holds no sweep summary.json; "
                               "write to a new or empty --out")


def previous_calls(folder: Path) -> list[dict[str, Any]]:
    """The 'calls' of the sweep summary.json already in `folder` ([] without one)."""
    try:
        doc = json.loads((folder / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        return []
    calls = doc.get("calls") if isinstance(doc, dict) else None
    return list(calls) if isinstance(calls, list) else []


def write_sweep_summary(folder: Path, doc: Mapping[str, Any]) -> Path:
    with writing(folder / SUMMARY_FILE):
        return atomic_write_text(folder / SUMMARY_FILE,
                                 json.dumps({"kind": KIND, **doc}, indent=2) + "\n")
