"""The paper's claim on our Table I areas: modified TSP <= classic TSP; optimal <= both.

The paper (Table I) reports the modified TSP never longer than the classic one. Where that does
not hold for one of our areas, the case is listed in KNOWN_FAILURES with the measured reason and
marked xfail(strict=True): it stays visible in the test report and turns into an error the day
it starts holding.
"""

from __future__ import annotations

import pytest
import yaml

from covplan.mission import load_mission
from covplan.planner import plan_mission

AREAS = [f"area{i}" for i in range(1, 6)]
DECOMPOSITIONS = ["bcd", "msa_ear_clip"]
# (area, decomposition) -> why modified_tsp is longer than classic_tsp there (see benchmarks/table1.py)
KNOWN_FAILURES: dict[tuple[str, str], str] = {}
# (measured once: area3 x msa_ear_clip, 315.046 m modified vs 315.034 m classic, before the pattern
# ran its sweeps past shared cell edges; it holds on all ten combinations since)


def _plan(repo_root, registry, area: str, decomposition: str, stitching: str):
    path = repo_root / "missions" / "paper" / f"{area}.yaml"
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    d["decomposition"] = {"plugin": decomposition}
    d["stitching"] = {"plugin": stitching}
    return plan_mission(load_mission(d, registry), registry)


@pytest.mark.parametrize("decomposition", DECOMPOSITIONS)
@pytest.mark.parametrize("area", AREAS)
def test_modified_not_longer_than_classic(repo_root, registry, area, decomposition, request):
    if decomposition not in registry.names("decomposition"):
        pytest.skip(f"decomposition plugin '{decomposition}' is not installed")
    if (area, decomposition) in KNOWN_FAILURES:
        request.applymarker(pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[area, decomposition]))
    lengths = {
        st: _plan(repo_root, registry, area, decomposition, st).metrics["path_length_m"]
        for st in ("classic_tsp", "modified_tsp", "optimal")
    }
    assert lengths["optimal"] <= lengths["modified_tsp"] + 1e-9
    assert lengths["optimal"] <= lengths["classic_tsp"] + 1e-9
    assert lengths["modified_tsp"] <= lengths["classic_tsp"] + 1e-9, lengths


def test_paper_missions_are_the_table1_polygons(repo_root):
    """area1..5.yaml and the study's areas.geojson hold the same polygons and vertex counts."""
    from covplan.area import geojson_features

    feats = dict(geojson_features((repo_root / "missions/paper/areas.geojson").read_text(encoding="utf-8")))
    for area, nv in zip(AREAS, (4, 5, 7, 11, 25), strict=True):
        d = yaml.safe_load((repo_root / "missions" / "paper" / f"{area}.yaml").read_text(encoding="utf-8"))
        assert len(d["area"]["polygon"]) == nv
        assert len(feats[area].exterior.coords) - 1 == nv
        assert [list(map(float, p)) for p in d["area"]["polygon"]] == [list(p) for p in feats[area].exterior.coords[:-1]]


def test_table1_study_validates(repo_root, registry):
    ablate = pytest.importorskip("covplan.ablate")
    loaded = ablate.load_study(repo_root / "missions" / "paper" / "table1.yaml")
    points = ablate.expand_grid(loaded)
    assert len(points) == 5 * 2 * 3
    missing = {"bcd", "msa_ear_clip"} - set(registry.names("decomposition"))
    if missing:
        pytest.skip(f"decomposition plugins not installed: {sorted(missing)}")
    ablate.validate_grid(loaded, points, registry)
