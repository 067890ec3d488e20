"""Error indices, summary.json and errors.csv, ILC memory round trips."""

import json

import numpy as np
import pytest

from scara_control.memory import ILCMemory, ILCMemoryError
from scara_control.metrics import (MetricsError, iteration_errors, read_errors, read_summary,
                                   reduction, write_errors, write_summary)


def test_indices_by_hand():
    e = np.zeros((4, 4))
    e[:, 0] = np.radians([1.0, -1.0, 3.0, -3.0])
    de = np.zeros((4, 4))
    de[2, 3] = np.radians(-7.0)
    it = iteration_errors(1, e, de)
    assert it.e_max_deg[0] == pytest.approx(3.0)
    assert it.e_ave_deg[0] == pytest.approx(2.0)
    assert it.e_rms_deg[0] == pytest.approx(np.sqrt(5.0))
    assert it.ev_max_deg_s == pytest.approx((0.0, 0.0, 0.0, 7.0))
    assert reduction([2.0, 4.0], [1.0, 1.0]) == pytest.approx([0.5, 0.75])


def test_bad_errors_messages():
    with pytest.raises(MetricsError, match=r"equal shapes \(N, 4\)"):
        iteration_errors(1, np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(MetricsError, match="iteration 2: errors are not finite"):
        iteration_errors(2, np.full((3, 4), np.nan), np.zeros((3, 4)))
    with pytest.raises(MetricsError, match="iteration index starts at 1"):
        iteration_errors(0, np.zeros((3, 4)), np.zeros((3, 4)))


def test_summary_and_errors_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    its = [iteration_errors(k, rng.normal(size=(5, 4)), rng.normal(size=(5, 4)))
           for k in (1, 2)]
    p = write_summary(tmp_path, "d_ilc", "batch", 1e-3, 5, {"seed": 1}, its, {"x": 3})
    raw = json.loads(p.read_text())
    assert raw["controller"] == "d_ilc" and raw["samples"] == 5 and raw["x"] == 3
    assert len(raw["iterations"][0]["e_rms_deg"]) == 4
    assert read_summary(tmp_path)["iterations"] == its
    with pytest.raises(MetricsError, match=r"numbered 1..n in order"):
        write_summary(tmp_path, "d_ilc", "batch", 1e-3, 5, {}, its[::-1])
    t = np.arange(5) * 1e-3
    runs = [(1, rng.normal(size=(5, 4)), rng.normal(size=(5, 4))),
            (15, rng.normal(size=(5, 4)), rng.normal(size=(5, 4)))]
    write_errors(tmp_path, t, runs)
    back = read_errors(tmp_path)
    assert sorted(back) == [1, 15]
    np.testing.assert_array_equal(back[15][1], runs[1][1])  # repr() keeps every bit
    np.testing.assert_array_equal(back[1][0], t)


def test_memory_round_trip_and_checks(tmp_path):
    mem = ILCMemory.zeros("fuzzy_adaptive_ilc", 7, {"gamma": 5})
    mem.get("gamma")[3] = [1.0, 2.0, 3.0, 4.0, 5.0e-300]
    mem.iterations = 4
    path = mem.save(tmp_path / "m")
    assert path.suffix == ".npz"
    back = ILCMemory.load(path, controller="fuzzy_adaptive_ilc", samples=7)
    assert back.equals(mem) and back.iterations == 4
    with pytest.raises(ILCMemoryError, match="belongs to controller 'fuzzy_adaptive_ilc', "
                       "not 'd_ilc'"):
        ILCMemory.load(path, controller="d_ilc")
    with pytest.raises(ILCMemoryError, match="has 7 samples, expected 8"):
        ILCMemory.load(path, samples=8)
    with pytest.raises(ILCMemoryError, match=r"must have shape \(7, m\)"):
        mem.set("u", np.zeros((6, 4)))
    with pytest.raises(ILCMemoryError, match=r"memory has no array 'u' \(has: gamma\)"):
        mem.get("u")
    with pytest.raises(ILCMemoryError, match="cannot read ILC memory"):
        ILCMemory.load(tmp_path / "missing.npz")


def test_errors_csv_is_csv_writers_output(tmp_path):
    """errors.csv byte for byte as the csv module writes the same rows (repr floats)."""
    import csv
    import io

    from scara_control.metrics import ERROR_COLUMNS

    rng = np.random.default_rng(3)
    t = np.arange(7) * 1e-3
    e, de = rng.normal(size=(7, 4)) * 1e-5, rng.normal(size=(7, 4))
    e[2, 1], de[3, 0], de[4, 2] = -0.0, 1e300, 5e-324
    runs = [(1, e, de), (12, -e, de * 0.5)]
    fh = io.StringIO()
    w = csv.writer(fh)
    w.writerow(ERROR_COLUMNS)
    for it, a, b in runs:
        for n in range(t.size):
            w.writerow([it, n, repr(float(t[n]))] + [repr(float(v)) for v in (*a[n], *b[n])])
    assert write_errors(tmp_path, t, runs).read_bytes() == fh.getvalue().encode()


def test_true_and_continuous_readings_by_hand():
    from scara_control.metrics import dense_positions, interval_worst

    m, n = 4, 3  # 3 samples, 4 points per interval: 9 dense points
    x = np.zeros((n, 8))
    x[:, 0] = [0.0, 1.0, 2.0]
    x_dense = np.zeros((n - 1, m - 1, 8))
    x_dense[0, :, 0] = [0.25, 0.5, 0.75]
    x_dense[1, :, 0] = [1.25, 1.5, 5.0]
    q = dense_positions(x, x_dense)
    assert q[:, 0].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 5.0, 2.0]
    e_cont = np.zeros((9, 4))
    e_cont[:, 0] = np.radians([0.0, 1.0, -2.0, 0.0, 0.5, 0.0, 0.0, -4.0, 3.0])
    e_true = e_cont[::m]  # samples: 0, 0.5, 3 deg
    it = iteration_errors(1, e_true, np.zeros((3, 4)), e_true, e_cont, m)
    assert it.e_true_max_deg[0] == pytest.approx(3.0)
    assert it.e_true_rms_deg[0] == pytest.approx(np.sqrt((0.25 + 9.0) / 3))
    assert it.e_cont_max_deg[0] == pytest.approx(4.0)
    assert it.e_cont_rms_deg[0] == pytest.approx(np.sqrt((1 + 4 + 0.25 + 16 + 9) / 9))
    worst = np.degrees(interval_worst(e_cont, m))
    # interval 0 covers points 0..4 (its end sample included), interval 1 points 4..8
    assert worst[:, 0] == pytest.approx([2.0, 4.0, 3.0])
    with pytest.raises(MetricsError, match=r"do not fit 3 samples with 5 points"):
        iteration_errors(1, e_true, np.zeros((3, 4)), e_true, e_cont, 5)
    with pytest.raises(MetricsError, match="e_true and e_cont come together"):
        iteration_errors(1, e_true, np.zeros((3, 4)), e_true)


def test_errors_csv_true_columns_round_trip(tmp_path):
    from scara_control.metrics import error_rows

    rng = np.random.default_rng(5)
    t = np.arange(5) * 1e-3
    e, de = rng.normal(size=(5, 4)), rng.normal(size=(5, 4))
    e_cont = rng.normal(size=(4 * 3 + 1, 4))
    write_errors(tmp_path, t, [error_rows(2, e, de, e * 0.5, e_cont, 3)])
    back = read_errors(tmp_path)[2]
    np.testing.assert_array_equal(back.e_true, e * 0.5)
    np.testing.assert_array_equal(back.e_worst[1], np.abs(e_cont[3:7]).max(axis=0))
    np.testing.assert_array_equal(back.e, e)
    write_errors(tmp_path, t, [error_rows(2, e, de)])  # no true motion: the old columns
    assert read_errors(tmp_path)[2].e_true is None
