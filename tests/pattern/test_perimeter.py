"""``walls: perimeter``: the pass round every wall and obstacle (its paths, its variants) and the
plans it makes against those of ``walls: spurs``, over generated areas (hypothesis)."""

from __future__ import annotations

import sys
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

import covplan
from covplan.types import PassPattern
from covplan_plugins.pattern.perimeter import pass_band, perimeter_paths

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "framework"))
from plan_families import FAMILIES  # noqa: E402
from test_plan_properties import check_plan, mission_of  # noqa: E402

ROOM = Polygon(box(0, 0, 8, 5).exterior, [box(3, 2, 4, 3).exterior.coords])


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_the_paths_run_the_inset_from_every_wall_and_round_every_hole():
    inset = 0.25
    inner = ROOM.buffer(-inset, quad_segs=4)
    paths = perimeter_paths(inner, ROOM.buffer(-0.99 * inset, quad_segs=4), None, 0.005, 0.5)
    assert len(paths) == 2  # the room's walls and the obstacle's
    for p in paths:
        assert np.allclose(p[0], p[-1])  # closed
        d = shapely.distance(ROOM.boundary, shapely.points(p))
        assert d.min() >= 0.99 * inset - 1e-9 and d.min() <= inset + 1e-6
    assert sorted(round(_length(p), 1) for p in paths) == sorted(
        round(r.length, 1) for r in (inner.exterior, inner.interiors[0]))


def test_within_a_region_only_the_pieces_inside_it_are_kept():
    inner = ROOM.buffer(-0.25, quad_segs=4)
    region = box(0, 0, 2.5, 5)  # the room's left end, away from the obstacle
    paths = perimeter_paths(inner, ROOM.buffer(-0.2475, quad_segs=4), region, 0.0, 0.5)
    assert len(paths) == 1
    p = paths[0]
    assert not np.allclose(p[0], p[-1])  # open: the ring's piece along three walls
    assert region.buffer(1e-9).covers(shapely.linestrings(p))
    assert _length(p) == pytest.approx(2 * 2.25 + 4.5, abs=1e-6)


@pytest.mark.parametrize("closed", [True, False])
def test_a_pass_starts_at_its_quarter_points_or_either_end(closed):
    path = np.array([[0, 0], [4, 0], [4, 2], [0, 2], [0, 0]], dtype=float)
    if not closed:
        path = path[:-1]
    pat = PassPattern.along(3, pass_band(path, 0.5, box(-1, -1, 5, 3)), path)
    starts = []
    for k in range(4):
        v = pat.variant(k)
        a, b = pat.endpoints(k)
        assert np.allclose(v[0], a) and np.allclose(v[-1], b)
        assert _length(v) == pytest.approx(_length(path))
        assert [kind for kind, _ in pat.variant_segments(k)] == ["sweep"]
        starts.append(tuple(np.round(a, 9)))
        if closed:
            assert np.allclose(a, b)
    assert pat.turnarounds == 0 and pat.sweep_length == pytest.approx(_length(path))
    if closed:  # quarter points of a 12 m ring from (0, 0): 0, 6, 3 and 9 m along it
        assert starts == [(0, 0), (4, 2), (3, 0), (1, 2)]
    else:
        assert starts == [(0, 0), (0, 2), (0, 0), (0, 2)]


#: a room whose top wall is a sawtooth (0.3 m teeth every 0.8 m), with a pillar
JAGGED = Polygon([(0, 0), (8, 0), *[(8 - 0.4 * i, 5.0 + (0.3 if i % 2 else 0.0)) for i in range(21)]],
                 [box(3, 2, 4, 3).exterior.coords])


def _plan(poly: Polygon, walls: str, registry, decomposition: str = "auto", width: float = 0.5,
          radius: float = 0.17):
    m = mission_of(poly, width, radius)
    m["pattern"] = {"plugin": "boustrophedon", "walls": walls}
    m["decomposition"] = decomposition
    m["start"] = [0.5, 0.5]
    return covplan.plan(m, registry)


@pytest.mark.parametrize("decomposition", ["msa_ear_clip", "bcd", "rooms"])
def test_a_jagged_room_swept_with_a_perimeter_pass_turns_less(registry, decomposition):
    """Spurs run into every tooth of the wall; the pass runs along the teeth once."""
    spurs, ring = (_plan(JAGGED, w, registry, decomposition) for w in ("spurs", "perimeter"))
    assert ring.metrics["coverage_met"] == 1.0 and spurs.metrics["coverage_met"] == 1.0
    assert sum(isinstance(p, PassPattern) for p in ring.patterns) >= 2  # the walls' and the pillar's
    assert ring.metrics["turning_rev"] < 0.9 * spurs.metrics["turning_rev"]
    assert ring.metrics["sharp_turns"] <= spurs.metrics["sharp_turns"]
    assert ring.metrics["path_length_m"] <= 1.02 * spurs.metrics["path_length_m"]
    # the passes are not cells: the decomposition still partitions the area
    assert ring.metrics["n_cells"] == len(ring.decomposition) - len(ring.unswept)
    assert shapely.union_all(ring.decomposition).symmetric_difference(ring.area).area < 1e-6


def test_auto_plans_both_and_keeps_the_better(registry):
    """In a plain room the spurs are few and the pass's own length can cost more: the default
    (auto) plans both and keeps the plan of the least length plus turning."""
    from covplan.planner import drive_cost

    plan = _plan(ROOM, "perimeter", registry)
    labels = plan.notes[0].split("candidates: ")[1]
    assert "msa_ear_clip+spurs" in labels and "rooms:" in labels
    for walls in ("spurs", "perimeter"):
        for dec in ("msa_ear_clip", "rooms"):
            assert drive_cost(plan, 1.0) <= drive_cost(_plan(ROOM, walls, registry, dec), 1.0) + 1e-6


@settings(max_examples=6, deadline=timedelta(seconds=120), derandomize=True,
          suppress_health_check=[HealthCheck.too_slow], database=None)
@given(family=st.sampled_from(["star_holes", "transformed", "sliver", "near_collinear"]),
       seed=st.integers(0, 2**31 - 1))
def test_perimeter_plans_hold_over_generated_areas(registry, family, seed):
    poly, width, radius = FAMILIES[family](np.random.default_rng(seed))
    check_plan(poly, width, radius, registry, pattern={"plugin": "boustrophedon", "walls": "perimeter"})


def test_a_replan_sweeps_what_is_left_with_spurs_and_keeps_the_rules():
    from covplan_plugins.pattern.boustrophedon import Boustrophedon

    pattern = Boustrophedon.tuned(corner_run_on=2.0, line_grid="shared")
    again = pattern.replanning()
    assert pattern.params.walls == "perimeter" and again.params.walls == "spurs"
    assert again.params.line_grid == "shared" and again.corner_run_on == 2.0
    assert again.wall_passes(ROOM, 0.5, 0.17) == [] and pattern.wall_passes(ROOM, 0.5, 0.17)
    assert again.replanning() is again
