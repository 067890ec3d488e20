"""The plant as the reference (issue 18, item 1): every sample within 1e-9 rad and 1e-8 rad/s
of an independent solution of the same ODE over one iteration of each law of the study.

The oracle (tests/_sim_helpers.py) is SciPy's DOP853 at rtol 1e-12, atol 1e-14 on the reduced
ODE Plant.xdot (model.forward), restarted at each hold interval with the torque that acted
over it (IterationRecord.tau_applied); the plant integrates the Pinocchio tree with
constraintDynamics (Cash-Karp 5(4), error-controlled). Global: the oracle replays the torques
from x[0]; local: each interval from the plant's own state. The old RK4 at 1 ms fails it.
"""

import numpy as np
import pytest

from _sim_helpers import oracle_interval, oracle_replay
from scara_control import engine
from scara_control.config import load_experiment

DT = 1e-3
TARGET_Q, TARGET_DQ = 1e-9, 1e-8  # issue 18 [rad], [rad/s]
M = 4  # dense output points per interval in the local check

BUILT_IN = ("fuzzy_adaptive_ilc", "d_ilc", "pd_ilc", "ocl_pd_ilc", "noilc", "feedforward_pd")


def _record(name: str, **over):  # noqa: ANN003, ANN202
    setup = engine.build_setup(load_experiment(None, 1, {"controller.name": name, **over}))
    return setup, engine.run_iteration(setup.controller, setup.simulator, setup.reference, 1)


@pytest.fixture(scope="module")
def records() -> dict:
    """law -> (setup, record), the default (adaptive) plant; the first iterations of laws
    whose records are equal bit for bit share one oracle (an ILC's first pass is its PD)."""
    return {name: _record(name) for name in BUILT_IN}


@pytest.fixture(scope="module")
def oracle(records) -> dict:  # noqa: ANN001
    """law -> the oracle's replay (N, 8) of the law's torques from its x[0], computed once per
    distinct record (the first passes of d_ilc, pd_ilc and feedforward_pd are one record)."""
    out: dict = {}
    for name, (setup, rec) in records.items():
        same = [o for o in out if np.array_equal(records[o][1].x, rec.x)
                and np.array_equal(records[o][1].tau_applied, rec.tau_applied)]
        out[name] = (out[same[0]] if same else
                     oracle_replay(setup.plant, rec.x[0], rec.tau_applied, DT))
    return out


@pytest.fixture(scope="module")
def local_fuzzy(records) -> np.ndarray:  # noqa: ANN001
    """(N-1, M+1, 8): the oracle from each state of the fuzzy law's record, at j dt / M."""
    setup, rec = records["fuzzy_adaptive_ilc"]
    return np.array([oracle_interval(setup.plant, rec.x[n], rec.tau_applied[n], DT, M)
                     for n in range(len(rec.tau_applied))])


def _max_errors(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    d = np.abs(a - b)
    return float(d[..., :4].max()), float(d[..., 4:].max())


def test_the_laws_records_differ_where_they_should(records) -> None:  # noqa: ANN001
    x = {name: rec.x for name, (_, rec) in records.items()}
    assert np.array_equal(x["d_ilc"], x["pd_ilc"]) and np.array_equal(x["d_ilc"],
                                                                       x["feedforward_pd"])
    for other in ("fuzzy_adaptive_ilc", "ocl_pd_ilc", "noilc"):
        assert not np.array_equal(x[other], x["d_ilc"])


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_sample_is_within_the_target_of_the_oracle(name, records, oracle) -> None:  # noqa: ANN001
    """Global: the plant's states against the oracle's replay of the same torques."""
    setup, rec = records[name]
    assert setup.plant.config.integrator.scheme == "adaptive"
    # the run passes through velocity reversals (where 1 ms RK4 is 1e-4 off)
    assert np.any(np.diff(np.sign(rec.x[:, 4:]), axis=0) != 0)
    eq, edq = _max_errors(rec.x, oracle[name])
    assert eq < TARGET_Q and edq < TARGET_DQ
    # measured (all six laws): 5.5e-11 to 7.6e-11 rad, 3.4e-10 to 4.3e-10 rad/s
    assert eq < 2e-10 and edq < 1e-9
    # and at its cost: measured 8.11 to 8.18 evaluations per interval, 143 to 148 at worst
    # (a broken stage coefficient the error control makes up for shows here)
    w = setup.simulator.data.work  # (the engine's dense output adds one evaluation per interval)
    extra = w.intervals if setup.simulator.dense_points > 1 else 0
    assert w.intervals == 250 and (w.evaluations - extra) / w.intervals < 8.6
    assert w.worst < 170


def test_every_interval_is_within_its_tolerance(records, local_fuzzy) -> None:  # noqa: ANN001
    """Local: each interval of the fuzzy law's record from the plant's own state."""
    _, rec = records["fuzzy_adaptive_ilc"]
    lq, ldq = _max_errors(rec.x[1:], local_fuzzy[:, -1])
    assert lq < 3e-12 and ldq < 1e-9  # measured 6.4e-13 rad, 2.3e-10 rad/s


def test_old_rk4_at_one_millisecond_fails_the_check() -> None:
    """The same check on the plant before issue 18 (scheme rk4, 1 sub-step), over the first
    60 intervals (the start, at rest: the closed loop dithers about zero velocity)."""
    setup, rec = _record("feedforward_pd", **{"integrator.scheme": "rk4"})
    glob = oracle_replay(setup.plant, rec.x[0], rec.tau_applied[:60], DT)
    eq, edq = _max_errors(rec.x[:61], glob)
    # measured 7.5e-8 rad, 3.7e-5 rad/s (the whole iteration: 1.0e-5 rad, 1.9e-4 rad/s)
    assert eq > 30 * TARGET_Q and edq > 1e3 * TARGET_DQ
    # 4 per interval, and 1 more for the dense output's end acceleration (dense_points > 1)
    w = setup.simulator.data.work
    assert w.evaluations == 5 * w.intervals


def test_dense_output_against_the_oracle(records, local_fuzzy) -> None:  # noqa: ANN001
    """step_dense along the fuzzy law's record, from the record's own states: x_next equals
    the record bit for bit, and the interior states agree with the oracle's."""
    setup, rec = records["fuzzy_adaptive_ilc"]
    plant, data = setup.plant, setup.plant.new_data()  # the same plant, a data of its own
    dense = []
    for n in range(len(rec.tau_applied)):
        x_next, xs = plant.step_dense(data, rec.x[n], rec.tau_applied[n], DT, M)
        assert np.array_equal(x_next, rec.x[n + 1])
        dense.append(xs)
    eq, edq = _max_errors(np.array(dense), local_fuzzy[:, 1:-1])
    assert eq < 3e-12 and edq < 3e-9  # measured 6.2e-13 rad, 1.5e-9 rad/s
