"""The pattern's stage functions on their own: the area's derived regions, clipping and run-ons,
the shared grid's direction and side kinds, a cell's own lines (hypothesis over convex cells),
and chains joined in order."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from covplan.geometry import rotate_points
from covplan_plugins.pattern.clip import clip_to, run_on_past_edges
from covplan_plugins.pattern.grid import grid_angle, side_kinds
from covplan_plugins.pattern.lines import cell_lines, sweep_angle
from covplan_plugins.pattern.pieces import joined_chains, ordered_chains
from covplan_plugins.pattern.regions import AreaCache, AreaGeometry

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def test_the_area_cache_serves_one_geometry_per_area_object():
    cache = AreaCache()
    a, b = box(0, 0, 4, 3), box(0, 0, 4, 3)
    geo = cache(a)
    assert cache(a) is geo and cache(b) is not geo  # equal areas, different objects
    assert geo.inner(0.5) is geo.inner(0.5)
    assert geo.inner(0.5).area == pytest.approx(3.0 * 2.0, rel=1e-6)
    assert geo.inner(0.5, rounded=True) is not geo.inner(0.5)


def test_the_shrunk_area_is_mitred_or_rounded_round_a_hole():
    """Mitred, the path keeps a square off a hole's corner; rounded, exactly the inset."""
    geo = AreaGeometry(Polygon(box(0, 0, 10, 10).exterior, [box(4, 4, 6, 6).exterior.coords]))
    near_corner = shapely.points(3.55, 3.55)  # 0.64 from the hole's corner, 0.45 from its sides' lines
    assert geo.inner(0.5, rounded=True).covers(near_corner)
    assert not geo.inner(0.5).covers(near_corner)


def test_a_line_across_an_obstacle_keeps_its_longest_piece_or_every_long_one():
    region = Polygon(box(0, 0, 10, 2).exterior, [box(3, 0.5, 4, 1.5).exterior.coords])
    line = np.array([[[0.0, 1.0], [10.0, 1.0]]])
    longest = clip_to(line, region)
    assert longest.shape == (1, 2, 2) and np.allclose(longest[0], [[4, 1], [10, 1]])
    both, idx = clip_to(line, region, return_index=True, pieces=2.0)
    assert np.allclose(both, [[[0, 1], [3, 1]], [[4, 1], [10, 1]]]) and idx.tolist() == [0, 0]
    whole = clip_to(line, region, bridge=box(-1, -1, 11, 3))
    assert np.allclose(whole, line)
    assert clip_to(np.array([[[0.0, 5.0], [10.0, 5.0]]]), region).shape == (0, 2, 2)


def test_lines_run_on_past_shared_edges_up_to_the_reach():
    cell = box(0, 0, 4, 2)
    raw = np.array([[[0.5, 1.0], [3.5, 1.0]], [[0.5, 1.5], [3.5, 1.5]]])
    out, ids = run_on_past_edges(raw, np.array([3, 7]), cell, 1.0, 0.25)
    assert ids.tolist() == [3, 7]
    assert np.allclose(out[:, 0, 0], -0.25) and np.allclose(out[:, 1, 0], 4.25)  # clipped at the reach
    out, _ = run_on_past_edges(raw, np.arange(2), cell, 0.2, 1.0)
    assert np.allclose(out[:, 0, 0], 0.3) and np.allclose(out[:, 1, 0], 3.7)  # extended by 0.2


def test_the_grid_direction_is_that_of_the_longest_shared_edge():
    area = box(0, 0, 10, 6)
    walls = area.boundary
    assert grid_angle(area, walls, None, 1e-9) is None  # walls only: no neighbour to share lines with
    cell = box(0, 0, 10, 3)  # its top edge (y = 3) is shared with the cell above
    assert grid_angle(cell, walls, None, 1e-9) == 0.0
    assert grid_angle(box(0, 0, 4, 6), walls, None, 1e-9) == pytest.approx(math.pi / 2)
    assert grid_angle(cell, walls, 30.0, 1e-9) == pytest.approx(math.radians(30.0))


def test_side_kinds_tell_shared_mixed_and_wall_sides():
    tol = 1e-7
    ring = np.array([(0, 0), (10, 0), (10, 3), (0, 3)], dtype=float)  # CCW: bottom, right, top, left
    shared = np.array([False, False, True, False])  # the top edge is a slice
    assert side_kinds(ring, shared, 0.0, 3.0, tol, 1.0, False) == ["wall", "shared"]
    ring = np.array([(0, 0), (10, 0), (10, 3), (4, 3), (0, 3)], dtype=float)
    shared = np.array([False, False, True, False, False])  # the top: a slice continued by a wall
    assert side_kinds(ring, shared, 0.0, 3.0, tol, 1.0, False) == ["wall", "mixed"]


def test_a_fixed_angle_is_the_sweep_angle():
    assert sweep_angle(box(0, 0, 10, 1), 30.0, 0.0) == pytest.approx(math.radians(30.0))
    assert abs(math.sin(sweep_angle(box(0, 0, 10, 1), None, 0.0))) < 1e-9  # MSA: along the long side


@st.composite
def convex_cells(draw) -> Polygon:
    n = draw(st.integers(5, 12))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 1, (n, 2)) * [draw(st.floats(2.0, 12.0)), draw(st.floats(2.0, 12.0))]
    hull = shapely.MultiPoint(pts).convex_hull
    return hull if isinstance(hull, Polygon) and hull.area > 1.0 else box(0, 0, 3, 2)


@settings(max_examples=40, deadline=None)
@given(convex_cells(), st.floats(0.0, math.pi), st.sampled_from([0.3, 0.5, 1.0]))
def test_a_cells_own_lines_are_parallel_spaced_and_inside(cell, angle, width):
    """Without side following: every line along ``angle``, neighbours at most a spacing apart, the
    outermost at most half a swath from the cell's extremes across them, the inner ones inside
    the cell."""
    lines, dropped = cell_lines(cell, width, width, angle, 0.0)
    assert dropped == 0.0 and len(lines)
    local = rotate_points(lines.reshape(-1, 2), -angle).reshape(-1, 2, 2)
    assert np.allclose(local[:, 0, 1], local[:, 1, 1], atol=1e-9)  # parallel to the sweeps
    ys = np.sort(local[:, 0, 1])
    assert (np.diff(ys) <= width + 1e-9).all()
    ring = rotate_points(np.asarray(cell.exterior.coords), -angle)
    assert ys[0] - ring[:, 1].min() <= width / 2.0 + 1e-9
    assert ring[:, 1].max() - ys[-1] <= width / 2.0 + 1e-9
    grown = cell.buffer(1e-7 * max(1.0, max(abs(c) for c in cell.bounds)))
    assert shapely.covers(grown, shapely.linestrings(lines[1:-1])).all()
    # the outermost lines may run on over a tip thinner than their swath, never further out
    assert shapely.covers(cell.buffer(width / 2.0 + 1e-9), shapely.linestrings(lines)).all()


def test_chains_are_joined_in_order_without_cuts_at_their_joins():
    a = np.array([[[0.0, 0.0], [2.0, 0.0]], [[0.0, 1.0], [2.0, 1.0]]])
    b = np.array([[[5.0, 0.0], [7.0, 0.0]], [[5.0, 1.0], [7.0, 1.0]]])
    cuts = np.full((2, 2, 2), 0.1)
    parts = ordered_chains([(a, None, cuts), (np.zeros((0, 2, 2)), None, None), (b, None, None)])
    assert len(parts) == 2  # the empty chain is left out
    assert all(p[1].shape == (2, 2, 2, 2) and np.isnan(p[1]).all() for p in parts)
    first = next(p for p in parts if np.allclose(p[0][:, :, 0].min(), 0.0))
    assert (first[2][0, :, 0] == 0).all() and (first[2][-1, :, 1] == 0).all()
    lines, spurs, joined_cuts = joined_chains(parts)
    assert len(lines) == 4 and spurs is None
    assert joined_cuts is not None and (joined_cuts > 0).sum() == 4  # the inner ends keep their cuts
