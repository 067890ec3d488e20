"""visualization_msgs/MarkerArray of the robot (no rclpy): one builder for the live viewer
node and the coordinator's bags, so both hold the same messages for the same samples.

Every marker is in frame `base` (the markers carry the geometry; no TF tree is needed),
stamped with the sample's sim time, `action` ADD, no lifetime (a marker stays until the next
one of the same `ns`/`id` replaces it). Namespaces, one marker each (id 0):
proximal_links, distal_bars, actuator_axes (LINE_LIST, colour per limb), upper_platform,
lower_platform (CYLINDER discs of radius r), platform_spokes (centre -> C_i), screw,
end_effector (SPHERE), tool_triad (LINE_LIST x red, y green, z blue, rotated phi), trail
(LINE_STRIP of the measured tool position over the run), label (TEXT_VIEW_FACING: run id
and time into the run); and `planned_path` (LINE_STRIP of X_d, published once).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from scara_sim.kinematics import Kinematics
from scara_sim.markers import MarkerConfig, RobotGeometry, marker_due, robot_geometry
from scara_sim.model_api import Array

FRAME = "base"
LIMB_RGB = ((0.12, 0.47, 0.71), (1.0, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16))
ROBOT_NS = ("proximal_links", "distal_bars", "actuator_axes", "upper_platform",
            "lower_platform", "platform_spokes", "screw", "end_effector", "tool_triad",
            "trail", "label")
PATH_NS = "planned_path"


def _time(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


@lru_cache(maxsize=64)
def _rgba(rgb: tuple[float, ...], a: float = 1.0) -> ColorRGBA:
    """A shared (never modified) colour: messages copy it when they are serialized."""
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))


def _points(rows: Iterable[Sequence[float]]) -> list[Point]:
    return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in rows]


def _marker(ns: str, typ: int, stamp: Time, width: float, rgb: Sequence[float],
            a: float = 1.0) -> Marker:
    m = Marker(ns=ns, id=0, type=typ, action=Marker.ADD)
    m.header.frame_id = FRAME
    m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(width)
    m.color = _rgba(rgb, a)
    return m


def _limb_lines(ns: str, stamp: Time, width: float, ends: Array) -> Marker:
    """LINE_LIST of one segment per limb, `ends` (4, 2, 3), coloured by limb."""
    m = _marker(ns, Marker.LINE_LIST, stamp, width, (0.5, 0.5, 0.5))
    m.points = _points(ends.reshape(-1, 3))
    m.colors = [_rgba(LIMB_RGB[i]) for i in range(4) for _ in (0, 1)]
    return m


def _disc(ns: str, stamp: Time, centre: Array, radius: float, rgb: Sequence[float]
          ) -> Marker:
    m = _marker(ns, Marker.CYLINDER, stamp, 0.006, rgb, 0.6)
    m.pose.position = Point(x=float(centre[0]), y=float(centre[1]), z=float(centre[2]))
    m.scale.x = m.scale.y = 2.0 * float(radius)
    return m


def robot_markers(geom: RobotGeometry, stamp_ns: int, radius: float,
                  trail: Sequence[Array] = (), label: str = "",
                  config: MarkerConfig = MarkerConfig()) -> MarkerArray:
    """The robot at one sample (namespaces in ROBOT_NS, in that order)."""
    st = _time(stamp_ns)
    upper_idx, lower_idx = (0, 2), (1, 3)
    spokes = np.array([[geom.upper, geom.C[i]] for i in upper_idx]
                      + [[geom.lower, geom.C[i]] for i in lower_idx])
    spokes_m = _marker("platform_spokes", Marker.LINE_LIST, st, 0.008, (0.3, 0.3, 0.3))
    spokes_m.points = _points(spokes.reshape(-1, 3))
    screw = _marker("screw", Marker.LINE_LIST, st, 0.01, (0.55, 0.55, 0.6))
    screw.points = _points(geom.screw)
    tip = _marker("end_effector", Marker.SPHERE, st, 0.025, (0.1, 0.1, 0.1))
    tip.pose.position = Point(x=float(geom.tool[0]), y=float(geom.tool[1]),
                              z=float(geom.tool[2]))
    triad = _marker("tool_triad", Marker.LINE_LIST, st, 0.006, (1.0, 1.0, 1.0))
    triad.points = _points(np.concatenate(
        [[geom.tool, geom.tool + config.triad_length * ax] for ax in geom.tool_axes]))
    triad.colors = [_rgba(rgb) for rgb in ((1, 0, 0), (1, 0, 0), (0, 0.8, 0), (0, 0.8, 0),
                                            (0, 0, 1), (0, 0, 1))]
    path = list(trail) if len(trail) >= 2 else [geom.tool, geom.tool]
    trail_m = _marker("trail", Marker.LINE_STRIP, st, 0.004, (0.85, 0.1, 0.1))
    trail_m.points = _points(path if config.trail else [geom.tool, geom.tool])
    text = _marker("label", Marker.TEXT_VIEW_FACING, st, 0.03, (0.1, 0.1, 0.1))
    text.pose.position = Point(x=float(geom.upper[0]), y=float(geom.upper[1]),
                               z=float(geom.screw[0][2] + 0.04))
    text.text = label
    markers = [
        _limb_lines("proximal_links", st, 0.02, np.stack([geom.A, geom.B], axis=1)),
        _limb_lines("distal_bars", st, 0.01, np.stack([geom.B, geom.C], axis=1)),
        _limb_lines("actuator_axes", st, 0.006, geom.axes),
        _disc("upper_platform", st, geom.upper, radius, (0.75, 0.2, 0.75)),
        _disc("lower_platform", st, geom.lower, radius, (0.2, 0.2, 0.2)),
        spokes_m, screw, tip, triad, trail_m, text]
    return MarkerArray(markers=markers)


def path_markers(points: Array, stamp_ns: int = 0) -> MarkerArray:
    """The planned Cartesian path X_d (N, 3) as one LINE_STRIP (ns `planned_path`)."""
    m = _marker(PATH_NS, Marker.LINE_STRIP, _time(stamp_ns), 0.003, (0.1, 0.65, 0.2))
    m.points = _points(np.asarray(points, dtype=float))
    return MarkerArray(markers=[m])


def path_poses(msg: Any) -> Array:
    """X_d (N, 4) = (x, y, z, phi about z) of a nav_msgs/Path (/planned_path_cartesian)."""
    out = [(p.pose.position.x, p.pose.position.y, p.pose.position.z,
            2.0 * math.atan2(p.pose.orientation.z, p.pose.orientation.w)) for p in msg.poses]
    return np.array(out, dtype=float).reshape(-1, 4)


def run_label(run_id: str, n: int, dt_ns: int) -> str:
    return f"{run_id}  t = {n * dt_ns * 1e-9:.3f} s"


class RunMarkers:
    """The markers of one run, fed sample by sample: same samples, same messages.
    `planned` (N, 3+) are the planned poses X_d(n), the forward kinematics' starting guess
    for sample n (two Newton steps instead of about eight from the home guess)."""

    def __init__(self, kin: Kinematics, config: MarkerConfig, n_samples: int, dt_ns: int,
                 run_id: str, start_ns: int, planned: Array | None = None) -> None:
        self.kin, self.config = kin, config
        self.n_samples, self.dt_ns = n_samples, dt_ns
        self.run_id, self.start_ns = run_id, start_ns
        self.trail: list[Array] = []
        self.planned = None if planned is None or len(planned) != n_samples else np.asarray(
            planned, dtype=float)

    def due(self, stamp_ns: int) -> int | None:
        """The sample index of `stamp_ns` when it gets markers, else None."""
        n, rest = divmod(stamp_ns - self.start_ns, self.dt_ns)
        if rest or not 0 <= n < self.n_samples:
            return None
        return n if marker_due(n, self.n_samples, self.config.every) else None

    def sample(self, n: int, theta: Array) -> MarkerArray:
        """Markers of sample `n` at measured joint angles `theta` (a due sample)."""
        guess = None if self.planned is None else self.planned[n, :4]
        geom = robot_geometry(self.kin, theta, self.config, guess)
        if self.config.trail:
            self.trail.append(geom.tool)
        return robot_markers(geom, self.start_ns + n * self.dt_ns, self.kin.params.r,
                             self.trail, run_label(self.run_id, n, self.dt_ns), self.config)


def run_markers(kin: Kinematics, config: MarkerConfig, run_id: str, start_ns: int,
                dt_ns: int, theta: Array, planned: Array | None = None
                ) -> list[tuple[int, MarkerArray]]:
    """(stamp ns, markers) of a whole recorded run, `theta` (N, 4) per sample."""
    theta = np.asarray(theta, dtype=float)
    run = RunMarkers(kin, config, len(theta), dt_ns, run_id, start_ns, planned)
    out = []
    for n in range(len(theta)):
        if marker_due(n, len(theta), config.every):
            out.append((start_ns + n * dt_ns, run.sample(n, theta[n])))
    return out
