"""Picture of the robot at a pose (matplotlib): 3-D view and top view with the layout labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scara_sim.kinematics import K_HAT, UPPER, Kinematics
from scara_sim.model_api import Array

HOME_POSE = np.array([0.0, 0.0, -0.55, 0.0])  # (x, y, z, phi): centre of the working heights
LIMB_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def robot_points(kin: Kinematics, pose: Array) -> dict[str, Array]:
    """A_i, B_i, C_i (4, 3), both platform centres and the end-effector tip for `pose`."""
    theta = kin.inverse(pose)
    lower = np.array(pose[:3], dtype=float)
    upper = lower + np.array([0.0, 0.0, kin.params.platform_gap - kin.screw * pose[3]])
    return {"A": kin.A_pts, "B": kin.elbow_points(theta), "C": kin.attachment_points(pose),
            "lower": lower, "upper": upper, "theta": theta}


def render_robot(kin: Kinematics, pose: Array = HOME_POSE, path: str | Path | None = None,
                 title: str = "parallel SCARA robot, home pose") -> Path | None:
    """Draw the robot at `pose`; save to `path` (PNG) when given and return the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = robot_points(kin, pose)
    a, b, c = pts["A"], pts["B"], pts["C"]
    fig = plt.figure(figsize=(12, 5.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    for i in range(4):
        col = LIMB_COLOURS[i]
        plat = "upper" if UPPER[i] else "lower"
        ax.plot(*np.c_[a[i], b[i]], color=col, lw=4, label=f"limb {i + 1} ({plat} platform)")
        ax.plot(*np.c_[b[i], c[i]], color=col, lw=1.5, ls="--")
        ax.quiver(*a[i], *(0.08 * kin.w[i]), color=col, arrow_length_ratio=0.3)
        ax.text(*(a[i] + np.array([0, 0, 0.03])), f"A{i + 1}", color=col)
        ax.text(*b[i], f"B{i + 1}", color=col)
        top.plot(*np.c_[a[i], b[i]][:2], color=col, lw=4)
        top.plot(*np.c_[b[i], c[i]][:2], color=col, lw=1.5, ls="--")
        top.annotate("", xy=(a[i] + 0.08 * kin.w[i])[:2], xytext=a[i][:2],
                     arrowprops={"arrowstyle": "->", "color": col})
        top.text(a[i][0], a[i][1] + 0.02, f"A{i + 1}, w{i + 1}", color=col, ha="center")
        top.text(c[i][0], c[i][1], f"C{i + 1}", color=col, fontsize=8)
    for name, idx, style in (("lower", [1, 3], "k-"), ("upper", [0, 2], "m-")):
        ring = c[idx]
        ax.plot(*ring.T, style, lw=3)
        ax.scatter(*pts[name], color=style[0], s=20)
        top.plot(*ring[:, :2].T, style, lw=3)
    tip = pts["lower"] - np.array([0.0, 0.0, 0.08])
    ax.plot(*np.c_[pts["upper"] + np.array([0, 0, 0.05]), tip], color="gray", lw=2)
    ax.text(*tip, "end-effector (phi about z)", color="gray", fontsize=8)
    origin = np.zeros(3)
    for vec, lab in ((np.array([1.0, 0, 0]), "x"), (np.array([0, 1.0, 0]), "y"), (K_HAT, "z")):
        ax.quiver(*origin, *(0.12 * vec), color="k", arrow_length_ratio=0.2)
        ax.text(*(0.14 * vec), lab)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_box_aspect((1.0, 0.8, 0.9))
    ax.view_init(elev=18, azim=-60)
    ax.legend(loc="upper left", fontsize=7)
    th = np.degrees(pts["theta"])
    ax.set_title(f"{title}\npose {np.round(pose, 3).tolist()}, "
                 f"theta = {np.round(th, 1).tolist()} deg", fontsize=9)
    top.set_aspect("equal")
    top.grid(True, alpha=0.3)
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_title("top view: solid = proximal links, dashed = equivalent bars,\n"
                  "black = lower platform (2, 4), magenta = upper platform (1, 3), "
                  "arrows = w_i (+theta lifts)", fontsize=8)
    fig.tight_layout()
    if path is None:
        plt.close(fig)
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
