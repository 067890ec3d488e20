"""A real sweep on a 2-process Dask LocalCluster (the smoke spec's size: 2 laws x 3 draws x
2 iterations): bit-identical to the same points run alone, and the report's numbers equal a
recomputation from the Parquet table (pyarrow + statistics, not the report code)."""

import json
import statistics

import pyarrow.parquet as pq
import pytest

from scara_control import engine
from scara_control.config import load_experiment
from scara_study.sweep import OK, expand, load_spec, run_sweep
from scara_study.sweep.report import law_stats, load, write_report

METRICS = ("e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s")


@pytest.fixture(scope="module")
def swept(tmp_path_factory, repo):
    spec = load_spec(repo / "params/sweeps/smoke.yaml")
    out = tmp_path_factory.mktemp("sweep")
    res = run_sweep(spec, out, workers=2, progress=False)
    return spec, out, res


def test_two_worker_sweep_runs_every_point(swept):
    spec, out, res = swept
    assert (res.points, res.ran, res.workers, res.counts[OK]) == (6, 6, 2, 6)
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 6 * 2 and {r["iteration"] for r in rows} == {1, 2}
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "complete" and doc["calls"][-1]["cluster_seconds"] > 0
    # every point ran in a worker process with BLAS pinned to one thread
    workers = {r["worker"] for r in rows}
    assert 1 <= len(workers) <= 2
    pt = json.loads((out / "points" / rows[0]["point"] / "summary.json").read_text())
    assert pt["worker"]["OMP_NUM_THREADS"] == "1" == pt["worker"]["OPENBLAS_NUM_THREADS"]


def test_points_are_bit_identical_to_a_run_alone(swept):
    spec, out, _ = swept
    rows = pq.read_table(out / "results.parquet").to_pylist()
    for p in [p for p in expand(spec) if p.draw == 1]:  # one point per law
        # the engine alone, from the point's overrides (not its resolved config)
        cfg = load_experiment(None, spec.iterations, p.overrides)
        alone = engine.run(engine.build_setup(cfg)).errors
        mine = sorted((r for r in rows if r["point"] == p.key), key=lambda r: r["iteration"])
        assert len(mine) == len(alone) == 2
        for r, it in zip(mine, alone):
            for m in METRICS:
                assert [r[f"{m}_{j}"] for j in range(1, 5)] == list(getattr(it, m))
                assert r[m] == max(getattr(it, m))


def test_report_table_equals_a_recomputation_from_parquet(swept):
    spec, out, _ = swept
    rows = pq.read_table(out / "results.parquet").to_pylist()
    last = {}
    for r in rows:
        if r["point"] not in last or r["iteration"] > last[r["point"]]["iteration"]:
            last[r["point"]] = r
    stats = {s.law: s for s in law_stats(load(out))}
    assert list(stats) == list(spec.laws)
    for law in spec.laws:
        final = [r["e_max_deg"] for r in last.values() if r["law"] == law and r["status"] == OK]
        s = stats[law]
        assert (s.points, s.failures) == (3, 0)
        assert s.median == pytest.approx(statistics.median(final), rel=1e-12)
        assert s.p90 == pytest.approx(statistics.quantiles(final, n=10, method="inclusive")[8],
                                      rel=1e-12)
        assert s.worst == max(final)
    draws = {}
    for r in last.values():
        draws.setdefault(r["draw"], []).append((r["e_max_deg"], r["law"]))
    wins = [min(v)[1] for v in draws.values()]
    assert {law: stats[law].wins for law in spec.laws} == {law: wins.count(law)
                                                            for law in spec.laws}
    text = write_report(out).read_text()
    for law in spec.laws:
        s = stats[law]
        assert f"| `{law}` | 3 | 0 | {s.median:.2e} | {s.p90:.2e} | {s.worst:.2e} | " \
               f"{s.wins} |" in text
    for fig in ("sweep_final_emax.png", "sweep_erms_bands.png", "sweep_axis_nominal_mismatch_m_1.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000
        assert f"(figures/{fig})" in text
