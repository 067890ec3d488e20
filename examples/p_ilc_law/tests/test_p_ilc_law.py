"""The P-type ILC plug-in on its own: the update against its formula, its config's checks,
and its registration (when the package is installed). Run: pytest examples/p_ilc_law/tests
"""

from importlib.metadata import entry_points
from types import SimpleNamespace

import numpy as np
import pytest

from p_ilc_law import SPEC, PIlcConfig, PTypeIlc
from scara_common.config import ParameterError
from scara_control.config import ControllerConfig
from scara_control.law_api import Law, LawContext

N = 30


def _law(config=PIlcConfig(), feedforward=False):
    t = np.arange(N) * 1e-3
    q = np.column_stack([np.sin(3.0 * t + j) for j in range(4)])
    ref = SimpleNamespace(q=q, dq=np.cos(q), ddq=np.zeros((N, 4)), dt=1e-3)
    nominal = SimpleNamespace(inverse=lambda q, dq, a: np.zeros(4))
    shared = ControllerConfig(name="p_ilc", feedforward=feedforward)
    return PTypeIlc(LawContext(shared, config, ref, nominal, 1e-3)), ref


def _iterate(law, ref, e, de):
    law.reset_iteration()
    taus = [law.command(n, ref.q[n] - e[n], ref.dq[n] - de[n]) for n in range(N - 1)]
    law.observe(N - 1, ref.q[-1] - e[-1], ref.dq[-1] - de[-1])
    law.end_iteration()
    return np.array(taus)


def test_update_is_gamma_p_times_the_shifted_error():
    gp = [6100.0, 5000.0, 4000.0, 3000.0]
    law, ref = _law(PIlcConfig(gamma_p=gp))
    assert isinstance(law, Law)
    rng = np.random.default_rng(3)
    e, de = rng.normal(size=(N, 4)) * 1e-4, rng.normal(size=(N, 4)) * 1e-3
    tau = _iterate(law, ref, e, de)
    kp, kd = np.array(law.shared.kp0), np.array(law.shared.kd0)
    np.testing.assert_allclose(tau, kp * e[:-1] + kd * de[:-1], rtol=0, atol=1e-10)  # u_1 = 0
    u = law.memory.get("u").copy()
    np.testing.assert_allclose(u[:-1], np.array(gp) * e[1:], rtol=0, atol=1e-10)
    assert np.all(u[-1] == 0.0) and law.memory.iterations == 1
    tau2 = _iterate(law, ref, e, de)  # the next iteration adds u_2(n) to the command
    np.testing.assert_allclose(tau2 - tau, u[:-1], rtol=0, atol=1e-10)


def test_shift_zero_learns_from_the_same_sample():
    law, ref = _law(PIlcConfig(shift=0, gamma_p=[2.0] * 4))
    e = np.full((N, 4), 1e-3)
    _iterate(law, ref, e, np.zeros((N, 4)))
    np.testing.assert_allclose(law.memory.get("u"), 2e-3, rtol=1e-9)


def test_config_is_checked_with_the_parameter_name():
    with pytest.raises(ParameterError, match=r"^parameter 'p_ilc.gamma_p' needs 4 entries, "
                       r"got 3$"):
        PIlcConfig(gamma_p=[1.0] * 3)


def test_registered_under_its_name():
    eps = [ep for ep in entry_points(group="scara.laws") if ep.name == "p_ilc"]
    if not eps:
        pytest.skip("scara-p-ilc-law is not installed (pip install examples/p_ilc_law)")
    from scara_control.laws import get_law
    assert eps[0].value == "p_ilc_law:SPEC" and get_law("p_ilc") is SPEC
    assert SPEC.config is PIlcConfig and SPEC.namespace == "p_ilc" and not SPEC.model_based
