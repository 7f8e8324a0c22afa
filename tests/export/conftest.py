"""Run directories for the export tests (the helpers live with the report tests)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))

from rundirs import make_plan_run  # noqa: E402


@pytest.fixture(scope="session")
def plan_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("export_run")
    make_plan_run(d, figures=False)
    return d
