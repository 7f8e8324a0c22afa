"""The run-output contract: files, their schemas, atomic writes."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from covplan.mission import load_mission

REPO = Path(__file__).resolve().parents[2]

MISSION = {
    "name": "contract",
    "seed": 3,
    "area": {"polygon": [[0, 0], [8, 0], [8, 5], [0, 5]], "holes": [[[3, 2], [4, 2], [4, 3], [3, 3]]]},
    "start": [0.0, 0.0],
    "robot": {"coverage_width": 0.5},
}

REQUIRED_METRICS = {
    "path_length_m", "sweep_length_m", "transit_length_m", "turns", "n_cells", "coverage_ratio",
    "overlap_ratio", "planning_time_s", "n_vertices", "lower_bound_length_m", "length_ratio", "outside_ratio",
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, registry) -> Path:
    from covplan import __version__
    from covplan.figures import write_plan_figures
    from covplan.outputs import write_plan_outputs
    from covplan.planner import plan_mission

    out = tmp_path_factory.mktemp("run")
    mission = load_mission(MISSION, registry)
    plan = plan_mission(mission, registry)
    write_plan_outputs(out, plan, mission.resolved(__version__))
    write_plan_figures(out, plan, mission.name)
    return out


def test_resolved_mission_has_defaults_and_version_and_reloads(run_dir, registry):
    data = yaml.safe_load((run_dir / "mission.resolved.yaml").read_text())
    assert data["covplan_version"]
    assert data["area"]["simplify_tolerance"] == 0.1
    assert data["robot"]["coverage_width"] == 0.5 and data["robot"]["radius"] == 0.17
    for stage in ("decomposition", "pattern", "stitching", "transit", "slam", "controller"):
        assert "plugin" in data[stage]
    data.pop("covplan_version")
    again = load_mission(data, registry)
    assert again.resolved("x") == load_mission(MISSION, registry).resolved("x")


def test_path_geojson(run_dir):
    fc = json.loads((run_dir / "path.geojson").read_text())
    assert fc["type"] == "FeatureCollection"
    paths = [f for f in fc["features"] if f["properties"].get("role") == "path"]
    assert len(paths) == 1 and paths[0]["geometry"]["type"] == "LineString"
    coords = np.array(paths[0]["geometry"]["coordinates"])
    assert np.allclose(coords[0], MISSION["start"])
    kinds = {f["properties"]["kind"] for f in fc["features"] if f["properties"].get("role") == "segment"}
    assert "sweep" in kinds


def test_cells_geojson(run_dir):
    fc = json.loads((run_dir / "cells.geojson").read_text())
    cells = [f["properties"]["cell"] for f in fc["features"]]
    assert sorted(cells) == list(range(len(cells)))
    assert all(f["geometry"]["type"] == "Polygon" for f in fc["features"])
    total = sum(f["properties"]["area_m2"] for f in fc["features"])
    assert total == pytest.approx(40 - 1, rel=1e-9)


def test_metrics_json(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert set(m) >= REQUIRED_METRICS
    assert all(isinstance(v, int | float) for k, v in m.items() if k in REQUIRED_METRICS)
    assert 0.9 < m["coverage_ratio"] <= 1.0
    assert m["length_ratio"] == pytest.approx(m["path_length_m"] / m["lower_bound_length_m"])


def test_figures(run_dir):
    for name in ("area.png", "decomposition.png", "path.png"):
        data = (run_dir / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_atomic_write_keeps_the_old_file_on_crash(tmp_path, monkeypatch):
    from covplan.outputs import atomic_write_json

    target = tmp_path / "metrics.json"
    atomic_write_json(target, {"a": 1})

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"], "a temp file was left behind"


def test_cli_plan_writes_the_contract(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "covplan.cli", "plan", str(REPO / "missions" / "demo.yaml"),
                           "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for name in ("mission.resolved.yaml", "path.geojson", "cells.geojson", "metrics.json", "figures/path.png"):
        assert (out / name).exists(), name


def test_cli_help_and_version():
    from click.testing import CliRunner

    from covplan.cli import cli

    runner = CliRunner()
    result = runner.invoke(cli, ["--version"])
    assert result.exit_code == 0 and "covplan" in result.output
    for cmd in ("run", "plan", "validate", "plugins", "schema"):
        result = runner.invoke(cli, [cmd, "--help"])
        assert result.exit_code == 0 and "Usage" in result.output, cmd
