"""Animation of recorded iterations: the bag's own /robot_markers drawn in 3-D (matplotlib).

    python -m scara_cell.animation BAG [BAG ...] [--out FILE.gif|.mp4] [--dpi 60]
    python -m scara_cell.animation --run RUN_FOLDER --out FILE.gif   # first | last bag

One column per bag: a 3-D view of the markers of each recorded sample (links, bars, axes,
platforms, screw, tool triad, trail; the planned path in green), titled with the time
into the run, and under it the joint error magnitude max_i |q_d,i - q_i| [deg] over the run
(from /reference and /joint_states, log scale) with a cursor at the frame's time. One frame
per /robot_markers sample (every k-th sample of the run, and its last); the columns are
drawn in step, so two bags of the same path compare frame by frame. Bags are decoded with
rosbags (Jazzy typestore).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from scara_cell.bag import typestore
from scara_common.stamps import stamp_ns

MARKERS = "/robot_markers"
PATH_NS = "planned_path"
# visualization_msgs/Marker types drawn here
LINE_STRIP, LINE_LIST, SPHERE, CYLINDER, TEXT = 4, 5, 2, 3, 9


class AnimationError(ValueError):
    """A bag cannot be animated (unreadable, no markers) or an output is not supported."""


@dataclass(frozen=True)
class RecordedRun:
    """What one bag gives the animation."""

    name: str
    frames: list[tuple[int, Any]]  # (stamp ns, MarkerArray) of the robot, in time order
    path: np.ndarray  # (M, 3) planned path points (the planned_path marker)
    t: np.ndarray  # (N,) time into the run [s] of each /joint_states sample
    error_deg: np.ndarray  # (N,) max_i |q_d,i - q_i| [deg]
    start_ns: int


def read_run(bag: str | Path) -> RecordedRun:
    """The robot markers, planned path and joint errors of one iteration bag."""
    from rosbags.rosbag2 import Reader

    bag = Path(bag)
    ts = typestore()
    frames: list[tuple[int, Any]] = []
    path = np.zeros((0, 3))
    q: dict[int, np.ndarray] = {}
    qd: dict[int, np.ndarray] = {}
    try:
        with Reader(bag) as reader:
            conns = [c for c in reader.connections
                     if c.topic in (MARKERS, "/joint_states", "/reference")]
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = ts.deserialize_cdr(raw, conn.msgtype)
                if conn.topic == MARKERS:
                    if msg.markers and msg.markers[0].ns == PATH_NS:
                        path = np.array([[p.x, p.y, p.z] for p in msg.markers[0].points])
                    elif msg.markers:
                        frames.append((t_ns, msg))
                else:
                    stamp = stamp_ns(msg.header.stamp)
                    if conn.topic == "/joint_states":
                        q[stamp] = np.asarray(msg.position, dtype=float)
                    else:
                        qd[stamp] = np.asarray(msg.points[0].positions, dtype=float)
    except Exception as exc:  # rosbags raises several types for damaged or missing bags
        raise AnimationError(f"cannot read bag {bag}: {exc}") from exc
    if not frames:
        raise AnimationError(f"bag {bag} has no {MARKERS} messages to animate")
    stamps = sorted(set(q) & set(qd))
    start = stamps[0] if stamps else frames[0][0]
    err = np.array([np.max(np.abs(qd[s] - q[s])) for s in stamps]) * 180.0 / np.pi
    t = (np.array(stamps, dtype=np.int64) - start) * 1e-9
    return RecordedRun(bag.name, frames, path, t, err, start)


def _rgb(c: Any) -> tuple[float, float, float, float]:
    return (float(c.r), float(c.g), float(c.b), float(c.a))


def draw_markers(ax: Any, markers: Sequence[Any]) -> str:
    """Draw one MarkerArray's markers on a 3-D axes; returns the label text."""
    label = ""
    for m in markers:
        pts = np.array([[p.x, p.y, p.z] for p in m.points]).reshape(-1, 3)
        width = max(float(m.scale.x) * 120.0, 0.6)  # metres -> points, roughly
        if m.type == LINE_LIST:
            cols = [_rgb(c) for c in m.colors] or [_rgb(m.color)] * len(pts)
            for i in range(0, len(pts) - 1, 2):
                ax.plot(*pts[i:i + 2].T, color=cols[i], lw=width)
        elif m.type == LINE_STRIP and len(pts):
            ax.plot(*pts.T, color=_rgb(m.color), lw=width)
        elif m.type == SPHERE:
            p = m.pose.position
            ax.scatter([p.x], [p.y], [p.z], color=[_rgb(m.color)], s=25, depthshade=False)
        elif m.type == CYLINDER:
            p, r = m.pose.position, 0.5 * float(m.scale.x)
            a = np.linspace(0.0, 2.0 * np.pi, 25)
            ax.plot(p.x + r * np.cos(a), p.y + r * np.sin(a), np.full_like(a, p.z),
                    color=_rgb(m.color)[:3], lw=1.5)
        elif m.type == TEXT:
            label = m.text
    return label


def _limits(runs: Sequence[RecordedRun]) -> np.ndarray:
    pts = [r.path for r in runs if len(r.path)]
    for r in runs:
        for _, arr in r.frames[:1] + r.frames[-1:]:
            pts += [np.array([[p.x, p.y, p.z] for p in m.points]).reshape(-1, 3)
                    for m in arr.markers]
    allp = np.concatenate([p for p in pts if len(p)])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 0.02
    return np.stack([centre - half, centre + half], axis=1)


def render(bags: Sequence[str | Path], out: str | Path, dpi: int = 60, fps: int = 8,
           titles: Sequence[str] | None = None) -> tuple[Path, int]:
    """Animate the bags side by side into `out` (.gif, or .mp4 when ffmpeg is on PATH);
    returns (path, number of frames)."""
    out = Path(out)
    if out.suffix not in (".gif", ".mp4"):
        raise AnimationError(f"output must be a .gif or .mp4 file, got '{out.name}'")
    if out.suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise AnimationError("writing .mp4 needs ffmpeg on PATH; write a .gif instead")
    runs = [read_run(b) for b in bags]
    titles = list(titles) if titles else [r.name for r in runs]
    n_frames = max(len(r.frames) for r in runs)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, PillowWriter

    cols = len(runs)
    fig = plt.figure(figsize=(4.2 * cols, 4.6))
    grid = fig.add_gridspec(2, cols, height_ratios=(3.2, 1.0))
    lims = _limits(runs)
    emax = max(float(np.max(r.error_deg)) for r in runs if len(r.error_deg)) if any(
        len(r.error_deg) for r in runs) else 1.0
    views, cursors = [], []
    for j, run in enumerate(runs):
        ax = fig.add_subplot(grid[0, j], projection="3d")
        inset = fig.add_subplot(grid[1, j])
        if len(run.t):
            inset.semilogy(run.t, np.maximum(run.error_deg, 1e-12), color="tab:red", lw=1)
            inset.set_ylim(max(emax * 1e-4, 1e-12), emax * 2.0)
        inset.set_xlabel("t [s]", fontsize=7)
        inset.set_ylabel("max |e| [deg]", fontsize=7)
        inset.tick_params(labelsize=6)
        cursors.append(inset.axvline(0.0, color="k", lw=0.8))
        views.append(ax)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.1, hspace=0.15)

    def frame(i: int) -> None:
        for j, (ax, run) in enumerate(zip(views, runs)):
            stamp, arr = run.frames[min(i, len(run.frames) - 1)]
            ax.cla()
            if len(run.path):
                ax.plot(*run.path.T, color=(0.1, 0.65, 0.2), lw=1.0)
            label = draw_markers(ax, arr.markers)
            ax.set_xlim(*lims[0])
            ax.set_ylim(*lims[1])
            ax.set_zlim(*lims[2])
            ax.set_box_aspect((1.0, 1.0, 1.0))
            ax.view_init(elev=20, azim=-55)
            ax.tick_params(labelsize=5)
            t = (stamp - run.start_ns) * 1e-9
            ax.set_title(f"{titles[j]}\nt = {t:.3f} s" + (f"  ({label.split()[0]})"
                                                          if label else ""), fontsize=8)
            cursors[j].set_xdata([t, t])

    writer = PillowWriter(fps=fps) if out.suffix == ".gif" else FFMpegWriter(fps=fps)
    out.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(out), dpi):
        for i in range(n_frames):
            frame(i)
            writer.grab_frame()
    plt.close(fig)
    return out, n_frames


def still(out: str | Path, dpi: int = 90) -> Path:
    """docs/figures/robot_3d.png: the robot's markers at the home pose and at the pick
    path's extreme poses (start, highest point, end), built as the viewer builds them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scara_sim.marker_msgs import path_markers, robot_markers
    from scara_sim.markers import MarkerConfig, robot_geometry
    from scara_sim.render import HOME_POSE
    from scara_traj.path import load_path_config, make_reference
    from scara_cell.bag_markers import bag_markers

    kin, config = bag_markers()
    ref = make_reference(load_path_config(), kin)
    top = int(np.argmax(ref.pose[:, 2]))
    poses = [("home pose", HOME_POSE), ("path start (n = 0)", ref.pose[0]),
             (f"path top (n = {top})", ref.pose[top]),
             (f"path end (n = {len(ref.pose) - 1})", ref.pose[-1])]
    path = path_markers(ref.pose[:, :3]).markers
    fig = plt.figure(figsize=(13, 3.8))
    for j, (name, pose) in enumerate(poses):
        ax = fig.add_subplot(1, len(poses), j + 1, projection="3d")
        geom = robot_geometry(kin, kin.inverse(pose), config)
        draw_markers(ax, [*path, *robot_markers(geom, 0, kin.params.r, (), "",
                                                MarkerConfig(trail=False)).markers])
        ax.set_box_aspect((1.0, 1.0, 1.0))
        lim = 0.5
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(-0.75, 0.25)
        ax.view_init(elev=20, azim=-55)
        ax.tick_params(labelsize=6)
        ax.set_title(f"{name}\nX = {np.round(pose, 3).tolist()}", fontsize=8)
    fig.suptitle("/robot_markers of the parallel SCARA (frame base): links, bars, actuator "
                 "axes, sub-platforms, screw, tool triad; planned path in green", fontsize=9)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def first_last_bags(run: str | Path) -> list[Path]:
    """The first and last iteration bags of a run folder (one when it has one)."""
    bags = sorted(p for p in (Path(run) / "bags").glob("iteration_*") if p.is_dir())
    if not bags:
        raise AnimationError(f"run folder {run} has no bags/iteration_* folders")
    return bags[:1] if len(bags) == 1 else [bags[0], bags[-1]]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="render_bag", description=__doc__.splitlines()[0])
    ap.add_argument("bags", nargs="*", metavar="BAG", help="iteration bag folder(s)")
    ap.add_argument("--run", metavar="RUN", help="a run folder: its first and last bags")
    ap.add_argument("--out", metavar="FILE", help="output .gif or .mp4 (default BAG.gif)")
    ap.add_argument("--dpi", type=int, default=60)
    ap.add_argument("--fps", type=int, default=8)
    ap.add_argument("--still", metavar="PNG", help="only draw the home and pick-path poses")
    args = ap.parse_args(argv)
    if args.still:
        print(f"[render_bag] {still(args.still)}")
        return 0
    try:
        bags = list(args.bags) + (first_last_bags(args.run) if args.run else [])
        if not bags:
            ap.error("give a BAG or --run RUN")
        titles = None
        if args.run:
            titles = [f"iteration {int(Path(b).name.split('_')[-1])}" for b in bags]
        out = Path(args.out) if args.out else Path(str(bags[0]).rstrip("/") + ".gif")
        path, n = render(bags, out, dpi=args.dpi, fps=args.fps, titles=titles)
    except AnimationError as exc:
        print(f"[render_bag] error: {exc}", file=sys.stderr)
        return 2
    print(f"[render_bag] {n} frames -> {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
