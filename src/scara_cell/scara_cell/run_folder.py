"""Run folders and the parameters a run's nodes get (the launcher's file side)."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

from scara_common.paths import source_root
from scara_cell.processes import CellLaunchError


def default_run_dir(kind: str = "ros") -> Path:
    base = (source_root() or Path.cwd()) / "runs"
    stamp = time.strftime("%Y%m%d_%H%M%S")
    for i in range(1000):
        d = base / f"{kind}_{stamp}_{os.getpid()}" if i == 0 else \
            base / f"{kind}_{stamp}_{os.getpid()}_{i}"
        try:
            d.mkdir(parents=True)
            return d
        except FileExistsError:
            continue
    raise CellLaunchError(f"no free run folder name under {base}")


RUN_MARKERS = ("summary.json", "params", "bags", "logs", "errors.csv", "batch")


def prepare_run_dir(out: str | None, force: bool) -> Path:
    """A new, empty run folder: `out` (refused when it exists and is not empty, unless
    `force` and it is a run folder, then cleared) or a unique default name."""
    if not out:
        return default_run_dir()
    d = Path(out).expanduser().absolute()
    if d.exists() and not d.is_dir():
        raise CellLaunchError(f"--out {d} exists and is not a folder")
    if d.is_dir() and any(d.iterdir()):
        if not force:
            raise CellLaunchError(f"--out {d} exists and is not empty: choose another "
                                  "folder, or --force to replace that run")
        entries = {e.name for e in d.iterdir()}
        if not entries & set(RUN_MARKERS) or entries - set(RUN_MARKERS) - {".partial"}:
            raise CellLaunchError(f"--force: {d} does not look like a run folder (it holds "
                                  f"{', '.join(sorted(entries)[:5])}); not clearing it")
        for e in d.iterdir():
            shutil.rmtree(e) if e.is_dir() else e.unlink()
    d.mkdir(parents=True, exist_ok=True)
    return d


def write_params(out: Path, source: Path, sets: dict[str, Any]) -> Path:
    from scara_control.overrides import write_run_params

    return write_run_params(source, out / "params", sets).parent


def check_params(params: Path, iterations: int, mode: str = "lockstep",
                 experiment: bool = True) -> tuple[Any, str]:
    """Everything a node or the batch engine would refuse in the run's params, before any
    node starts (scara_cell.preflight); (StabilityReport, warning)."""
    from scara_cell.preflight import check_params as check

    return check(params, iterations, mode, experiment)


def state_dir(domain: int, namespace: str = "") -> Path:
    """Params and logs of a start_cell.sh cell (runs/cell_<domain>[_<namespace>])."""
    flat = namespace.strip("/").replace("/", "__")
    return (source_root() or Path.cwd()) / "runs" / (f"cell_{domain}_{flat}" if flat else
                                                    f"cell_{domain}")


def mark_failed(out: Path, reason: str) -> None:
    """summary.json: status failed with `reason` (the coordinator wrote the rest)."""
    from scara_common.files import atomic_write_text

    shutil.rmtree(out / "bags" / ".partial", ignore_errors=True)  # the unfinished bag
    path = out / "summary.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    doc.pop("interrupted", None)
    doc.update(complete=False, status="failed", failed=reason)
    atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=True) + "\n")
