"""Single-process cell: the cell's nodes in one process, served by one thread.

    ros2 run scara_cell single_process_cell --params DIR [--iterations N] [--out DIR]
                                               [--no-viewer] [--namespace NS] [--ros-args ...]

Trajectory, plant, controller, viewer and coordinator are built in one rclpy context, each
with its own `--ros-args` (its params files from DIR, as `overrides.param_files` gives the
four-process cell), like the nodes of a component container. One `LeanLoop` serves them
all: one wait set for every per-step subscription, one SingleThreadedExecutor for services,
timers and parameter services; there is no MultiThreadedExecutor and no second thread.
The coordinator drives it (its waits spin the whole cell). The observers (trajectory's
/clock, the coordinator's recorder, a watched viewer) are drained in batches while the
plant and controller exchange samples, and every remaining message is taken when the run's
last sample is out; the bags are stamped by sample time, so they are the four-process
cell's, byte for byte (tests/test_single_process.py, with the same `session`).

Lockstep only: the realtime plant's tick loop would hold the one thread. Exit codes are the
coordinator's (0 done, 1 failed, 2 parameter error, 128 + signal).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

from rclpy.utilities import remove_ros_args

from scara_common.ros_io import LeanLoop, run_node

NODES = ("trajectory", "plant", "controller", "viewer")  # then the coordinator


class NodeStartError(ValueError):
    """A node of the single-process cell could not start (the node and its error)."""


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="single_process_cell", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="parameters: the files of --params DIR (each node's as `ros2 run scara_cell "
        "controller --help` lists them, then DIR/overrides.yaml); ROS arguments after "
        "--ros-args apply to every node (-r __ns:=/NAMESPACE: the cell in a namespace)")
    ap.add_argument("--params", required=True, metavar="DIR",
                    help="the run's params folder (the launcher's <run>/params)")
    ap.add_argument("--iterations", type=int, default=15, metavar="N")
    ap.add_argument("--out", default="", metavar="DIR", help="run folder ('' = the "
                    "coordinator's default)")
    ap.add_argument("--no-viewer", action="store_true", help="without the viewer node")
    ap.add_argument("--namespace", default="", metavar="NS", help="the nodes in ROS "
                    "namespace NS (their params files namespaced in a temporary folder)")
    return ap


class SingleProcessCell:
    """The nodes of one cell on one LeanLoop; `.node` is the coordinator's."""

    def __init__(self, context: Any, params: Path, iterations: int, out: str,
                 viewer: bool = True, namespace: str = "") -> None:
        from scara_cell.controller_node import ControllerNode
        from scara_cell.coordinator_node import Coordinator
        from scara_control.overrides import check_namespace, ros_args
        from scara_sim.plant_node import PlantNode
        from scara_sim.viewer_node import ViewerNode
        from scara_traj.trajectory_node import TrajectoryNode

        if not params.is_dir():
            raise NodeStartError(f"--params {params}: not a folder")
        kinds = {"trajectory": TrajectoryNode, "plant": PlantNode,
                 "controller": ControllerNode, "viewer": ViewerNode}
        extra = {"plant": ["-p", "mode:=lockstep"],
                 "coordinator": ["-p", f"iterations:={iterations}", "-p", f"out_dir:={out}",
                                 "-p", "mode:=lockstep", "-p", f"params_dir:={params}"]}
        ns = check_namespace(namespace)
        self.loop = LeanLoop(None, context=context)
        self.parts: dict[str, Any] = {}
        with tempfile.TemporaryDirectory() as tmp:  # rcl reads the files at node creation
            for name in (*[n for n in NODES if viewer or n != "viewer"], "coordinator"):
                make = Coordinator if name == "coordinator" else kinds[name]
                try:
                    self.parts[name] = make(context, [*ros_args(params, name, ns, Path(tmp)),
                                                      *extra.get(name, [])], self.loop)
                except (TypeError, ValueError) as exc:
                    raise NodeStartError(f"node {ns}/{name}: {exc}") from exc
        self.coordinator = self.parts["coordinator"]
        self.node = self.coordinator.node
        self.nodes = [p.node for p in self.parts.values()]


def main(args: list[str] | None = None) -> int:
    from scara_cell.coordinator_node import interrupted, orphaned, spin

    argv = list(sys.argv if args is None else args)
    opts = parser().parse_args(remove_ros_args(argv)[1:])
    if opts.iterations < 1:
        print(f"[single_process_cell] parameter error: --iterations must be at least 1, "
              f"got {opts.iterations}", file=sys.stderr, flush=True)
        return 2
    params = Path(opts.params).expanduser().absolute()
    return run_node("single_process_cell", argv,
                    lambda ctx: SingleProcessCell(ctx, params, opts.iterations, opts.out,
                                                  not opts.no_viewer, opts.namespace),
                    lambda cell: spin(cell.coordinator),
                    on_interrupt=lambda cell, signum: interrupted(cell.coordinator, signum),
                    on_orphaned=lambda cell, why: orphaned(cell.coordinator, why))


if __name__ == "__main__":
    sys.exit(main())
