"""The controller's nominal model: the robot's own parameters (robot.*, params/robot.yaml,
the plant's) times named mismatch factors (nominal.mismatch.*, params/controller.yaml),
plus the extras of the model-based law (nominal.ee_inertia); and the mismatch table that
every run's summary lists (src/scara_control/README.md, "The controller's nominal model").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from scara_common.config import ParameterError, build, field_names, param
from scara_sim.params import RobotParams


@dataclass(frozen=True)
class NominalExtras:
    """'nominal.*' beyond RobotParams: what the model-based law (`noilc`) adds to Eq. 2-3."""

    ee_inertia: float = param(8.0e-6, "the controller's end-effector inertia about z (Eq. 3a "
                              "leaves it out; used by noilc only)", "kg m^2", 0.0, 1.0)


def _factor(default: float, name: str) -> Any:
    return param(default, f"nominal {name} = robot.{name} x this factor", "", 0.0, 100.0)


# today's nominal masses (0.4336, 0.3071, 0.8614, 1.0161 kg) over robot.yaml's: exact ratios,
# so that robot.m x factor gives those numbers bit for bit (about 0.85, 1.15, 0.88, 1.14)
@dataclass(frozen=True)
class NominalMismatch:
    """'nominal.mismatch.*': the controller's model is the robot's own parameters (robot.*,
    the plant's) times these factors, so a --set robot.X moves plant and model together."""

    a_x: float = _factor(1.0, "a_x")
    a_y: float = _factor(1.0, "a_y")
    b: float = _factor(1.0, "b")
    l: float = _factor(1.0, "l")  # noqa: E741
    r: float = _factor(1.0, "r")
    h: float = _factor(1.0, "h")
    m_b: float = _factor(0.8500294059988237, "m_b")  # 0.4336 / 0.5101
    m_l: float = _factor(1.150187265917603, "m_l")  # 0.3071 / 0.2670
    m_1: float = _factor(0.8799673102461948, "m_1")  # 0.8614 / 0.9789
    m_2: float = _factor(1.1398923042405207, "m_2")  # 1.0161 / 0.8914
    g: float = _factor(1.0, "g")
    platform_gap_offset: float = param(0.0, "nominal platform_gap = robot.platform_gap + "
                                       "this offset (a factor would leave a zero gap zero)",
                                       "m", -0.4, 0.4)

    def __post_init__(self) -> None:
        for name in MISMATCH_FACTORS:
            v = getattr(self, name)
            if not v > 0.0:  # also NaN
                raise ParameterError(f"parameter 'nominal.mismatch.{name}' = {v!r}: a "
                                     "mismatch factor must be above 0")


MISMATCH_FACTORS = tuple(n for n in field_names(RobotParams) if n != "platform_gap")


def nominal_params(robot: RobotParams, mismatch: NominalMismatch) -> RobotParams:
    """The controller's nominal model parameters: robot.* x nominal.mismatch.*."""
    flat: dict[str, Any] = {f"nominal.{n}": getattr(robot, n) * getattr(mismatch, n)
                            for n in MISMATCH_FACTORS}
    flat["nominal.platform_gap"] = robot.platform_gap + mismatch.platform_gap_offset
    return build(RobotParams, flat, "nominal.", require_all=True)


def factor_for(robot_value: float, nominal_value: float) -> float:
    """The factor f with robot_value * f == nominal_value exactly (a case that changes the
    robot but not the controller's model, e.g. a payload); ParameterError if none."""
    f = nominal_value / robot_value
    for cand in (f, math.nextafter(f, math.inf), math.nextafter(f, -math.inf)):
        if robot_value * cand == nominal_value:
            return cand
    raise ParameterError(f"no factor gives {nominal_value!r} from {robot_value!r} exactly")


def check_no_absolute_nominal(names: Any) -> None:
    """ParameterError for a 'nominal.<robot parameter>' (the model before issue 20)."""
    for n in field_names(RobotParams):
        if f"nominal.{n}" in names:
            how = ("nominal.mismatch.platform_gap_offset, an offset" if n == "platform_gap"
                   else f"nominal.mismatch.{n}, a factor")
            raise ParameterError(f"parameter 'nominal.{n}' is no longer taken: the nominal "
                                 f"model is robot.* x nominal.mismatch.*; set {how}")


def build_nominal(flat: Mapping[str, Any]
                  ) -> tuple[RobotParams, NominalMismatch, NominalExtras]:
    """The controller's nominal model from its flat params (robot.*, nominal.*)."""
    check_no_absolute_nominal(flat)
    robot = build(RobotParams, flat, "robot.", require_all=True)
    mismatch = build(NominalMismatch, flat, "nominal.mismatch.")
    extra = {k: v for k, v in flat.items()
             if k.startswith("nominal.") and not k.startswith("nominal.mismatch.")}
    return nominal_params(robot, mismatch), mismatch, build(NominalExtras, extra, "nominal.")


def mismatch_table(config: Any) -> dict[str, dict[str, Any]]:
    """summary.json's 'nominal_mismatch': per parameter the robot's value, the nominal
    model's and the factor (platform_gap: the offset; ee_inertia: the plant's model.*)."""
    out: dict[str, dict[str, Any]] = {}
    for n in MISMATCH_FACTORS:
        out[n] = {"robot": getattr(config.robot, n), "nominal": getattr(config.nominal, n),
                  "factor": getattr(config.mismatch, n)}
    out["platform_gap"] = {"robot": config.robot.platform_gap,
                           "nominal": config.nominal.platform_gap,
                           "offset": config.mismatch.platform_gap_offset}
    plant_ee = getattr(getattr(config.plant, "model", None), "ee_inertia", None)
    ee = config.nominal_extras.ee_inertia
    out["ee_inertia"] = {"robot": plant_ee, "nominal": ee,
                         "factor": ee / plant_ee if plant_ee else None}
    return out


def mismatch_line(config: Any) -> str:
    """One line for a run's header: the parameters where the model differs from the robot."""
    rows = mismatch_table(config)
    diff = [f"{n} x {r['factor']:.4g}" for n, r in rows.items()
            if r.get("factor") not in (1.0, None) and n != "ee_inertia"]
    if rows["platform_gap"]["offset"]:
        diff.append(f"platform_gap {rows['platform_gap']['offset']:+g} m")
    ee = rows["ee_inertia"]
    what = ", ".join(diff) if diff else "none"
    return (f"nominal model = robot.* x nominal.mismatch.*: {what}; ee_inertia {ee['nominal']:g}"
            + (f" (plant {ee['robot']:g})" if ee["robot"] is not None else ""))
