"""Shared pytest configuration: paths to the repository and its parameter files."""

import os
from pathlib import Path

import pytest

from scara_cell.processes import node_env

# the test process's own probe nodes use the cell's DDS profile, as the nodes do: with the
# default 3 s announcements a short-lived coordinator could exit before it ever saw a probe
# (seen once on a fresh clone: no /iteration_errors reached the probe)
os.environ.update(node_env(dict(os.environ)))

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def params_dir() -> Path:
    return REPO / "params"


@pytest.fixture(autouse=True)
def _free_test_domains():
    """Frees the ROS domains a test took with ros_helpers.new_domain once it ends (those
    of module fixtures, taken before it, stay held until their module's processes end)."""
    import sys

    helpers = sys.modules.get("ros_helpers")
    before = helpers.held_domains() if helpers else set()
    yield
    helpers = sys.modules.get("ros_helpers")
    if helpers is not None:
        helpers.release_domains(before)
