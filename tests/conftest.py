"""Shared fixtures: the plugin registry, the shared real data, small missions."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def registry():
    """The registry of every installed plugin (entry points included), built once."""
    from covplan.plugins import build_registry, get_plugin_manager

    return build_registry(get_plugin_manager())


def shared_path(*parts: str) -> Path:
    """A file under ../shared/data, or skip the test saying what is missing."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data not found: {p} (set COVPLAN_SHARED_DATA to its folder)")
    return p


@pytest.fixture(scope="session")
def shared_data():
    """:func:`shared_path` as a fixture (session-scoped, so module fixtures can use it too)."""
    return shared_path


@pytest.fixture
def repo_root() -> Path:
    return REPO
