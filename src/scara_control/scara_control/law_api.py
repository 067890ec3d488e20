"""The control-law interface: what a law is given and what it must answer (ROS-free).

A law is found by name in the registry (scara_control.laws), which reads the Python entry
points of group `scara.laws`; each entry point names a `LawSpec`:

    [project.entry-points."scara.laws"]
    p_ilc = "p_ilc_law.law:SPEC"

Construction: `spec.factory(LawContext)` with
    shared    ControllerConfig: name, kp0, kd0, feedforward, feedforward_sampling, stability
              (params 'controller.*', the same for every law)
    config    the law's own frozen dataclass (`spec.config`), built from the parameters under
              `spec.namespace` ('<namespace>.<field>'); declared as ROS parameters, with the
              descriptors of its `param(...)` fields, by the controller node
    reference the sampled path: q, dq, ddq (N, 4) arrays, dt, n_samples (fixed for the run)
    nominal   the controller's own model (scara_sim.lumped.LumpedDynamics: inverse,
              regressor, mass_matrix, kin); with end-effector inertia if `model_based`
    dt        the sample time [s]
    sections  the other parameter sections the spec asks for (`spec.sections`), built

Per iteration, in this order (batch engine, controller node and both cells alike):
    reset_iteration(); for n in 0..N-2: tau = command(n, q, dq)  [the torque (4,) held
    over [t_n, t_n+1] from the measurement of sample n]; observe(N-1, q, dq);
    end_iteration()  [the learning update; memory.iterations += 1].
State: `memory`, an ILCMemory (named (N, m) arrays + iterations) that the controller node
saves after each iteration and loads at start (ILCMemory.save/load); a law keeps everything
it learns across iterations there. `name` is the law's registered name; `samples` (N)
and `q_d` (the reference positions) are read by the stability check.
Stability check (stability.py): loop_gains(n) -> the linear (Kp, Kd) 4x4 gains the law
applies at sample n; gain_corners() -> the additive (dKp, dKd) extremes of any scheduling.
Most laws subclass scara_control.laws.base.FeedbackLaw (feedforward + PD + the protocol).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from scara_common.config import ParameterError

Array = NDArray[np.float64]
ENTRY_POINT_GROUP = "scara.laws"


class UnknownLawError(ParameterError):
    """No installed law has this name (the message lists the installed ones)."""


class LawPluginError(TypeError):
    """An entry point of group scara.laws could not be loaded or is not a LawSpec."""


@runtime_checkable
class Law(Protocol):
    """What the engine and the nodes call on a law (see the module text for the order)."""

    name: str
    memory: Any  # scara_control.memory.ILCMemory
    samples: int  # N, the reference's samples
    q_d: Array  # the reference positions (N, 4) (the stability check's path)

    def reset_iteration(self) -> None: ...

    def command(self, n: int, q: Array, dq: Array) -> Array: ...

    def observe(self, n: int, q: Array, dq: Array) -> Any: ...

    def end_iteration(self) -> None: ...

    def loop_gains(self, n: int) -> tuple[Array, Array]: ...

    def gain_corners(self) -> tuple[tuple[float, float], ...]: ...


@dataclass(frozen=True)
class LawContext:
    """What a law's factory is given (module text)."""

    shared: Any  # scara_control.config.ControllerConfig
    config: Any  # the law's own config dataclass
    reference: Any
    nominal: Any
    dt: float
    sections: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LawSpec:
    """One law's registration (the object an entry point names).

    name         the name of --controller / controller.name
    config       its frozen config dataclass (scara_common.config `param(...)` fields)
    namespace    the prefix of its parameters ('<namespace>.<field>'; by convention = name)
    factory      LawContext -> Law
    description  one line, for listings
    model_based  True: its nominal model includes nominal.ee_inertia (Eq. 3a has none)
    sections     {prefix: dataclass} of other parameter sections it reads (e.g. 'fuzzy')
    """

    name: str
    config: type
    namespace: str
    factory: Callable[[LawContext], Any]
    description: str = ""
    model_based: bool = False
    sections: Mapping[str, type] = field(default_factory=dict)
