"""Shared pytest configuration: paths to the repository and its parameter files."""

import os
from pathlib import Path

import pytest

from scara_control.processes import node_env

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
