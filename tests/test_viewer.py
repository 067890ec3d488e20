"""The 3-D markers (scara_sim.markers / marker_msgs), the Foxglove layout and render_bag.sh.

Oracles: the robot's geometry written out here from params/robot.yaml and the pose the
joint angles were solved for (closed-form IK in, Newton FK inside the builder, so the
markers must land back on the pose's own attachment points); PIL counts the GIF's frames;
the topic table of docs/ros.md lists what the cell publishes.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
ROBOT = yaml.safe_load((REPO / "params" / "robot.yaml").read_text())["/**"][
    "ros__parameters"]["robot"]


def _kin():
    from scara_sim.kinematics import Kinematics
    from scara_sim.params import load_robot_params

    return Kinematics(load_robot_params())


def _oracle(pose):
    """A_i, C_i of `pose` from robot.yaml: A_i = (sx a_x, sy a_y, 0), C_i = platform centre
    + r u_i; limbs 1, 3 on the upper platform at z + gap - h phi / 2 pi."""
    signs = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    a = np.array([[sx * ROBOT["a_x"], sy * ROBOT["a_y"], 0.0] for sx, sy in signs])
    u = a / np.linalg.norm(a, axis=1, keepdims=True)
    x, y, z, phi = pose
    zu = z + ROBOT["platform_gap"] - ROBOT["h"] / (2 * math.pi) * phi
    c = np.array([[x, y, zu if i in (0, 2) else z] for i in range(4)]) + ROBOT["r"] * u
    return a, u, c


def _markers_by_ns(arr):
    return {m.ns: m for m in arr.markers}


def _pts(marker):
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def _random_poses(count, seed=3):
    from scara_sim.kinematics import KinematicsError

    kin, rng, out = _kin(), np.random.default_rng(seed), []
    while len(out) < count:
        pose = rng.uniform([-0.2, -0.12, -0.65, -1.0], [0.2, 0.12, -0.45, 1.0])
        try:
            kin.check_regular(pose)
        except KinematicsError:
            continue
        out.append(pose)
    return out


def test_bars_end_on_the_kinematics_points_for_random_poses():
    from scara_sim.marker_msgs import RunMarkers

    kin = _kin()
    from scara_sim.markers import MarkerConfig

    _seen: list = []
    for pose in _random_poses(25):
        theta = kin.inverse(pose)
        # FK from the home guess, or from a planned pose near it (as the cell does)
        planned = None if len(_seen) % 2 else np.array([pose + 1e-3, pose])
        _seen.append(pose)
        run = RunMarkers(kin, MarkerConfig(), 2, 1_000_000, "r-1", 5_000_000, planned)
        m = _markers_by_ns(run.sample(0, theta))
        a, u, c = _oracle(pose)
        th = theta[:, None]
        b = a + ROBOT["b"] * (np.cos(th) * u + np.sin(th) * np.array([0.0, 0.0, 1.0]))
        prox, dist = _pts(m["proximal_links"]), _pts(m["distal_bars"])
        assert np.max(np.abs(prox[0::2] - a)) < 1e-12
        assert np.max(np.abs(prox[1::2] - b)) < 1e-9
        assert np.max(np.abs(dist[0::2] - b)) < 1e-9
        assert np.max(np.abs(dist[1::2] - c)) < 1e-9
        assert np.allclose(np.linalg.norm(dist[1::2] - dist[0::2], axis=1), ROBOT["l"],
                           rtol=0, atol=1e-9)
        assert np.allclose(np.linalg.norm(prox[1::2] - prox[0::2], axis=1), ROBOT["b"],
                           rtol=0, atol=1e-9)
        tool = m["end_effector"].pose.position
        assert np.max(np.abs(np.array([tool.x, tool.y, tool.z]) - pose[:3])) < 1e-9
        triad = _pts(m["tool_triad"])
        x_axis = (triad[1] - triad[0]) / np.linalg.norm(triad[1] - triad[0])
        assert np.max(np.abs(x_axis - [math.cos(pose[3]), math.sin(pose[3]), 0.0])) < 1e-9
        upper = m["upper_platform"].pose.position
        assert abs(upper.z - (pose[2] - ROBOT["h"] / (2 * math.pi) * pose[3])) < 1e-9
        assert m["upper_platform"].scale.x == pytest.approx(2 * ROBOT["r"], abs=1e-15)
        assert {mk.header.frame_id for mk in m.values()} == {"base"}
        assert {mk.header.stamp.nanosec for mk in m.values()} == {5_000_000}


def test_every_kth_sample_and_the_last_get_markers():
    from scara_sim.markers import marker_samples

    for n, k in ((251, 10), (251, 7), (251, 1), (251, 250), (5, 10)):
        got = marker_samples(n, k)
        want = math.ceil(n / k) + (1 if (n - 1) % k else 0)
        assert len(got) == want and got[0] == 0 and got[-1] == n - 1, (n, k, got)
        assert all(s % k == 0 for s in got[:-1])


def test_run_markers_trail_follows_the_measured_tool():
    from scara_sim.marker_msgs import run_markers
    from scara_sim.markers import MarkerConfig

    kin = _kin()
    poses = _random_poses(21, seed=5)
    theta = np.array([kin.inverse(p) for p in poses])
    out = run_markers(kin, MarkerConfig(every=10), "s-2", 7_000_000_000, 1_000_000, theta)
    assert [s for s, _ in out] == [7_000_000_000 + n * 1_000_000 for n in (0, 10, 20)]
    trail = _pts(_markers_by_ns(out[-1][1])["trail"])
    assert np.max(np.abs(trail - np.array([poses[n][:3] for n in (0, 10, 20)]))) < 1e-9
    assert _markers_by_ns(out[1][1])["label"].text == "s-2  t = 0.010 s"


def test_marker_config_ranges():
    from scara_common.config import ParameterError, build
    from scara_sim.markers import MarkerConfig

    with pytest.raises(ParameterError, match=r"'markers.every' = 0 is below its minimum 1"):
        build(MarkerConfig, {"markers.every": 0}, "markers.")
    with pytest.raises(ParameterError, match=r"unknown parameter 'markers.evry'"):
        build(MarkerConfig, {"markers.evry": 5}, "markers.")


# -- Foxglove layout ---------------------------------------------------------------------
def _ros_md_topics() -> set[str]:
    text = (REPO / "docs" / "ros.md").read_text()
    table = text.split("## Topics", 1)[1].split("\n## ", 1)[0]
    return set(re.findall(r"^\| `(/[a-z_]+)` \|", table, flags=re.M))


def _layout_topics(layout) -> tuple[set[str], set[str], set[str]]:
    """(topics the panels read, user-script inputs, user-script outputs) of a layout."""
    read = set()
    for key, cfg in layout["configById"].items():
        for path in cfg.get("paths", []):
            read.add(path["value"].split(".", 1)[0])
        read |= set(cfg.get("topics", {}))
        if "topicPath" in cfg:
            read.add(cfg["topicPath"].split(".", 1)[0])
    inputs, outputs = set(), set()
    for script in layout.get("userNodes", {}).values():
        src = script["sourceCode"]
        inputs |= set(re.findall(r'"(/[^"]+)"', re.search(r"inputs = \[(.*?)\]", src).group(1)))
        outputs.add(re.search(r'output = "(/[^"]+)"', src).group(1))
    return read, inputs, outputs


def test_foxglove_layout_names_only_topics_the_cell_publishes():
    layout = json.loads((REPO / "docs" / "foxglove" / "scara_cell.json").read_text())
    published = _ros_md_topics()
    assert {"/robot_markers", "/joint_states", "/reference", "/joint_torque_cmd",
            "/iteration_errors"} <= published
    read, inputs, outputs = _layout_topics(layout)
    assert inputs == {"/reference", "/joint_states"}  # the joint error script's sources
    assert outputs == {"/studio_script/joint_error"}
    assert read - outputs <= published, read - outputs - published
    assert {"/robot_markers", "/iteration_errors", "/joint_torque_cmd",
            "/studio_script/joint_error"} <= read
    panels = layout["configById"]
    three_d = [v for k, v in panels.items() if k.startswith("3D!")]
    assert len(three_d) == 1 and three_d[0]["followTf"] == "base"
    assert three_d[0]["topics"]["/robot_markers"]["visible"] is True
    # the layout tree references exactly the configured panels
    tree_ids = set(re.findall(r"[A-Za-z0-9]+![a-z0-9]+", json.dumps(layout["layout"])))
    assert tree_ids == set(panels)


# -- render_bag.sh -----------------------------------------------------------------------
def _tiny_bag(folder: Path, samples: int = 25, every: int = 10) -> None:
    """A bag as the coordinator writes one: /joint_states (q + 1e-4 rad * n) and /reference
    (serialized with rosbags, as the cell's wire bytes are), the viewer's markers."""
    from rclpy.serialization import serialize_message

    from scara_cell.bag import BagWriter, typestore
    from scara_sim.marker_msgs import path_markers, run_markers
    from scara_sim.markers import MarkerConfig

    ts = typestore()
    T = ts.types
    kin = _kin()
    start, dt = 2_000_000_000, 1_000_000
    poses = np.array([[-0.15 + 0.3 * s / (samples - 1), 0.0, -0.55, 0.0]
                      for s in range(samples)])
    theta = np.array([kin.inverse(p) for p in poses])
    with BagWriter(folder) as bag:
        for topic, typ in (("/joint_states", "sensor_msgs/msg/JointState"),
                           ("/reference", "trajectory_msgs/msg/JointTrajectory"),
                           ("/robot_markers", "visualization_msgs/msg/MarkerArray")):
            bag.add_topic(topic, typ)
        bag.write("/robot_markers", start, serialize_message(path_markers(poses[:, :3])))
        zero = np.zeros(4)
        for n in range(samples):
            stamp = start + n * dt
            header = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](*divmod(stamp, 1_000_000_000)),
                frame_id="t-1")
            js = T["sensor_msgs/msg/JointState"](header, [], theta[n] + 1e-4 * n, zero, zero)
            point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
                theta[n], zero, zero, np.zeros(0), T["builtin_interfaces/msg/Duration"](0, 0))
            ref = T["trajectory_msgs/msg/JointTrajectory"](header, [], [point])
            bag.write("/joint_states", stamp, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            bag.write("/reference", stamp,
                      ts.serialize_cdr(ref, "trajectory_msgs/msg/JointTrajectory"))
        for stamp, arr in run_markers(kin, MarkerConfig(every=every), "t-1", start, dt, theta):
            bag.write("/robot_markers", stamp, serialize_message(arr))


def test_render_bag_writes_one_gif_frame_per_marker_sample(tmp_path):
    from PIL import Image

    from scara_cell.animation import read_run

    bag = tmp_path / "iteration_01"
    _tiny_bag(bag)
    run = read_run(bag)  # the joint error the inset plots: 1e-4 rad per sample
    assert np.allclose(run.error_deg, np.degrees(1e-4 * np.arange(25)), rtol=0, atol=1e-9)
    assert run.path.shape == (25, 3)
    out = tmp_path / "anim.gif"
    res = subprocess.run([str(REPO / "scripts" / "render_bag.sh"), str(bag), "--out", str(out),
                          "--dpi", "25"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "4 frames" in res.stdout  # samples 0, 10, 20 and the last, 24
    with Image.open(out) as im:
        assert im.n_frames == 4


def test_render_bag_refuses_a_bag_without_markers_and_a_bad_suffix(tmp_path):
    from scara_cell.animation import AnimationError, render

    from scara_cell.bag import BagWriter

    bag = tmp_path / "empty"
    with BagWriter(bag) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    with pytest.raises(AnimationError, match=r"has no /robot_markers messages to animate"):
        render([bag], tmp_path / "x.gif")
    with pytest.raises(AnimationError, match=r"output must be a \.gif or \.mp4 file, got "
                                             r"'x.png'"):
        render([bag], tmp_path / "x.png")


def test_set_markers_every_reaches_the_viewer_and_the_bag_markers(tmp_path):
    """`--set markers.every=5` goes to the viewer's section of overrides.yaml only (the
    coordinator declares no markers.*), and the coordinator's bag markers read it back."""
    from scara_common.config import ParameterError
    from scara_cell.bag_markers import bag_markers
    from scara_control.overrides import route, write_run_params

    routed = route({"markers.every": 5})
    assert {n: v for n, v in routed.items() if v} == {"viewer": {"markers.every": 5}}
    write_run_params(REPO / "params", tmp_path / "p", {"markers.every": 5})
    kin, config = bag_markers(tmp_path / "p")
    assert config.every == 5 and kin.params.l == ROBOT["l"]
    write_run_params(REPO / "params", tmp_path / "q", {"markers.every": 0})
    with pytest.raises(ParameterError, match=r"'markers.every' = 0 is below its minimum 1"):
        bag_markers(tmp_path / "q")


def test_bag_markers_cdr_is_the_viewers_message():
    """run_markers(cdr=True) (the bags' path: MarkerArray serialized in place) against the
    viewer's rclpy messages, both through rclpy's deserializer (float32 colours)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from scara_sim.kinematics import Kinematics
    from scara_sim.marker_msgs import marker_array_cdr, path_markers, path_spec, run_markers
    from scara_sim.markers import MarkerConfig
    from scara_sim.params import RobotParams

    kin = Kinematics(RobotParams())
    rng = np.random.default_rng(5)
    theta = kin.inverse(np.array([0.0, 0.0, -0.7, 0.1])) + rng.normal(size=(31, 4)) * 1e-3
    for config in (MarkerConfig(every=10), MarkerConfig(every=3, trail=False)):
        msgs = run_markers(kin, config, "s-3", 7_000_000_000, 1_000_000, theta)
        cdrs = run_markers(kin, config, "s-3", 7_000_000_000, 1_000_000, theta, cdr=True)
        assert [t for t, _ in msgs] == [t for t, _ in cdrs] and len(msgs) > 3
        for (_, m), (_, c) in zip(msgs, cdrs):
            assert deserialize_message(c, MarkerArray) == deserialize_message(
                serialize_message(m), MarkerArray)
    pts = rng.normal(size=(5, 3))
    assert deserialize_message(marker_array_cdr([path_spec(pts)], 42), MarkerArray) == \
        deserialize_message(serialize_message(path_markers(pts, 42)), MarkerArray)
