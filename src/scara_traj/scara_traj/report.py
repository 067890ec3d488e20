"""Figures of a pick-path reference: text, JSON-ready dict and the Figure-6-style PNG."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from scara_traj.path import JointReference, PathReport, PickPath


class ReportError(ValueError):
    """A reference lacks what a report needs."""


def report_dict(report: PathReport) -> dict[str, Any]:
    """Plain dict of the figures (SI, joint peaks also in degrees)."""
    return {
        "n_samples": report.n_samples,
        "duration_s": report.duration,
        "path_length_m": report.path_length,
        "peak_lift_m": report.peak_lift,
        "peak_speed_m_s": report.peak_speed,
        "peak_accel_m_s2": report.peak_accel,
        "peak_jerk_m_s3": report.peak_jerk,
        "peak_joint_speed_rad_s": list(report.peak_joint_speed),
        "peak_joint_speed_deg_s": list(report.peak_joint_speed_deg),
        "peak_joint_accel_rad_s2": list(report.peak_joint_accel),
        "peak_joint_accel_deg_s2": list(report.peak_joint_accel_deg),
        "worst_cond": report.worst_cond,
        "worst_cond_time_s": report.worst_cond_time,
        "min_serial_margin": report.min_serial_margin,
        "start_pose": list(report.start_pose),
        "end_pose": list(report.end_pose),
    }


def format_report(report: PathReport) -> str:
    """Human-readable summary, one figure a line."""
    js = ", ".join(f"{v:.3f}" for v in report.peak_joint_speed)
    ja = ", ".join(f"{v:.1f}" for v in report.peak_joint_accel)
    jsd = ", ".join(f"{v:.1f}" for v in report.peak_joint_speed_deg)
    return "\n".join([
        f"samples                 {report.n_samples} over {report.duration:.3f} s",
        f"start pose              {_pose(report.start_pose)}",
        f"end pose                {_pose(report.end_pose)}",
        f"path length (xyz)       {report.path_length * 1e3:.2f} mm",
        f"peak lift               {report.peak_lift * 1e3:.3f} mm",
        f"peak Cartesian speed    {report.peak_speed:.3f} m/s",
        f"peak Cartesian accel    {report.peak_accel:.2f} m/s^2 "
        f"({report.peak_accel / 9.81:.2f} g)",
        f"peak Cartesian jerk     {report.peak_jerk:.0f} m/s^3",
        f"peak joint speed        [{js}] rad/s  ([{jsd}] deg/s)",
        f"peak joint accel        [{ja}] rad/s^2",
        f"worst condition number  {report.worst_cond:.3f} at t = "
        f"{report.worst_cond_time:.3f} s",
        f"min serial margin       {report.min_serial_margin:.3f} (|B_ii| / (b l))",
    ])


def _pose(p: tuple[float, ...]) -> str:
    return (f"x {p[0] * 1e3:.1f} mm, y {p[1] * 1e3:.1f} mm, z {p[2] * 1e3:.1f} mm, "
            f"phi {math.degrees(p[3]):.2f} deg")


def plot_reference(ref: JointReference, out: str | Path) -> Path:
    """Write the Cartesian path and the joint profiles (the paper's Figure 6) as PNG."""
    if ref.config is None or ref.report is None:
        raise ReportError("plot_reference needs a reference from make_reference "
                          "(its config and report are missing)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = PickPath(ref.config)
    start = ref.pose[0]
    heading = np.array([math.cos(ref.config.heading), math.sin(ref.config.heading)])
    along = (ref.pose[:, :2] - start[:2]) @ heading
    ctrl_along = (path.points[:, :2] - start[:2]) @ heading
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    corners = np.array([[0.0, 0.0], [0.0, ref.config.lift],
                        [ref.config.travel, ref.config.lift], [ref.config.travel, 0.0]])
    ax.plot(corners[:, 0] * 1e3, corners[:, 1] * 1e3, "k:", lw=1, label="corner polyline")
    ax.plot(ctrl_along * 1e3, (path.points[:, 2] - start[2]) * 1e3, "o--", color="0.6",
            ms=4, lw=1, label="B-spline control points")
    ax.plot(along * 1e3, (ref.pose[:, 2] - start[2]) * 1e3, "C0.-", ms=2, lw=1,
            label="reference (1 ms samples)")
    ax.set_xlabel("travel along heading [mm]")
    ax.set_ylabel("height above start [mm]")
    ax.set_title(f"pick path {ref.config.lift * 1e3:.0f} x {ref.config.travel * 1e3:.0f} x "
                 f"{ref.config.lift * 1e3:.0f} mm, z0 = {start[2] * 1e3:.0f} mm")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    for i, name in enumerate("xyz"):
        ax.plot(ref.t, (ref.pose[:, i] - start[i]) * 1e3, label=f"{name} - {name}0")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("displacement [mm]")
    ax.set_title("end-effector displacement")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[0, 2]
    ax.plot(ref.t, np.linalg.norm(ref.pose_dot[:, :3], axis=1), "C0", label="|v| [m/s]")
    ax2 = ax.twinx()
    ax2.plot(ref.t, np.linalg.norm(ref.pose_ddot[:, :3], axis=1), "C3",
             label="|a| [m/s^2]")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed [m/s]", color="C0")
    ax2.set_ylabel("acceleration [m/s^2]", color="C3")
    ax.set_title(f"end-effector speed (peak {ref.report.peak_speed:.2f} m/s) and "
                 f"acceleration (peak {ref.report.peak_accel:.1f} m/s^2)", fontsize=9)
    ax.grid(alpha=0.3)

    for ax, data, label in ((axes[1, 0], ref.q, "q_d [deg]"),
                            (axes[1, 1], ref.dq, "dq_d [deg/s]"),
                            (axes[1, 2], ref.ddq, "ddq_d [deg/s^2]")):
        for j in range(4):
            ax.plot(ref.t, np.degrees(data[:, j]), label=f"joint {j + 1}",
                    ls=("-", "--", "-.", ":")[j])
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[1, 0].set_title("joint references (IK)")
    axes[1, 1].set_title("joint velocities (velocity map)")
    axes[1, 2].set_title("joint accelerations (acceleration map)")
    fig.suptitle(f"pick-path reference: {ref.n_samples} samples, dt = {ref.dt * 1e3:g} ms, "
                 f"T = {ref.config.duration:g} s (joints 1/4 and 2/3 coincide when the "
                 "path is symmetric about the xz-plane)", fontsize=10)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
