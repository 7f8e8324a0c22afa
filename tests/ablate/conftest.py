"""Fixtures of the ablation tests: tiny rectangle missions and study files in a temp folder."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent))

BASE = {
    "name": "tiny",
    "seed": 3,
    "area": {"polygon": [[0, 0], [4, 0], [4, 3], [0, 3]]},
    "robot": {"coverage_width": 1.0},
    "decomposition": "whole",
    "stitching": {"plugin": "in_order"},
    "transit": {"plugin": "straight"},
}


def rect(x0: float, y0: float, w: float, h: float) -> list[list[list[float]]]:
    return [[[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h], [x0, y0]]]


def feature_collection(*rects: tuple[str, list]) -> dict:
    return {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"id": fid}, "geometry": {"type": "Polygon", "coordinates": c}}
            for fid, c in rects
        ],
    }


@pytest.fixture
def study_dir(tmp_path: Path) -> Path:
    """A folder with missions/base.yaml and areas/{two,one}.geojson (3 small rectangles)."""
    (tmp_path / "missions").mkdir()
    (tmp_path / "missions" / "base.yaml").write_text(yaml.safe_dump(BASE, sort_keys=False))
    areas = tmp_path / "areas"
    areas.mkdir()
    (areas / "two.geojson").write_text(json.dumps(feature_collection(("r1", rect(0, 0, 4, 3)), ("r2", rect(0, 0, 5, 2)))))
    (areas / "one.geojson").write_text(json.dumps(feature_collection(("r3", rect(1, 1, 3, 3)))))
    return tmp_path


@pytest.fixture
def write_study(study_dir: Path):
    """Write a study file (a dict, or raw YAML text) into the study folder; returns its path."""

    def write(content: dict | str, name: str = "study.yaml") -> Path:
        path = study_dir / name
        path.write_text(content if isinstance(content, str) else yaml.safe_dump(content, sort_keys=False))
        return path

    return write


@pytest.fixture
def stub_factory():
    import ablate_stubs

    return ablate_stubs.make_registry
