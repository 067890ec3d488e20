"""Parameter sweeps of the batch engine on Dask: specs, points, the results table, reports.

    python -m scara_study.sweep SPEC.yaml --out DIR [--workers N | --scheduler ADDR]
    python -m scara_study.sweep report DIR
    python -m scara_study.sweep study DIR --docs docs

See docs/sweeps.md and params/sweeps/*.yaml.
"""

from scara_study.sweep.point import ERROR, FAILED, OK, PointResult, run_point
from scara_study.sweep.runner import Outcome, default_workers, run_sweep
from scara_study.sweep.spec import (Point, Spec, SweepSpecError, expand, load_spec,
                                      parse_spec, point_key, resolved_params)
from scara_study.sweep.store import TABLE_FILE, Store, SweepFolderError, SweepWriteError

__all__ = ["ERROR", "FAILED", "OK", "Outcome", "Point", "PointResult", "Spec", "Store",
           "SweepFolderError", "SweepSpecError", "SweepWriteError", "TABLE_FILE",
           "default_workers", "expand", "load_spec", "parse_spec", "point_key", "resolved_params", "run_point",
           "run_sweep"]
