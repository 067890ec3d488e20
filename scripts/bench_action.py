#!/usr/bin/env python3
"""Benchmark of the experiment action (issue 21): time from a goal to its first iteration.

In one run, on one leased domain: (a) a cell started by scripts/start_cell.sh takes GOALS
one-iteration goals of /coordinator/run_experiment; for each, the time from send_goal to
the first sample of its run on /joint_states (frame_id = the run id, seen by this process);
(b) the same for a cold start, scripts/run_experiment.sh --iterations 1: from launching the
script to the first sample of its run (process start, discovery, the coordinator's set-up,
bring-up; what today's one-experiment-per-start costs), COLD times. Medians and ratio.
Writes bench/results_action.json with the load average. Target: goal -> first iteration
<= 0.3 s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from scara_common.bench_stamp import bench_stamp

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
GOALS = 8
COLD = 2
TARGET_S = 0.3


def _first_sample(probe, seen: list, old: set, since: float, timeout: float = 120.0,
                  alive=lambda: True) -> float:
    """Seconds from `since` to the first sample of a new run (a frame_id not in `old`) on
    /joint_states; the run ids seen are added to `old`."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and alive():
        new = [t for t, f in seen if f not in old]
        if new:
            old.update(f for _, f in seen)
            seen.clear()
            return new[0] - since
        probe.spin(0.002)
    raise RuntimeError("no run sample seen")


def main() -> int:
    from scara_cell.domain_leases import lease_domain

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    subprocess.run([str(REPO / "scripts" / "build_ws.sh")], check=True)
    lease = lease_domain(graph_wait=1.5)
    try:
        return _main(lease.domain)
    finally:
        lease.release()


def _main(domain: int) -> int:
    from rclpy.action import ActionClient
    from sensor_msgs.msg import JointState

    from ros_helpers import Probe, ros_env
    from scara_common.ros_io import STREAM_QOS
    from scara_interfaces.action import RunExperiment

    env = ros_env(domain)
    load_before = os.getloadavg()[0]
    probe = Probe(domain, "bench_action")
    seen: list[tuple[float, str]] = []  # (arrival, run id) of run samples
    old: set[str] = set()
    probe.node.create_subscription(JointState, "/joint_states", lambda m: m.header.frame_id
                                   and seen.append((time.monotonic(), m.header.frame_id)),
                                   STREAM_QOS)
    warm, cold, cell_up = [], [], []
    tmp = Path(tempfile.mkdtemp(prefix="bench_action_"))
    client = None
    try:
        subprocess.run([str(REPO / "scripts" / "start_cell.sh")], env=env, check=True,
                       capture_output=True)
        client = ActionClient(probe.node, RunExperiment, "/coordinator/run_experiment")
        while not client.server_is_ready():
            probe.spin(0.05)
        for i in range(GOALS):
            t0 = time.monotonic()
            fut = client.send_goal_async(RunExperiment.Goal(iterations=1,
                                                            out_dir=str(tmp / f"g{i}")))
            warm.append(_first_sample(probe, seen, old, t0))
            while not fut.done():
                probe.spin(0.01)
            res = fut.result().get_result_async()
            while not res.done():
                probe.spin(0.01)
            assert res.result().result.success, res.result().result.reason
        subprocess.run([str(REPO / "scripts" / "stop_cell.sh")], env=env, check=True,
                       capture_output=True)
        for i in range(COLD):
            t0 = time.monotonic()
            p = subprocess.Popen([str(REPO / "scripts" / "run_experiment.sh"), "--iterations",
                                  "1", "--out", str(tmp / f"cold{i}")], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            cold.append(_first_sample(probe, seen, old, t0, alive=lambda: p.poll() is None))
            text = p.communicate(timeout=300)[0]
            up = [ln for ln in text.splitlines() if ln.startswith("[coordinator] cell up in ")]
            cell_up.append(float(up[0].split()[4]) if up else None)
    finally:
        if client is not None:
            client.destroy()  # before its context
        probe.close()
    w, c = float(np.median(warm)), float(np.median(cold))
    out = {"goals": GOALS, "goal_to_first_sample_s": warm, "goal_to_first_sample_s_median": w,
           "cold_start_to_first_sample_s": cold, "cold_start_to_first_sample_s_median": c,
           "coordinator_cell_up_s_cold": cell_up, "warm_over_cold": w / c,
           "target_s": TARGET_S, "target_met": w <= TARGET_S,
           "load_average_1min_before": load_before,
           "load_average_1min_after": os.getloadavg()[0]}
    (REPO / "bench").mkdir(exist_ok=True)
    (REPO / "bench" / "results_action.json").write_text(json.dumps({**bench_stamp(), **out}, indent=2) + "\n")
    print(json.dumps({k: v for k, v in out.items() if not isinstance(v, list)}, indent=2))
    return 0 if out["target_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
