"""Shared pytest configuration: paths to the repository and its parameter files."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def params_dir() -> Path:
    return REPO / "params"
