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
from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from scara_common.cdr import CdrWriter
from scara_common.stamps import split_ns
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
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


@lru_cache(maxsize=64)
def _rgba(rgb: tuple[float, ...], a: float = 1.0) -> ColorRGBA:
    """A shared (never modified) colour: messages copy it when they are serialized."""
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))


def _points(rows: Iterable[Sequence[float]]) -> list[Point]:
    return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in rows]


class MarkerSpec(NamedTuple):
    """What one marker shows, before it is a message: `to_message` makes the rclpy
    Marker, `marker_array_cdr` the serialized MarkerArray (the same message; tested)."""

    ns: str
    type: int
    width: float  # scale x = y = z
    rgb: tuple[float, float, float]
    alpha: float = 1.0
    points: Array | None = None  # (k, 3)
    colors: tuple[tuple[float, float, float], ...] = ()  # per point, alpha 1
    position: Array | None = None  # pose position (else the origin)
    scale_xy: float | None = None  # a disc's diameter (scale z stays `width`)
    text: str = ""


def to_message(spec: MarkerSpec, stamp: Time) -> Marker:
    m = Marker(ns=spec.ns, id=0, type=spec.type, action=Marker.ADD)
    m.header.frame_id = FRAME
    m.header.stamp = stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(spec.width)
    if spec.scale_xy is not None:
        m.scale.x = m.scale.y = float(spec.scale_xy)
    m.color = _rgba(spec.rgb, spec.alpha)
    if spec.position is not None:
        m.pose.position = Point(x=float(spec.position[0]), y=float(spec.position[1]),
                                z=float(spec.position[2]))
    if spec.points is not None:
        m.points = _points(spec.points)
    if spec.colors:
        m.colors = [_rgba(rgb) for rgb in spec.colors]
    m.text = spec.text
    return m


def marker_array(specs: Iterable[MarkerSpec], stamp_ns: int) -> MarkerArray:
    """The MarkerArray of `specs` at `stamp_ns` (rclpy messages)."""
    st = _time(stamp_ns)
    return MarkerArray(markers=[to_message(sp, st) for sp in specs])


def marker_array_cdr(specs: Sequence[MarkerSpec], stamp_ns: int) -> bytes:
    """The MarkerArray of `specs` at `stamp_ns`, serialized (CDR, little endian) without
    building rclpy messages: 4-5x faster for the bags' 26 arrays per run."""
    w = CdrWriter()
    w.uint32(len(specs))
    for sp in specs:
        w.time(stamp_ns)
        w.string(FRAME)
        w.string(sp.ns)
        w.int32s(0, sp.type, Marker.ADD)
        pos = (0.0, 0.0, 0.0) if sp.position is None else sp.position
        xy = sp.width if sp.scale_xy is None else sp.scale_xy
        w.float64s((float(pos[0]), float(pos[1]), float(pos[2]), 0.0, 0.0, 0.0, 1.0,
                    float(xy), float(xy), float(sp.width)))  # pose, scale
        w.float32s((*sp.rgb, sp.alpha))
        w.int32s(0, 0)  # lifetime
        w.boolean(False)  # frame_locked
        pts = () if sp.points is None else np.asarray(sp.points, dtype=float)
        w.uint32(len(pts))
        if len(pts):
            w.float64s(pts.ravel().tolist())
        w.uint32(len(sp.colors))
        if sp.colors:
            w.float32s([c for rgb in sp.colors for c in (*rgb, 1.0)])
        w.string("")  # texture_resource
        w.time(0)  # texture: CompressedImage (header, format, data)
        w.string("")
        w.string("")
        w.uint32(0)
        w.uint32(0)  # uv_coordinates
        w.string(sp.text)
        w.string("")  # mesh_resource
        w.string("")  # mesh_file: filename, data
        w.uint32(0)
        w.boolean(False)  # mesh_use_embedded_materials
    return w.bytes()


def robot_specs(geom: RobotGeometry, radius: float, trail: Sequence[Array] = (),
                label: str = "", config: MarkerConfig = MarkerConfig()) -> list[MarkerSpec]:
    """The robot at one sample (namespaces in ROBOT_NS, in that order)."""
    upper_idx, lower_idx = (0, 2), (1, 3)
    spokes = np.array([[geom.upper, geom.C[i]] for i in upper_idx]
                      + [[geom.lower, geom.C[i]] for i in lower_idx])
    limb = tuple(LIMB_RGB[i] for i in range(4) for _ in (0, 1))
    path = list(trail) if len(trail) >= 2 else [geom.tool, geom.tool]
    grey = (0.5, 0.5, 0.5)
    return [
        MarkerSpec("proximal_links", Marker.LINE_LIST, 0.02, grey,
                   points=np.stack([geom.A, geom.B], axis=1).reshape(-1, 3), colors=limb),
        MarkerSpec("distal_bars", Marker.LINE_LIST, 0.01, grey,
                   points=np.stack([geom.B, geom.C], axis=1).reshape(-1, 3), colors=limb),
        MarkerSpec("actuator_axes", Marker.LINE_LIST, 0.006, grey,
                   points=np.asarray(geom.axes).reshape(-1, 3), colors=limb),
        MarkerSpec("upper_platform", Marker.CYLINDER, 0.006, (0.75, 0.2, 0.75), 0.6,
                   position=geom.upper, scale_xy=2.0 * float(radius)),
        MarkerSpec("lower_platform", Marker.CYLINDER, 0.006, (0.2, 0.2, 0.2), 0.6,
                   position=geom.lower, scale_xy=2.0 * float(radius)),
        MarkerSpec("platform_spokes", Marker.LINE_LIST, 0.008, (0.3, 0.3, 0.3),
                   points=spokes.reshape(-1, 3)),
        MarkerSpec("screw", Marker.LINE_LIST, 0.01, (0.55, 0.55, 0.6),
                   points=np.asarray(geom.screw, dtype=float).reshape(-1, 3)),
        MarkerSpec("end_effector", Marker.SPHERE, 0.025, (0.1, 0.1, 0.1),
                   position=geom.tool),
        MarkerSpec("tool_triad", Marker.LINE_LIST, 0.006, (1.0, 1.0, 1.0),
                   points=np.concatenate([[geom.tool, geom.tool + config.triad_length * ax]
                                          for ax in geom.tool_axes]),
                   colors=((1, 0, 0), (1, 0, 0), (0, 0.8, 0), (0, 0.8, 0), (0, 0, 1),
                           (0, 0, 1))),
        MarkerSpec("trail", Marker.LINE_STRIP, 0.004, (0.85, 0.1, 0.1),
                   points=np.array(path if config.trail else [geom.tool, geom.tool],
                                   dtype=float).reshape(-1, 3)),
        MarkerSpec("label", Marker.TEXT_VIEW_FACING, 0.03, (0.1, 0.1, 0.1),
                   position=np.array([geom.upper[0], geom.upper[1], geom.screw[0][2] + 0.04]),
                   text=label)]


def robot_markers(geom: RobotGeometry, stamp_ns: int, radius: float,
                  trail: Sequence[Array] = (), label: str = "",
                  config: MarkerConfig = MarkerConfig()) -> MarkerArray:
    """The robot at one sample (namespaces in ROBOT_NS, in that order)."""
    return marker_array(robot_specs(geom, radius, trail, label, config), stamp_ns)


def path_spec(points: Array) -> MarkerSpec:
    return MarkerSpec(PATH_NS, Marker.LINE_STRIP, 0.003, (0.1, 0.65, 0.2),
                      points=np.asarray(points, dtype=float).reshape(-1, 3))


def path_markers(points: Array, stamp_ns: int = 0) -> MarkerArray:
    """The planned Cartesian path X_d (N, 3) as one LINE_STRIP (ns `planned_path`)."""
    return marker_array([path_spec(points)], stamp_ns)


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

    def specs(self, n: int, theta: Array) -> list[MarkerSpec]:
        """The markers of sample `n` at measured joint angles `theta` (a due sample)."""
        guess = None if self.planned is None else self.planned[n, :4]
        geom = robot_geometry(self.kin, theta, self.config, guess)
        if self.config.trail:
            self.trail.append(geom.tool)
        return robot_specs(geom, self.kin.params.r, self.trail,
                           run_label(self.run_id, n, self.dt_ns), self.config)

    def sample(self, n: int, theta: Array) -> MarkerArray:
        """Markers of sample `n` at measured joint angles `theta` (a due sample)."""
        return marker_array(self.specs(n, theta), self.start_ns + n * self.dt_ns)


def run_markers(kin: Kinematics, config: MarkerConfig, run_id: str, start_ns: int,
                dt_ns: int, theta: Array, planned: Array | None = None, cdr: bool = False
                ) -> list[tuple[int, Any]]:
    """(stamp ns, markers) of a whole recorded run, `theta` (N, 4) per sample; `cdr`:
    each MarkerArray serialized (marker_array_cdr) instead of as a message."""
    theta = np.asarray(theta, dtype=float)
    run = RunMarkers(kin, config, len(theta), dt_ns, run_id, start_ns, planned)
    out: list[tuple[int, Any]] = []
    for n in range(len(theta)):
        if marker_due(n, len(theta), config.every):
            stamp = start_ns + n * dt_ns
            out.append((stamp, marker_array_cdr(run.specs(n, theta[n]), stamp) if cdr
                        else run.sample(n, theta[n])))
    return out
