"""Run directories shared by the report tests (planned once per session)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rundirs import add_fake_online, make_plan_run  # noqa: E402


@pytest.fixture(scope="session")
def plan_run(tmp_path_factory) -> Path:
    """A planned (offline) run directory with figures."""
    d = tmp_path_factory.mktemp("plan_run")
    make_plan_run(d)
    return d


@pytest.fixture(scope="session")
def online_run(tmp_path_factory) -> Path:
    """A run directory with the online loop's files (trajectory, coverage, re-plans, map)."""
    d = tmp_path_factory.mktemp("online_run")
    plan = make_plan_run(d)
    add_fake_online(d, plan)
    return d


@pytest.fixture(scope="session")
def estimated_run(tmp_path_factory) -> Path:
    """A run directory of a real robot: estimated poses only (no ground truth)."""
    d = tmp_path_factory.mktemp("estimated_run")
    plan = make_plan_run(d, figures=False)
    add_fake_online(d, plan, truth=False)
    return d
