"""Fuzzy gain scheduler (Section 3.2): oracle agreement, edges, readings, config errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scara_control.fuzzy import (
    LABELS, TABLE_KD, TABLE_KD_PRINTED, TABLE_KP, FuzzyConfig, FuzzyConfigError,
    FuzzyError, FuzzyInputError, FuzzyScheduler, GainCorrection, RuleBase, from_fuzzy,
    parse_table, to_fuzzy, DomainMapping)
from scara_common.config import ParameterError, build

MAPPINGS = ("linear", "zero_centred")
EVALUATIONS = ("surface", "exact")


@pytest.fixture(scope="module", params=MAPPINGS)
def pair(request: pytest.FixtureRequest) -> tuple[FuzzyScheduler, object]:
    from fuzzy_oracle import OracleScheduler
    cfg = FuzzyConfig(mapping=request.param, evaluation="exact")
    return FuzzyScheduler(cfg), OracleScheduler(cfg)


def _dense_grid(lo: float, hi: float, n: int = 29) -> np.ndarray:
    """n points over the domain widened by 20 % each side, plus the edges and zero."""
    span = hi - lo
    x = np.linspace(lo - 0.2 * span, hi + 0.2 * span, n)
    return np.unique(np.concatenate([x, [lo, hi, 0.0]]))


@pytest.mark.parametrize("joint", [0, 1], ids=["joints_1_3", "joints_2_4"])
def test_agrees_with_scikit_fuzzy_on_dense_grid(pair, joint: int) -> None:
    sched, oracle = pair
    cfg = sched.config
    e, de = np.meshgrid(_dense_grid(cfg.e_min[joint], cfg.e_max[joint]),
                        _dense_grid(cfg.de_min[joint], cfg.de_max[joint]), indexing="ij")
    kp, kd = sched.surface(joint, e, de)
    kp_ref, kd_ref = oracle.joint(joint, e, de)
    assert kp.shape == e.shape and kd.shape == e.shape
    np.testing.assert_allclose(kp, kp_ref, rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(kd, kd_ref, rtol=0.0, atol=1e-6)
    # the grid really exercises the whole output range, not one flat value
    assert np.ptp(kp) > 0.5 * (cfg.kp_max - cfg.kp_min)
    assert np.ptp(kd) > 0.5 * (cfg.kd_max - cfg.kd_min)


def test_gains_matches_oracle_and_surface(pair) -> None:
    sched, oracle = pair
    rng = np.random.default_rng(4)
    for _ in range(5):
        e = rng.uniform(-0.06, 0.06, 4)
        de = rng.uniform(-0.02, 0.06, 4)
        got = sched.gains(e, de)
        ref = oracle.gains(e, de)
        assert isinstance(got, GainCorrection)
        assert got.d_kp.shape == (4,) and got.d_kd.shape == (4,)
        np.testing.assert_allclose(got.d_kp, ref.d_kp, rtol=0.0, atol=1e-6)
        np.testing.assert_allclose(got.d_kd, ref.d_kd, rtol=0.0, atol=1e-6)
        for j in range(4):
            kp, kd = sched.surface(j, e[j], de[j])
            assert kp == pytest.approx(got.d_kp[j], abs=1e-9)
            assert kd == pytest.approx(got.d_kd[j], abs=1e-9)


@pytest.mark.parametrize("evaluation", EVALUATIONS)
@pytest.mark.parametrize("mapping", MAPPINGS)
def test_inputs_outside_saturate_at_the_edge(mapping: str, evaluation: str) -> None:
    cfg = FuzzyConfig(mapping=mapping, evaluation=evaluation)
    sched = FuzzyScheduler(cfg)
    lo_e, hi_e = np.array(cfg.e_min), np.array(cfg.e_max)
    lo_d, hi_d = np.array(cfg.de_min), np.array(cfg.de_max)
    for e_edge, d_edge in ((lo_e, lo_d), (hi_e, hi_d), (lo_e, hi_d), (hi_e, lo_d)):
        at = sched.gains(e_edge, d_edge)
        out = sched.gains(e_edge * 7.0, d_edge * 7.0)
        np.testing.assert_array_equal(at.d_kp, out.d_kp)
        np.testing.assert_array_equal(at.d_kd, out.d_kd)
        assert np.all(at.d_kp >= cfg.kp_min) and np.all(at.d_kp <= cfg.kp_max)
        assert np.all(at.d_kd >= cfg.kd_min) and np.all(at.d_kd <= cfg.kd_max)
    # just inside the edge is continuous with the edge value
    near = sched.gains(hi_e * (1 - 1e-9), hi_d * (1 - 1e-9))
    at = sched.gains(hi_e, hi_d)
    np.testing.assert_allclose(near.d_kp, at.d_kp, atol=1e-3)


def test_single_fired_set_centroids_match_closed_form() -> None:
    """Independent of scikit-fuzzy: one fully fired rule gives the set's own centroid."""
    cfg = FuzzyConfig(output_points=6001, evaluation="exact", mapping="linear")
    sched = FuzzyScheduler(cfg)
    mid_e = 0.5 * (np.array(cfg.e_min) + cfg.e_max)
    mid_d = 0.5 * (np.array(cfg.de_min) + cfg.de_max)
    g = sched.gains(mid_e, mid_d)  # e = ZO, de = ZO -> ZO (triangle centroid 0)
    np.testing.assert_allclose(g.d_kp, 0.5 * (cfg.kp_min + cfg.kp_max), atol=1e-9)
    np.testing.assert_allclose(g.d_kd, 0.5 * (cfg.kd_min + cfg.kd_max), atol=1e-9)
    # e = NB, de = NB -> dKp PB: S-shaped smf(2, 3), centroid 2 + 17/24 on [-3, 3];
    # dKd NB: Z-shaped zmf(-3, -2), centroid -2 - 17/24.
    g = sched.gains(np.array(cfg.e_min), np.array(cfg.de_min))
    y_pb = 2.0 + 17.0 / 24.0
    kp_ref = cfg.kp_min + (cfg.kp_max - cfg.kp_min) * (y_pb + 3.0) / 6.0
    kd_ref = cfg.kd_min + (cfg.kd_max - cfg.kd_min) * (-y_pb + 3.0) / 6.0
    np.testing.assert_allclose(g.d_kp, kp_ref, atol=1e-3)
    np.testing.assert_allclose(g.d_kd, kd_ref, atol=1e-4)


@pytest.mark.parametrize("evaluation", EVALUATIONS)
def test_zero_centred_gives_no_correction_at_zero_error(evaluation: str) -> None:
    sched = FuzzyScheduler(FuzzyConfig(mapping="zero_centred", evaluation=evaluation))
    g = sched.gains(np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(g.d_kp, 0.0, atol=1e-9)
    np.testing.assert_allclose(g.d_kd, 0.0, atol=1e-9)
    lin = FuzzyScheduler(FuzzyConfig(evaluation=evaluation, mapping="linear")).gains(
        np.zeros(4), np.zeros(4))
    # de = 0 is NM in "linear"
    assert np.all(lin.d_kp > 1000.0) and np.all(lin.d_kd < 0.0)


def test_output_universe_refinement_converges() -> None:
    rng = np.random.default_rng(7)
    e, de = rng.uniform(-0.05, 0.05, 4) * [1, 0.2, 1, 0.2], rng.uniform(-0.01, 0.05, 4)
    coarse, mid, fine = (FuzzyScheduler(FuzzyConfig(output_points=m, evaluation="exact"))
                         .gains(e, de) for m in (61, 601, 6001))
    err_coarse = np.max(np.abs(coarse.d_kp - fine.d_kp))
    err_mid = np.max(np.abs(mid.d_kp - fine.d_kp))
    assert err_mid < 0.1 * err_coarse + 1e-9
    assert err_mid < 1.0  # N m/rad, on a 2500 N m/rad range


@pytest.mark.parametrize("mapping", list(DomainMapping))
def test_domain_maps_are_inverse_and_hit_the_ends(mapping: DomainMapping) -> None:
    lo, hi = -0.01, 0.05
    x = np.linspace(lo, hi, 13)
    u = to_fuzzy(x, lo, hi, mapping)
    assert u[0] == pytest.approx(-3.0) and u[-1] == pytest.approx(3.0)
    np.testing.assert_allclose(from_fuzzy(u, lo, hi, mapping), x, atol=1e-15)
    zero = float(to_fuzzy(0.0, lo, hi, mapping))
    assert zero == pytest.approx(-2.0 if mapping is DomainMapping.LINEAR else 0.0)


def test_table_3_reconstruction_reading() -> None:
    kp = parse_table(TABLE_KP)
    kd = parse_table(TABLE_KD)
    for printed, rebuilt in zip(TABLE_KD_PRINTED, TABLE_KD):
        cells = printed.split()
        assert len(cells) == 8
        candidates = {" ".join(cells[:i] + cells[i + 1:]) for i in range(8)}
        assert rebuilt in candidates  # one printed entry dropped, order kept
    mirrored = 6 - kp
    diff = np.argwhere(kd != mirrored)
    assert [tuple(d) for d in diff] == [(0, 5), (6, 1)]
    # monotone along both axes, like Table 2
    assert np.all(np.diff(kd, axis=1) >= 0) and np.all(np.diff(kd, axis=0) >= 0)
    assert np.all(np.diff(kp, axis=1) <= 0) and np.all(np.diff(kp, axis=0) <= 0)
    assert kd[3, 3] == kp[3, 3] == LABELS.index("ZO")


def test_parse_table_errors() -> None:
    with pytest.raises(FuzzyError, match=r"^a rule table needs 7 rows, got 6$"):
        parse_table(TABLE_KP[:6])
    with pytest.raises(FuzzyError, match=r"^rule table row 0 has 8 entries, expected 7$"):
        parse_table(TABLE_KD_PRINTED)
    bad = ("PB PB PM PM PS PS XX",) + TABLE_KP[1:]
    with pytest.raises(FuzzyError, match=r"^rule table row 0 entry 6: unknown label 'XX'$"):
        parse_table(bad)
    with pytest.raises(FuzzyError, match="rule table row 0 has 8 entries"):
        FuzzyScheduler(rules=RuleBase(kd=TABLE_KD_PRINTED))


@pytest.mark.parametrize("evaluation", EVALUATIONS)
def test_input_errors(evaluation: str) -> None:
    sched = FuzzyScheduler(FuzzyConfig(evaluation=evaluation))
    with pytest.raises(FuzzyInputError, match=r"^e must have shape \(4,\), got \(3,\)$"):
        sched.gains(np.zeros(3), np.zeros(4))
    with pytest.raises(FuzzyInputError, match=r"^de must be finite, got \[0.0, nan, 0.0, 0.0\]$"):
        sched.gains(np.zeros(4), np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(FuzzyInputError, match=r"^joint must be 0..3, got 4$"):
        sched.surface(4, 0.0, 0.0)
    with pytest.raises(FuzzyInputError, match=r"^e must be finite, got \[inf, 0.0, 0.0, 0.0\]$"):
        sched.gains(np.array([np.inf, 0.0, 0.0, 0.0]), np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(FuzzyInputError, match=r"^de must have shape \(4,\), got \(2, 4\)$"):
        sched.gains(np.zeros(4), np.zeros((2, 4)))
    strict = FuzzyScheduler(FuzzyConfig(outside="raise", evaluation=evaluation))
    strict.gains(np.array(strict.config.e_max), np.array(strict.config.de_min))  # edges ok
    with pytest.raises(FuzzyInputError, match=r"^e outside its physical domain: \[0.06, "):
        strict.gains(np.array([0.06, 0.0, 0.0, 0.0]), np.zeros(4))


@pytest.mark.parametrize("kwargs, message", [
    ({"e_min": (-0.05, -0.01, -0.05)}, r"^e_min must have 4 entries, got 3$"),
    ({"de_max": (0.05, -0.02, 0.05, 0.05)},
     r"^de_min\[1\] = -0.01 must be below de_max\[1\] = -0.02$"),
    ({"kp_min": 2000.0}, r"^kp_min = 2000.0 must be below kp_max = 2000.0$"),
    ({"kd_max": -90.0}, r"^kd_min = -80.0 must be below kd_max = -90.0$"),
    ({"mapping": "zero_centred", "de_min": (0.0, -0.01, -0.01, -0.01)},
     r"^mapping 'zero_centred' needs de_min\[0\] < 0 < de_max\[0\], got \[0.0, 0.05\]$"),
    ({"mapping": "zero_centred", "kd_min": 10.0},
     r"^mapping 'zero_centred' needs kd_min < 0 < kd_max, got \[10.0, 120.0\]$"),
    ({"mapping": "affine"}, r"^mapping = 'affine' is not one of: linear, zero_centred$"),
    ({"outside": "wrap"}, r"^outside = 'wrap' is not one of: saturate, raise$"),
    ({"output_points": 600}, r"^output_points = 600 must be at least 13 with "
                             r"\(output_points - 1\) a multiple of 6"),
    ({"output_points": 7}, r"^output_points = 7 must be at least 13"),
    ({"evaluation": "table"}, r"^evaluation = 'table' is not one of: surface, exact$"),
    ({"surface_resolution": 15}, r"^surface_resolution = 15 must be even and at least 2, "
                                 r"so the grid contains the lines where the surface has kinks$"),
    ({"surface_resolution": 0}, r"^surface_resolution = 0 must be even and at least 2"),
])
def test_config_errors(kwargs: dict, message: str) -> None:
    with pytest.raises(FuzzyConfigError, match=message):
        FuzzyConfig(**kwargs)


def test_config_defaults_are_the_paper_values_and_build_from_params() -> None:
    cfg = FuzzyConfig()
    assert cfg.e_min == (-0.05, -0.01, -0.05, -0.01) and cfg.e_max == (0.05, 0.01, 0.05, 0.01)
    assert cfg.de_min == (-0.01,) * 4 and cfg.de_max == (0.05,) * 4
    assert (cfg.kp_min, cfg.kp_max, cfg.kd_min, cfg.kd_max) == (-500, 2000, -80, 120)
    flat = {"fuzzy.mapping": "zero_centred", "fuzzy.e_max": [0.04, 0.01, 0.04, 0.01],
            "fuzzy.output_points": 1201}
    built = build(FuzzyConfig, flat, "fuzzy.")
    assert built == dataclasses.replace(cfg, mapping="zero_centred",
                                        e_max=(0.04, 0.01, 0.04, 0.01), output_points=1201)
    with pytest.raises(ParameterError, match=r"^unknown parameter 'fuzzy.gain'$"):
        build(FuzzyConfig, {"fuzzy.gain": 1.0}, "fuzzy.")
    with pytest.raises(ParameterError, match=r"^parameter 'fuzzy.mapping' = 'x' is not one of"):
        build(FuzzyConfig, {"fuzzy.mapping": "x"}, "fuzzy.")
    with pytest.raises(ParameterError, match=r"^e_min\[2\] = 0.1 must be below e_max\[2\]"):
        build(FuzzyConfig, {"fuzzy.e_min": [-0.05, -0.01, 0.1, -0.01]}, "fuzzy.")


# -- precomputed surface (evaluation 'surface', the 1 kHz path) ------------------------------
SURFACE_BOUND = 1e-3  # max |surface - exact| as a fraction of the output range (docs/fuzzy.md)


def _off_grid_inputs(cfg: FuzzyConfig, joint: int, n: int, seed: int) -> tuple:
    """n random (e, de) over the domain widened by 10 % each side, plus points a hair off
    the lines where the surface has kinks (set centres, quarter points, diagonals)."""
    rng = np.random.default_rng(seed)
    lo = np.array([cfg.e_min[joint], cfg.de_min[joint]])
    hi = np.array([cfg.e_max[joint], cfg.de_max[joint]])
    span = hi - lo
    pts = rng.uniform(lo - 0.1 * span, hi + 0.1 * span, size=(n, 2))
    t = rng.uniform(0.0, 1.0, n // 2)  # on the diagonal of a random unit cell, jittered
    cell = rng.integers(0, 6, size=(n // 2, 2))
    diag = (cell + t[:, None] + rng.normal(0.0, 1e-3, (n // 2, 2))) / 6.0
    pts = np.concatenate([pts, lo + span * np.clip(diag, 0.0, 1.0)])
    return pts[:, 0], pts[:, 1]


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_surface_stays_within_its_bound_of_the_exact_scheduler(mapping: str) -> None:
    fast = FuzzyScheduler(FuzzyConfig(mapping=mapping))
    exact = FuzzyScheduler(FuzzyConfig(mapping=mapping, evaluation="exact"))
    cfg = fast.config
    worst = []
    for joint in (0, 1):
        e, de = _off_grid_inputs(cfg, joint, 3000, seed=11 + joint)
        kp, kd = fast.surface(joint, e, de)
        kp_x, kd_x = exact.surface(joint, e, de)
        worst.append((np.max(np.abs(kp - kp_x)) / (cfg.kp_max - cfg.kp_min),
                      np.max(np.abs(kd - kd_x)) / (cfg.kd_max - cfg.kd_min)))
        assert np.ptp(kp_x) > 0.5 * (cfg.kp_max - cfg.kp_min)  # the set spans the surface
    assert max(max(w) for w in worst) < SURFACE_BOUND
    assert max(max(w) for w in worst) > 1e-6  # off-grid: really an interpolation


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_surface_gains_equal_the_vectorised_surface_and_the_exact_at_nodes(mapping) -> None:
    fast = FuzzyScheduler(FuzzyConfig(mapping=mapping))
    exact = FuzzyScheduler(FuzzyConfig(mapping=mapping, evaluation="exact"))
    rng = np.random.default_rng(5)
    for _ in range(20):
        e, de = rng.uniform(-0.06, 0.06, 4), rng.uniform(-0.02, 0.06, 4)
        got = fast.gains(e, de)
        for j in range(4):  # the plain-float path against the numpy one
            kp, kd = fast.surface(j, e[j], de[j])
            assert kp == pytest.approx(got.d_kp[j], abs=1e-9)
            assert kd == pytest.approx(got.d_kd[j], abs=1e-9)
        ref = exact.gains(e, de)
        assert np.max(np.abs(got.d_kp - ref.d_kp)) < SURFACE_BOUND * 2500.0
    # at grid nodes (fuzzy u, v multiples of 1 / resolution) the surface is the exact value
    cfg = fast.config
    nodes = -3.0 + np.arange(0, 193, 7) / cfg.surface_resolution
    u, v = (g.ravel() for g in np.meshgrid(nodes, nodes))
    e = from_fuzzy(u, cfg.e_min[0], cfg.e_max[0], fast.mapping)
    de = from_fuzzy(v, cfg.de_min[0], cfg.de_max[0], fast.mapping)
    for a, b in zip(fast.surface(0, e, de), exact.surface(0, e, de)):
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-8)


def test_surface_error_shrinks_with_resolution() -> None:
    exact = FuzzyScheduler(FuzzyConfig(evaluation="exact"))
    cfg = exact.config
    e, de = _off_grid_inputs(cfg, 0, 2000, seed=3)
    kp_x, _ = exact.surface(0, e, de)
    err = {r: np.max(np.abs(FuzzyScheduler(FuzzyConfig(surface_resolution=r))
                            .surface(0, e, de)[0] - kp_x)) for r in (8, 16)}
    assert err[16] < 0.5 * err[8]  # second order away from the kinks: about 1/4
    assert FuzzyScheduler(FuzzyConfig(surface_resolution=16)).evaluation.value == "surface"
