"""The pass round the walls of a map follows the map's exact walls (its cells' edges), not the
simplified outline's chords: generated rooms with jagged walls, desks and specks (hypothesis)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from covplan.mission import load_mission
from covplan.planner import _pass_walls, given_free_space, plan_mission, prepare
from covplan.types import PassPattern

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
from plan_families import FLOOR_RESOLUTION, write_floor_map  # noqa: E402


def jagged_room(seed: int) -> np.ndarray:
    """A map_server grid (254 free, 0 occupied) of one room 3-6 x 2.5-4.5 m: walls jagged by a
    cell at 6 % of the wall cells, up to two desks and up to four specks (under min_hole_area)."""
    rng = np.random.default_rng(seed)
    c = FLOOR_RESOLUTION
    h, w = int(rng.uniform(2.5, 4.5) / c), int(rng.uniform(3.0, 6.0) / c)
    px = np.zeros((h + 4, w + 4), np.uint8)
    px[2:-2, 2:-2] = 254
    for _ in range(int(rng.integers(0, 3))):
        bh, bw = (int(rng.uniform(0.4, 1.0) / c) for _ in range(2))
        by, bx = int(rng.integers(14, h - bh - 10)), int(rng.integers(14, w - bw - 10))
        px[by:by + bh, bx:bx + bw] = 0
    for _ in range(int(rng.integers(0, 5))):
        by, bx = int(rng.integers(10, h - 8)), int(rng.integers(10, w - 8))
        px[by, bx] = 0
    free = px == 254
    edge = free & ~(np.roll(free, 1, 0) & np.roll(free, -1, 0) & np.roll(free, 1, 1) & np.roll(free, -1, 1))
    ys, xs = np.nonzero(edge)
    jag = rng.random(len(ys)) < 0.06
    px[ys[jag], xs[jag]] = 0
    return px


def _plan(tmp: Path, seed: int):
    path = write_floor_map(tmp, jagged_room(seed))
    mission = load_mission({"name": "jagged", "seed": 0, "area": {"file": str(path)},
                            "robot": {"plugin": "simulated", "coverage_width": 0.5}})
    return mission, plan_mission(mission)


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000))
def test_passes_keep_the_clearance_from_the_exact_walls_and_the_plan_meets_its_target(tmp_path_factory, seed):
    tmp = tmp_path_factory.mktemp("jagged")
    mission, plan = _plan(tmp, seed)
    walls = given_free_space(prepare(mission), avoid_specks=False)
    keep = mission.robot.radius + mission.robot.margin
    passes = [p for p in plan.patterns if isinstance(p, PassPattern)]
    assert passes, "the default pattern passes round the walls"
    pts = shapely.points(np.vstack([p.path for p in passes]))
    # on the exact walls: nothing of a pass is nearer them than the robot's clearance (the
    # footprint fit has nothing of it to cut), and none lies beyond them
    assert bool(shapely.covers(walls, pts).all())
    assert float(shapely.distance(walls.boundary, pts).min()) >= keep - 1e-3
    # the band along the walls the pass is for is swept: what is left of the area as given is
    # within the plan's own target
    assert plan.metrics["coverage_met"] == 1.0, plan.notes[-1]


def test_pass_walls_are_the_exact_walls_within_the_simplified_ones():
    exact = Polygon([(0, 0), (4, 0), (4, 3), (2.05, 3), (2.05, 2.9), (1.95, 2.9), (1.95, 3), (0, 3)])  # a dent
    simplified = box(0.0, 0.0, 4.0, 2.98)  # a chord below the wall, and the wall itself elsewhere
    both = _pass_walls(simplified, exact, 0.22, 0.22)
    assert both.equals(exact.intersection(simplified))
    assert _pass_walls(simplified, None, 0.22, 0.22) is simplified
    # a larger clearance (a simplification deeper than the robot's margin) keeps the pass that much
    # further inside the simplified walls, so that it lies in the transit space
    deeper = _pass_walls(simplified, exact, 0.30, 0.22)
    assert deeper.buffer(-0.22).within(simplified.buffer(-0.30 + 1e-6))


def test_a_cut_pass_ends_inside_the_transit_space():
    """A pass cut where the robot's space in the exact walls ends (``piece``) gets ends on that
    piece's edge; the transit space, shrunk from other walls, may lie a millimetre inside it
    there. The cut pieces are kept within both, so every end is where a transit can start."""
    from covplan.planner import clip_passes

    ring = np.array([[0.25, 0.25], [5.75, 0.25], [5.75, 3.75], [0.25, 3.75], [0.25, 0.25]])
    cell = box(0, 0, 6, 4)
    pas = PassPattern.along(0, cell.difference(box(0.5, 0.5, 5.5, 3.5)), ring)
    piece = box(0.0, 0.0, 3.0, 4.0)  # the robot's piece: the pass crosses out of it at x = 3
    free = box(0.1, 0.1, 2.999, 3.9)  # the transit space ends a millimetre short of it
    out = clip_passes([pas], piece, 0.5, free)
    assert out
    ends = np.array([e for p in out for k in range(4) for e in p.endpoints(k)])
    assert bool(shapely.covers(free, shapely.points(ends)).all())
    without = clip_passes([pas], piece, 0.5)
    ends = np.array([e for p in without for k in range(4) for e in p.endpoints(k)])
    assert not bool(shapely.covers(free, shapely.points(ends)).all())  # what the transits refused
