"""Sweeps without a cluster: spec refusals, point hashes, resume, failures, summaries
(scara_study.sweep; the Dask integration test is tests/test_sweep_cluster.py)."""

import json
import statistics
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from scara_common.config import leaf_fields
from scara_control.config import load_experiment
from scara_study.sweep import (ERROR, FAILED, OK, SweepFolderError, SweepSpecError, expand,
                                 load_spec, parse_spec, point_key, run_sweep)
from scara_study.sweep import point as point_mod
from scara_study.sweep.report import GENERATED, grid_section, write_study_doc

MASSES = {f"nominal.mismatch.{m}": {"uniform": [0.85, 1.15]}  # factors on robot.*
          for m in ("m_b", "m_l", "m_1", "m_2")}


def small(**extra):
    doc = {"laws": ["pd_ilc"], "iterations": 1,
           "draws": {"count": 2, "seed": 5, "parameters": dict(MASSES)}}
    doc.update(extra)
    return parse_spec(doc)


@pytest.mark.parametrize("doc, message", [
    ([1], "a sweep spec must be a mapping of keys (laws, iterations, ...)"),
    ({"law": ["pd_ilc"]}, "unknown key 'law' in sweep spec; valid keys: laws, iterations, "
     "set, grid, draws, params_dir"),
    ({"laws": []}, "laws: must be a non-empty list of controller names, got []"),
    ({"laws": ["no_such_law"]}, "laws: unknown controller 'no_such_law'; installed laws: "
     "d_ilc, "),
    ({"iterations": 0}, "iterations: must be an integer of at least 1, got 0"),
    ({"grid": {"path.dt": []}}, "grid.path.dt: an axis must be a non-empty list of values, "
     "got []"),
    ({"grid": {"nope.x": [1]}}, "grid.nope.x: unknown parameter 'nope.x' (no node of the "
     "cell has 'nope' parameters)"),
    ({"grid": {"controller.name": ["d_ilc"]}}, "grid.controller.name: set it with the "
     "spec's 'laws' key"),
    ({"set": {"seed": 1}, "grid": {"seed": [1, 2]}}, "grid.seed: also given under 'set'"),
    ({"draws": {"count": 0, "parameters": MASSES}}, "draws.count: must be an integer of at "
     "least 1, got 0"),
    ({"draws": {"count": 2, "n": 3}}, "unknown key 'draws.n'; valid keys: count, seed, "
     "parameters"),
    ({"draws": {"count": 2, "parameters": {"nominal.mismatch.m_b": {"gauss": [0, 1]}}}},
     "draws.parameters.nominal.mismatch.m_b: unknown distribution 'gauss'; give exactly one of "
     "uniform, normal (and optionally times)"),
    ({"draws": {"count": 2, "parameters": {"nominal.mismatch.m_b": {"uniform": [1.2, 0.8]}}}},
     "draws.parameters.nominal.mismatch.m_b.uniform: low 1.2 is above high 0.8"),
    ({"draws": {"count": 2, "parameters": {"nominal.mismatch.m_b": {"normal": [1.0]}}}},
     "draws.parameters.nominal.mismatch.m_b.normal: expected two finite numbers, got [1.0]"),
    ({"draws": {"count": 2, "parameters": {"nominal.mismatch.m_b": {"uniform": [0, 1],
                                                           "times": "rob.m_b"}}}},
     "draws.parameters.nominal.mismatch.m_b.times: unknown parameter 'rob.m_b'"),
])
def test_spec_refusals_name_the_key(doc, message):
    with pytest.raises(SweepSpecError) as err:
        parse_spec(doc)
    assert str(err.value).startswith(message)


@pytest.mark.parametrize("doc, message", [
    ({"grid": {"path.duration": [0.25, -1.0]}}, "grid.path.duration[1] = -1.0: parameter "
     "'path.duration' = -1.0 is below its minimum 0.0"),
    ({"grid": {"path.durationx": [0.3]}}, "grid.path.durationx[0] = 0.3: unknown parameter "
     "'path.durationx'"),
    ({"draws": {"count": 1, "parameters": {"model.bar_inertia": {"uniform": [0, 1]}}}},
     "draws.parameters.model.bar_inertia: only number parameters can be drawn; "
     "'model.bar_inertia' is 'uniform'"),
    ({"draws": {"count": 1, "parameters": {"nominal.mismatch.m_bx": {"uniform": [0, 1]}}}},
     "draws.parameters.nominal.mismatch.m_bx: unknown parameter 'nominal.mismatch.m_bx'"),
    ({"draws": {"count": 1, "parameters": {"nominal.mismatch.m_b": {"uniform": [0, 1],
                                                           "times": "robot.m_x"}}}},
     "draws.parameters.nominal.mismatch.m_b.times: unknown parameter 'robot.m_x'"),
    ({"draws": {"count": 1, "parameters": {"nominal.mismatch.m_b": {"uniform": [0, 1],
                                                           "times": "path.start"}}}},
     "draws.parameters.nominal.mismatch.m_b.times: 'path.start' is not a number parameter (got "
     "[-0.1525, 0.0, -0.55, 0.0])"),
])
def test_values_are_refused_before_anything_runs(doc, message, monkeypatch):
    monkeypatch.setattr(point_mod.engine, "run", lambda *a, **k: pytest.fail("ran"))
    with pytest.raises(SweepSpecError, match="^" + _re(message) + "$"):
        expand(parse_spec({"laws": ["pd_ilc"], **doc}))


def _re(s):
    import re
    return re.escape(s)


def test_shipped_specs_parse(repo):
    smoke = expand(load_spec(repo / "params/sweeps/smoke.yaml"))
    assert len(smoke) == 2 * 3 and {p.config.iterations for p in smoke} == {2}
    big = load_spec(repo / "params/sweeps/mismatch100.yaml")
    assert big.draw_count == 100 and big.iterations == 15 and len(big.laws) == 5 and "noilc" in big.laws


def test_draws_are_uniform_around_the_truth_and_paired():
    pts = expand(small(laws=["pd_ilc", "d_ilc"], draws={"count": 20, "seed": 1,
                                                         "parameters": MASSES}))
    truth = load_experiment().robot
    ratio = np.array([[getattr(p.config.nominal, m) / getattr(truth, m)
                       for m in ("m_b", "m_l", "m_1", "m_2")] for p in pts])
    assert ratio.min() >= 0.85 and ratio.max() <= 1.15
    assert ratio.min() < 0.87 and ratio.max() > 1.13  # spread over the whole range
    # the two laws of a draw get the same nominal model, other draws another one
    assert pts[0].config.nominal == pts[1].config.nominal != pts[2].config.nominal
    assert pts[0].config.robot == truth  # the plant stays the truth
    # a draw is the same draw whatever the count
    assert expand(small(draws={"count": 3, "seed": 1, "parameters": MASSES}))[2].values == \
        pts[4].values


def test_point_hash_is_stable_across_orderings_and_processes():
    a = {"laws": ["pd_ilc", "d_ilc"], "iterations": 2,
         "set": {"friction.viscous": 0.06, "path.duration": 0.3},
         "grid": {"friction.coulomb": [0.2, 0.3], "seed": [1]}}
    b = {"grid": {"seed": [1], "friction.coulomb": [0.3, 0.2]},
         "set": {"path.duration": 0.3, "friction.viscous": 0.06},
         "iterations": 2, "laws": ["d_ilc", "pd_ilc"]}
    ka, kb = ([p.key for p in expand(parse_spec(d))] for d in (a, b))
    assert len(set(ka)) == 4 and set(ka) == set(kb) and ka != kb
    code = ("import json, sys; from scara_study.sweep import expand, parse_spec; "
            "print(json.dumps([p.key for p in expand(parse_spec(json.loads(sys.argv[1])))]))")
    out = subprocess.run([sys.executable, "-c", code, json.dumps(a)], capture_output=True,
                         text=True, check=True, env={"PYTHONHASHSEED": "123",
                                                     "PATH": "/usr/bin:/bin"})
    assert json.loads(out.stdout) == ka
    # the key follows the resolved value, not how it was given
    assert point_key(load_experiment(overrides={"friction.viscous": 0.05})) == \
        point_key(load_experiment()) != point_key(load_experiment(
            overrides={"friction.viscous": 0.05 + 1e-12}))


def _count_runs(monkeypatch, fail_at=None, exc=KeyboardInterrupt):
    calls = []
    real = point_mod.engine.run

    def counted(*a, **k):
        calls.append(1)
        if fail_at is not None and len(calls) == fail_at:
            raise exc("stop")
        return real(*a, **k)

    monkeypatch.setattr(point_mod.engine, "run", counted)
    return calls


def test_resume_after_interrupt_runs_only_the_rest(tmp_path, monkeypatch):
    spec = small(draws={"count": 3, "seed": 5, "parameters": MASSES})
    out = tmp_path / "sw"
    calls = _count_runs(monkeypatch, fail_at=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=0, progress=False)
    table = pq.read_table(out / "results.parquet")  # consistent: the one finished point
    assert table.num_rows == 1 and table["status"].to_pylist() == [OK]
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    calls = _count_runs(monkeypatch)
    res = run_sweep(spec, out, workers=0, progress=False)
    assert len(calls) == 2 and (res.skipped, res.ran, res.counts[OK]) == (1, 2, 3)
    calls = _count_runs(monkeypatch)
    res = run_sweep(spec, out, workers=0, progress=False)
    assert calls == [] and res.ran == 0 and res.skipped == 3
    assert pq.read_table(out / "results.parquet").num_rows == 3
    doc = json.loads((out / "summary.json").read_text())
    assert [c["points_run"] for c in doc["calls"]] == [1, 2, 0]
    with pytest.raises(SweepFolderError, match="which is not a point of this spec"):
        run_sweep(small(draws={"count": 3, "seed": 6, "parameters": MASSES}), out, workers=0,
                  progress=False)


def test_failing_point_is_recorded_and_the_others_finish(tmp_path, monkeypatch):
    spec = small(draws=None, grid={"controller.stability.divergence_limit": [1e-7, 0.2],
                                   "friction.viscous": [0.05, 0.06]})
    calls = _count_runs(monkeypatch, fail_at=4, exc=RuntimeError)  # a bug, not a result
    res = run_sweep(spec, tmp_path / "sw", workers=0, progress=False)
    assert res.counts == {OK: 1, FAILED: 2, ERROR: 1} and len(calls) == 4
    rows = pq.read_table(tmp_path / "sw" / "results.parquet").to_pylist()
    by = {(r["controller.stability.divergence_limit"], r["friction.viscous"]): r for r in rows}
    for visc in (0.05, 0.06):
        bad = by[(1e-7, visc)]
        assert bad["status"] == FAILED and bad["iteration"] == 0 and np.isnan(bad["e_max_deg"])
        assert bad["reason"].startswith("DivergenceError: iteration 1, sample ")
        assert "exceeds controller.stability.divergence_limit = 1e-07" in bad["reason"]
    assert by[(0.2, 0.05)]["status"] == OK and by[(0.2, 0.05)]["iteration"] == 1
    assert by[(0.2, 0.06)]["status"] == ERROR and by[(0.2, 0.06)]["reason"] == \
        "RuntimeError: stop"
    # on resume only the errored point runs again; failures are results
    calls = _count_runs(monkeypatch)
    res = run_sweep(spec, tmp_path / "sw", workers=0, progress=False)
    assert len(calls) == 1 and res.counts == {OK: 2, FAILED: 2, ERROR: 0}
    summary = json.loads((tmp_path / "sw" / "points" / by[(1e-7, 0.05)]["point"]
                          / "summary.json").read_text())
    assert summary["status"] == FAILED and summary["iterations"] == []
    # a refused path is a failure with its reason too
    (refused,) = expand(small(draws=None, set={"path.max_cond": 1.5}))
    res = point_mod.run_point(refused)
    assert (res.status, res.iterations) == (FAILED, [])
    assert res.reason.startswith("PathError: path nears a singularity at t = 0.000 s")
    # the grid section: per value of the first axis, the median final E_max or the status
    rows = pq.read_table(tmp_path / "sw" / "results.parquet").to_pylist()
    ok = [r["e_max_deg"] for r in rows if r["controller.stability.divergence_limit"] == 0.2]
    text = grid_section(tmp_path / "sw", tmp_path / "fig", "fig")
    assert text.startswith("## Against controller.stability.divergence_limit\n")
    assert f"| `pd_ilc` | failed | {statistics.median(ok):.2e} |" in text
    assert (tmp_path / "fig" / "sweep_grid_axis_controller_stability_divergence_limit.png"
            ).is_file()
    # docs/sweeps.md: the hand-written part is kept, the generated part replaced
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "sweeps.md").write_text("# Mine\n\nby hand\n")
    for _ in range(2):
        page = write_study_doc([tmp_path / "sw"], docs).read_text()
        assert page == "# Mine\n\nby hand\n" + GENERATED + "\n\n" + text.replace(
            "](fig/", "](figures/")


def test_point_summary_records_every_resolved_parameter(tmp_path):
    spec = small(draws=None, set={"path.duration": 0.3}, grid={"path.lift": [0.02]})
    run_sweep(spec, tmp_path, workers=0, progress=False)
    (pt,) = pq.read_table(tmp_path / "results.parquet")["point"].to_pylist()
    doc = json.loads((tmp_path / "points" / pt / "summary.json").read_text())
    cfg = load_experiment(iterations=1, overrides={"controller.name": "pd_ilc",
                                                   "path.duration": 0.3, "path.lift": 0.02})
    assert doc["point"] == pt == point_key(cfg)
    scen = doc["scenario"]  # the engine's scenario block: the path and fuzzy included
    assert scen["path"]["duration"] == 0.3 and scen["path"]["lift"] == 0.02
    assert scen["fuzzy"]["surface_resolution"] == cfg.fuzzy.surface_resolution
    assert scen["nominal"]["m_b"] == cfg.nominal.m_b and scen["robot"]["m_b"] == cfg.robot.m_b
    assert doc["resolved"]["path.duration"] == 0.3 and doc["resolved"]["iterations"] == 1
    assert doc["samples"] == 301
    # every leaf field of every config dataclass (enumerated from the dataclass fields)
    leaves = {"iterations"} | {n for pre, obj in (
        ("controller.", cfg.controller), ("fuzzy.", cfg.fuzzy),
        ("nominal.mismatch.", cfg.mismatch), ("nominal.", cfg.nominal_extras),
        ("pd_ilc.", cfg.sections["pd_ilc"]),  # the law's own section only
        ("robot.", cfg.robot), ("path.", cfg.path), ("", cfg.plant), ("", cfg.scenario))
        for n, _, _ in leaf_fields(obj, pre)}
    assert set(doc["resolved"]) == leaves and len(leaves) > 90
    sweep = json.loads((tmp_path / "summary.json").read_text())
    assert sweep["kind"] == "sweep" and sweep["base"]["resolved"]["path.duration"] == 0.3


def test_folder_of_something_else_is_refused(tmp_path):
    (tmp_path / "x.txt").write_text("mine")
    with pytest.raises(SweepFolderError, match="is not empty and holds no sweep summary"):
        run_sweep(small(), tmp_path, workers=0, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_command_line_refuses_a_bad_spec_before_running(tmp_path, capsys, monkeypatch):
    from scara_study.sweep.__main__ import main

    monkeypatch.setattr(point_mod.engine, "run", lambda *a, **k: pytest.fail("ran"))
    spec = tmp_path / "bad.yaml"
    spec.write_text("laws: [pd_ilc]\ngrid:\n  friction.viscous: []\n")
    assert main([str(spec), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    assert capsys.readouterr().err == ("error: grid.friction.viscous: an axis must be a "
                                       "non-empty list of values, got []\n")
    assert not (tmp_path / "out").exists()
    assert main(["report", str(tmp_path / "none")]) == 2
    assert f"{tmp_path / 'none'} has no results.parquet; run the sweep first" in \
        capsys.readouterr().err


def test_params_files_parse_once_and_callers_get_copies(tmp_path):
    from scara_common.config import load_ros_params

    f = tmp_path / "p.yaml"
    f.write_text("n:\n  ros__parameters:\n    a: [1.0, 2.0]\n")
    first = load_ros_params(f, "n")
    first["a"].append(3.0)  # a caller changing its dict does not change the next one
    assert load_ros_params(f, "n") == {"a": [1.0, 2.0]}
    f.write_text("n:\n  ros__parameters:\n    a: [5.0]\n")  # a changed file is read again
    assert load_ros_params(f, "n") == {"a": [5.0]}


def _spec_file(tmp_path, count, duration=0.25):
    spec = tmp_path / "spec.yaml"
    spec.write_text(json.dumps({"laws": ["pd_ilc"], "iterations": 1,
                                "set": {"path.duration": duration},
                                "draws": {"count": count, "seed": 5, "parameters": MASSES}}))
    return spec


def test_disk_full_is_one_line_exit_3_and_a_failed_summary(tmp_path, capsys, monkeypatch):
    """ENOSPC from pyarrow's write of the table (issue 19: a 25-line traceback, exit 1 and
    'running' before); then a resume after room is made finishes the sweep."""
    import errno

    from scara_study.sweep import runner, store
    from scara_study.sweep.__main__ import main

    real, writes = store.pq.write_table, []

    def full_at_third(*a, **k):  # 1: the empty table, 2: point 1, 3: point 2
        writes.append(1)
        if len(writes) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, **k)

    monkeypatch.setattr(store.pq, "write_table", full_at_third)
    monkeypatch.setattr(runner, "FLUSH_SECONDS", 0.0)  # the table after every point
    spec, out = _spec_file(tmp_path, 3), tmp_path / "sw"
    assert main([str(spec), "--out", str(out), "--workers", "0", "--no-progress"]) == 3
    table = out / "results.parquet"
    assert capsys.readouterr().err == (f"error: disk full: cannot write {table}: No space "
                                       f"left on device; 1 of 3 points kept in {table}; "
                                       "summary.json says failed\n")
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and doc["calls"][-1]["status"] == "failed"
    assert doc["failed"] == f"cannot write {table}: No space left on device"
    assert sum(doc["counts"].values()) == 1 == pq.read_table(table).num_rows
    finished = sum(s in (OK, FAILED) for s in pq.read_table(table)["status"].to_pylist())
    assert sorted(p.name for p in out.iterdir()) == ["points", "results.parquet",
                                                     "summary.json"]  # no reserve, no tmp
    monkeypatch.setattr(store.pq, "write_table", real)
    assert main([str(spec), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "complete" and "failed" not in doc
    assert sum(doc["counts"].values()) == 3 and [c["points_run"] for c in doc["calls"]] == \
        [1, 3 - finished]  # the point whose write failed was not stored: it runs again
    assert sorted(p.name for p in out.iterdir()) == ["points", "results.parquet",
                                                     "summary.json"]


def test_disk_full_on_a_real_small_filesystem(tmp_path):
    """A 256 KiB tmpfs (root only): the kernel's own ENOSPC, whichever file it hits."""
    import os

    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip("mount -t tmpfs is not permitted here")
    try:
        out = disk / "sw"
        r = subprocess.run([sys.executable, "-m", "scara_study.sweep",
                            str(_spec_file(tmp_path, 60, 0.05)), "--out", str(out),
                            "--workers", "0", "--no-progress"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 3 and r.stdout == "", r.stderr
        (line,) = r.stderr.splitlines()
        assert line.startswith(f"error: disk full: cannot write {out}/")
        assert line.endswith(f" of 60 points kept in {out / 'results.parquet'}; summary.json "
                             "says failed")
        doc = json.loads((out / "summary.json").read_text())
        kept = pq.read_table(out / "results.parquet").num_rows
        assert doc["status"] == "failed" and doc["failed"].endswith("No space left on device")
        assert kept == sum(doc["counts"].values()) < 60  # 0 when full before a flush
        assert f" {kept} of 60 points kept" in line
        assert not [p for p in out.iterdir() if p.name.startswith(".")]
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=True)
