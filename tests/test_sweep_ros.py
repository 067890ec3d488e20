"""`--engine ros` sweeps (issue 21, item 5): the points as goals of
/coordinator/run_experiment on two cells the sweep starts and stops.

Oracle: the batch engine's sweep of the same spec (`--engine batch`, in this process),
whose rows must be the same bit for bit (lockstep) but for `seconds` and `worker`.
"""

from __future__ import annotations

import json
import math

import pyarrow.parquet as pq
import pytest

from ros_helpers import domain_pids, new_domain
from scara_study.sweep.ros_engine import parse_cells, set_item
from scara_study.sweep.runner import run_sweep
from scara_study.sweep.spec import SweepSpecError, parse_spec

pytestmark = pytest.mark.timeout(240)
SPEC = {"laws": ["fuzzy_adaptive_ilc", "pd_ilc"], "iterations": 2,
        "set": {"friction.viscous": 0.06},
        "draws": {"count": 2, "seed": 7, "parameters": {
            "nominal.mismatch.m_b": {"uniform": [0.85, 1.15]},
            "nominal.mismatch.m_1": {"uniform": [0.85, 1.15]}}}}


def _rows(folder) -> dict:
    return {(r["point"], r["iteration"]): r
            for r in pq.read_table(folder / "results.parquet").to_pylist()}


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a)
                      and math.isnan(b))


def test_ros_sweep_on_two_cells_equals_batch_sweep(tmp_path):
    spec = parse_spec(SPEC)
    batch = run_sweep(spec, tmp_path / "batch", workers=0, progress=False)
    cells = [new_domain(), new_domain()]
    out = run_sweep(spec, tmp_path / "ros", progress=False, engine="ros", cells=cells)
    assert (batch.counts, out.counts) == ({"ok": 4, "failed": 0, "error": 0},) * 2
    want, got = _rows(tmp_path / "batch"), _rows(tmp_path / "ros")
    assert got.keys() == want.keys() and len(got) == 8  # 4 points x 2 iterations
    diff = [(k, c) for k in want for c in want[k] if c not in ("seconds", "worker")
            and not _same(want[k][c], got[k][c])]
    assert diff == []
    assert {r["worker"].split(":")[1] for r in got.values()} == \
        {f"ros_domain_{d}" for d in cells}  # both cells took points
    doc = json.loads((tmp_path / "ros" / "summary.json").read_text())
    assert doc["engine"] == "ros" and doc["scheduler"] == f"cells {cells[0]},{cells[1]}"
    key = next(iter(got))[0]
    point = json.loads((tmp_path / "ros" / "ros" / key / "summary.json").read_text())
    assert point["goal"]["out_dir"] == str(tmp_path / "ros" / "ros" / key)
    for d in cells:  # the sweep stopped its cells
        assert domain_pids(d) == {}
    # resumed: nothing left to run, no cell started
    again = run_sweep(spec, tmp_path / "ros", progress=False, engine="ros", cells=cells)
    assert (again.skipped, again.ran) == (4, 0)


def test_ros_sweep_refuses_points_that_differ_in_the_path(tmp_path):
    spec = parse_spec({"laws": ["pd_ilc"], "iterations": 1,
                       "grid": {"path.duration": [0.25, 0.3]}})
    with pytest.raises(SweepSpecError, match=r"--engine ros: the points differ in "
                       r"path\.duration \(/trajectory's parameters\), which a running cell "
                       r"cannot change; use the batch engine"):
        run_sweep(spec, tmp_path / "s", progress=False, engine="ros", cells=[new_domain()])
    with pytest.raises(ValueError, match=r"--engine ros needs --cells"):
        run_sweep(spec, tmp_path / "s", progress=False, engine="ros")


@pytest.mark.parametrize("value", [0.06, 1e-05, 1.0000000000000002, 3, True, "pd_ilc",
                                   [0.1, 2.5e-07]])
def test_set_item_reads_back_as_the_value(value):
    from scara_control.overrides import parse_sets

    back = parse_sets([set_item("x.y", value)])["x.y"]
    assert back == value and type(back) is type(value)


def test_cells_option():
    assert parse_cells("41,42") == [41, 42]
    with pytest.raises(SweepSpecError, match=r"--cells '41,41': give distinct"):
        parse_cells("41,41")


def test_a_cell_that_cannot_start_fails_the_sweep_summary(tmp_path, monkeypatch):
    from scara_study.sweep import ros_engine

    def busy(name, domains, args, timeout):
        err = ros_engine.CellStartError(f"{name} on ROS_DOMAIN_ID={domains[0]} failed (exit "
                                        "2): already has a cell")
        err.ok = []
        raise err

    monkeypatch.setattr(ros_engine, "_scripts", busy)
    with pytest.raises(ros_engine.CellStartError, match="already has a cell"):
        run_sweep(parse_spec(SPEC), tmp_path / "s", progress=False, engine="ros", cells=[7])
    doc = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert doc["status"] == "failed" and doc["failed"].endswith("already has a cell")
