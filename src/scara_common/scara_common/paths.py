"""Where the cell's installed data lives: the parameter files, found through the ament index.

`params_dir()` is `share/scara_common/params` of the installed workspace when the ament index
knows scara_common (a sourced `ros_ws/install/setup.bash`, or `ros2 run`); otherwise the
`params/` folder of the source checkout this module sits in (the unsourced `.venv` use of the
ROS-free cores). `SCARA_PARAMS_DIR` overrides both.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "scara_common"


class DataNotFoundError(FileNotFoundError):
    """Neither an installed nor a source-tree params folder was found."""


# the params files each node reads, in order (ROS 2 --params-file layering; the launcher
# then adds the run's overrides.yaml): scara_control.overrides, the nodes' --help
NODE_FILES: dict[str, tuple[str, ...]] = {
    "plant": ("robot", "plant", "scenario"),
    "trajectory": ("robot", "trajectory"),
    "controller": ("robot", "controller"),  # robot.*: the nominal model's base
    "coordinator": ("coordinator",),
    "viewer": ("robot", "viewer"),
}


def source_root() -> Path | None:
    """The source checkout holding this module (src/scara_common/scara_common/paths.py), if
    this module runs from one (symlink installs resolve to it too)."""
    here = Path(__file__).resolve()
    root = here.parents[3] if len(here.parents) > 3 else None
    if root is not None and (root / "src" / PACKAGE / "package.xml").is_file():
        return root
    return None


def installed_share() -> Path | None:
    """share/scara_common of the installed package, via ament_index_python."""
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
    except ImportError:  # ament_index_python is a dependency; stay usable without it
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return None


def params_dir() -> Path:
    """The folder of the default parameter files (robot.yaml, plant.yaml, ...)."""
    env = os.environ.get("SCARA_PARAMS_DIR")
    if env:
        return Path(env)
    share = installed_share()
    if share is not None and (share / "params" / "robot.yaml").is_file():
        return share / "params"
    root = source_root()
    if root is not None:
        return root / "params"
    raise DataNotFoundError("cannot find the cell's params folder: source ros_ws/install/"
                            "setup.bash, or set SCARA_PARAMS_DIR")


# The launcher's lifeline (scara_cell.processes.Launcher, scara_common.ros_io
# .watch_lifeline): SCARA_LIFELINE names the launcher's pid when a node's stdin is the read
# end of its lifeline pipe; SCARA_NODE_LOG the log the node's output goes to once the
# launcher, which copied it there, is gone.
LIFELINE_ENV, NODE_LOG_ENV = "SCARA_LIFELINE", "SCARA_NODE_LOG"
