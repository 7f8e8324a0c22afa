"""Properties of the default plan over generated families of areas (hypothesis): the route stays
inside the area given, the plan meets its coverage target or says why not, the cells partition
the simplified area, and planning finishes within a deadline (hypothesis' ``deadline``).

The families are in ``tests/decomposition/plan_families.py``; ``benchmarks/bench_floors.py``
runs many more of them and prints the failure rate per family.
"""

from __future__ import annotations

import sys
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import shapely

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from plan_families import FAMILIES  # noqa: E402

import covplan  # noqa: E402
from covplan.errors import PlanningError  # noqa: E402
from covplan.geometry import partition_mismatch  # noqa: E402

#: how far (metres, relative to the area's scale) the route may stray outside: rounding
OUTSIDE_TOL = 1e-6

EXAMPLES = {"star_holes": 4, "transformed": 4, "sliver": 40, "near_collinear": 40, "tiny": 100}


def mission_of(poly, width: float, radius: float, margin: float | None = None) -> dict:
    robot = {"coverage_width": width, "radius": radius, **({} if margin is None else {"margin": margin})}
    return {"name": "prop",
            "area": {"polygon": [list(map(float, p)) for p in poly.exterior.coords[:-1]],
                     "holes": [[list(map(float, p)) for p in r.coords[:-1]] for r in poly.interiors]},
            "robot": robot}


def check_plan(poly, width: float, radius: float, registry, pattern: dict | None = None) -> None:
    """The properties of one generated area's plan (with the ``pattern`` stage given, if any)."""
    mission = mission_of(poly, width, radius)
    if pattern is not None:
        mission["pattern"] = pattern
    try:
        plan = covplan.plan(mission, registry)
    except PlanningError as exc:
        # the one refusal allowed: a robot that fits nowhere in the area, said so
        assert "too small for the robot" in str(exc), str(exc)
        inscribed = shapely.ops.polylabel(poly, tolerance=1e-4).distance(poly.boundary)
        assert inscribed < radius + 0.1 + 1e-9  # the simplification may take up to its tolerance
        return
    scale = max(1.0, *map(abs, poly.bounds))
    route = plan.frame.to_output(plan.path)  # the plan is in its planning frame; the area given is not
    outside = float(shapely.distance(poly, shapely.points(route)).max())
    assert outside <= OUTSIDE_TOL * scale, f"route {outside:.3g} m outside the area given"
    m = plan.metrics
    assert 0.0 <= m["coverage_target"] <= 0.995
    if m["coverage_met"] < 1.0:
        assert any("short of the target" in n for n in plan.notes)
    else:
        assert m["coverage_ratio"] >= m["coverage_target"] - 1e-9
    cells = plan.decomposition
    if len(cells) > 1 or not cells[0].equals(plan.area):
        assert partition_mismatch(plan.area, cells) <= 1e-6 * plan.area.area + 1e-12


def _family_test(name: str):
    fam = FAMILIES[name]

    @settings(max_examples=EXAMPLES[name], deadline=timedelta(seconds=120), derandomize=True,
              suppress_health_check=[HealthCheck.too_slow], database=None)
    @given(seed=st.integers(0, 2**31 - 1))
    def test(registry, seed):
        poly, width, radius = fam(np.random.default_rng(seed))
        check_plan(poly, width, radius, registry)

    test.__name__ = f"test_{name}_plans_hold"
    return test


test_star_holes_plans_hold = _family_test("star_holes")
test_transformed_plans_hold = _family_test("transformed")
test_sliver_plans_hold = _family_test("sliver")
test_near_collinear_plans_hold = _family_test("near_collinear")
test_tiny_plans_hold = _family_test("tiny")


def test_an_area_smaller_than_the_swath_gets_one_pass(registry):
    s = 0.27
    plan = covplan.plan(mission_of(shapely.box(0, 0, s, s), 0.5, 0.05, margin=0.0), registry)
    assert any("one pass" in n for n in plan.notes)
    # flat-capped, the pass's swath leaves the strips at its ends: the plan says it falls short
    assert plan.metrics["coverage_ratio"] >= 0.85
    assert plan.metrics["coverage_met"] == 1.0 or any("short of the target" in n for n in plan.notes)


def test_a_robot_that_fits_nowhere_is_a_clear_error(registry):
    with pytest.raises(PlanningError, match="too small for the robot") as err:
        covplan.plan(mission_of(shapely.box(0, 0, 0.27, 0.27), 0.5, 0.17), registry)
    # it names the clearance that binds and the options that set it (a robot of radius 0 still
    # keeps robot.margin from the walls)
    assert "robot.radius + robot.margin" in str(err.value) and "0.22 m" in str(err.value)


def test_a_robot_wider_than_its_swath_keeps_its_radius_and_covers(registry):
    # a Create 2 (radius 0.17 m) with a 0.3 m swath in a 1.2 x 0.9 m box
    box = shapely.box(0, 0, 1.2, 0.9)
    m = mission_of(box, 0.3, 0.17, margin=0.0)
    m["start"] = [0.3, 0.3]
    plan = covplan.plan(m, registry)
    assert _least_clearance(plan, box) >= 0.17 - 1e-6
    # three lines where the lines half a swath in (inside the radius) used to leave one
    assert plan.metrics["coverage_ratio"] >= 0.88
    # the default margin: the route keeps it beyond the radius, and covers less of so small a box
    m["robot"].pop("margin")
    with_margin = covplan.plan(m, registry)
    assert _least_clearance(with_margin, box) >= 0.17 + 0.05 - 1e-6
    assert with_margin.metrics["coverage_ratio"] < plan.metrics["coverage_ratio"]


def _least_clearance(plan, region) -> float:
    """The least distance from ``region``'s walls of the route, sampled along every segment."""
    least = np.inf
    for seg in plan.segments:
        pts = np.asarray(seg.points)
        if len(pts) < 2:
            continue
        t = np.linspace(0, 1, 25)[:, None]
        q = np.vstack([a + (b - a) * t for a, b in zip(pts[:-1], pts[1:], strict=True)])
        least = min(least, float(shapely.distance(region.boundary, shapely.points(q)).min()))
    return least


def test_cells_geojson_lists_every_cell_with_swept_false_where_no_line(registry):
    from covplan.outputs import cells_feature_collection

    # a room with a sliver spike narrower than the robot: its cell gets no line of its own
    poly = shapely.Polygon([(0, 0), (6, 0), (6, 4), (3.1, 4), (3.1, 6), (3.0, 6), (3.0, 4), (0, 4)])
    plan = covplan.plan(mission_of(poly, 0.5, 0.17), registry)
    feats = cells_feature_collection(plan)["features"]
    assert len(feats) == len(plan.decomposition)  # the passes round the walls are no cells
    swept = [f for f in feats if f["properties"]["swept"]]
    assert len(swept) == len(plan.decomposition) - len(plan.unswept)
    assert sorted(f["properties"]["cell"] for f in swept) == list(range(len(swept)))  # the cells' visiting order
    if plan.unswept:
        assert all(f["properties"]["cell"] is None for f in feats if not f["properties"]["swept"])
    total = sum(f["properties"]["area_m2"] for f in feats)
    assert total == pytest.approx(plan.area.area, rel=1e-9)


def test_plan_short_of_its_target_exits_4(tmp_path):
    import yaml

    from covplan.cli import main

    mission = mission_of(shapely.box(0, 0, 0.27, 0.27), 0.5, 0.05, margin=0.0)
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(mission))
    with pytest.raises(SystemExit) as exc:
        main(["plan", str(path), "--out", str(tmp_path / "out"), "--no-figures", "--no-report"])
    assert exc.value.code == 4
    assert (tmp_path / "out" / "metrics.json").exists()
