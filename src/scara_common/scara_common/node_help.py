"""`ros2 run PKG EXE --help` of the cell's nodes (ROS-free): usage, what the node does (its
module's docstring), its parameters files and the ROS arguments it takes; the node does not
start (scara_common.ros_io.run_node prints this and exits 0)."""

from __future__ import annotations

from typing import Sequence

from scara_common.paths import NODE_FILES, DataNotFoundError, params_dir

HELP_FLAGS = ("-h", "--help")


def wants_help(argv: Sequence[str]) -> bool:
    """Whether the node's own arguments (before any --ros-args) ask for help."""
    own = []
    for a in argv[1:]:
        if a == "--ros-args":
            break
        own.append(a)
    return any(a in HELP_FLAGS for a in own)


def node_help(pkg: str, exe: str, doc: str | None) -> str:
    try:
        folder = str(params_dir())
    except DataNotFoundError:
        folder = "<share/scara_common/params>"
    files = NODE_FILES.get(exe, ())
    lines = [f"usage: ros2 run {pkg} {exe} [-h | --help]",
             "         [--ros-args [--params-file FILE]... [-p NAME:=VALUE]... "
             "[-r __ns:=/NAMESPACE] [-r FROM:=TO]...]", ""]
    lines += [(doc or "").strip(), ""]
    if files:
        lines.append("parameters files (the defaults, with comments; pass them in this "
                     "order,\nwith --params-file; a later file wins):")
        lines += [f"  {folder}/{f}.yaml" for f in files]
    else:
        lines.append("parameters: -p NAME:=VALUE (no parameters file)")
    lines += [f"every parameter of a running node: ros2 param list /{exe}; "
              f"ros2 param describe /{exe} NAME", "",
              "ROS arguments (after --ros-args):",
              "  --params-file FILE   parameters file (YAML), repeatable",
              "  -p NAME:=VALUE       one parameter",
              "  -r __ns:=/NAMESPACE  run in a namespace (its topics and services are "
              "relative names)",
              "  -r __node:=NAME      another node name; -r FROM:=TO remaps a topic",
              "  --log-level LEVEL    debug, info, warn, error, fatal",
              "", "use_sim_time:=true is refused: the nodes run on wall time; the sim time "
              "is in\nthe messages' stamps and on /clock.",
              "The launcher starts every node with its files: scripts/run_experiment.sh "
              "--help"]
    return "\n".join(lines)
