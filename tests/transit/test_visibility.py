"""Visibility transit: optimal (vs an independent brute force), inside the area, consistent."""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from covplan.area import geojson_features
from covplan.errors import PlanningError
from covplan_plugins.transit.visibility import Visibility, reflex_vertices


def _rooms() -> Polygon:
    """An L-shaped room with a U-shaped hole and a triangle: reflex vertices of both kinds."""
    outer = [(0, 0), (20, 0), (20, 8), (12, 8), (12, 16), (0, 16)]
    u = [(3, 2), (4, 2), (4, 9), (8, 9), (8, 2), (9, 2), (9, 10), (3, 10)]
    tri = [(14, 2), (17, 3), (15, 5)]
    return orient(Polygon(outer, [u, tri]), 1.0)


def _random_free_points(area: Polygon, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = area.bounds
    p = rng.uniform((x0, y0), (x1, y1), (n * 4, 2))
    return p[shapely.contains_xy(area, p[:, 0], p[:, 1])][:n]


def _brute_shortest(area: Polygon, a: np.ndarray, b: np.ndarray) -> float:
    """Dijkstra over the complete visibility graph of ALL polygon vertices (no reflex filter,
    no tangent pruning, a plain per-segment shapely test): an independent reference."""
    free = area.buffer(1e-9)
    verts = [np.asarray(r.coords)[:-1] for r in [area.exterior, *area.interiors]]
    nodes = [a, b, *np.vstack(verts)]
    n = len(nodes)
    adj = [[] for _ in range(n)]
    for i, j in itertools.combinations(range(n), 2):
        if free.covers(LineString([nodes[i], nodes[j]])):
            d = float(np.linalg.norm(nodes[i] - nodes[j]))
            adj[i].append((j, d))
            adj[j].append((i, d))
    dist = [np.inf] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, w in adj[u]:
            if d + w < dist[v]:
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return dist[1]


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_reflex_vertices_of_both_kinds():
    v, _, _ = reflex_vertices(_rooms())
    got = {tuple(map(float, p)) for p in v}
    assert (12.0, 8.0) in got  # the L's inner corner
    assert {(3.0, 2.0), (9.0, 2.0), (3.0, 10.0), (9.0, 10.0)} <= got  # U: convex from outside
    assert {(14.0, 2.0), (17.0, 3.0), (15.0, 5.0)} <= got
    assert (4.0, 9.0) not in got and (0.0, 0.0) not in got  # U's inner corners, outer corners


def test_visibility_is_optimal_against_brute_force():
    area = _rooms()
    t = Visibility()
    t.prepare(area, 0)
    pts = _random_free_points(area, 14, seed=1)
    for a, b in itertools.combinations(pts, 2):
        assert t.cost(a, b) == pytest.approx(_brute_shortest(area, a, b), rel=1e-9, abs=1e-9)


def test_links_inside_consistent_with_costs():
    area = _rooms()
    t = Visibility()
    t.prepare(area, 0)
    free = area.buffer(1e-7)
    pts = _random_free_points(area, 25, seed=2)
    c = t.cost_matrix(pts, pts)
    assert np.allclose(np.diag(c), 0.0)
    assert np.allclose(c, c.T, rtol=1e-12, atol=1e-9)
    for i, j in itertools.combinations(range(len(pts)), 2):
        p = t.link(pts[i], pts[j])
        assert np.array_equal(p[0], pts[i]) and np.array_equal(p[-1], pts[j])
        assert free.covers(LineString(p))
        assert _length(p) == pytest.approx(c[i, j], rel=1e-12)
    # inside the U's pocket to the other side of its wall: a real detour
    a, b = np.array([6.0, 5.0]), np.array([6.0, 11.0])
    assert t.cost(a, b) > 6.0 + 4.0


def test_points_on_boundary_and_vertices():
    area = _rooms()
    t = Visibility()
    t.prepare(area, 0)
    corner, inner_corner = np.array([0.0, 0.0]), np.array([12.0, 8.0])
    p = t.link(corner, np.array([19.0, 7.0]))
    assert area.buffer(1e-7).covers(LineString(p))
    assert t.cost(inner_corner, inner_corner) == 0.0
    assert t.cost(np.array([14.0, 2.0]), np.array([15.0, 5.0])) > 0


def test_outside_point_is_a_planning_error():
    t = Visibility()
    t.prepare(_rooms(), 0)
    with pytest.raises(PlanningError, match="outside the area"):
        t.link(np.array([1.0, 1.0]), np.array([15.5, 3.2]))  # inside the triangle hole


@pytest.mark.parametrize("name", ["ethz_polygon_coverage.geojson", "fields2cover_fields.geojson"])
def test_real_areas_links_inside(shared_data, name):
    feats = geojson_features(shared_data("areas", name).read_text(encoding="utf-8"))
    for fid, poly in feats:
        poly = orient(poly, 1.0)
        t = Visibility()
        t.prepare(poly, 0)
        pts = _random_free_points(poly, 12, seed=3)
        if len(pts) < 2:
            continue
        free = poly.buffer(1e-7 * max(1.0, max(abs(c) for c in poly.bounds)))
        c = t.cost_matrix(pts, pts)
        for i in range(len(pts) - 1):
            p = t.link(pts[i], pts[i + 1])
            assert free.covers(LineString(p)), fid
            assert _length(p) == pytest.approx(c[i, i + 1], rel=1e-9), fid
            assert c[i, i + 1] >= np.linalg.norm(pts[i] - pts[i + 1]) - 1e-9


def test_pair_costs_are_the_cost_matrix_entries():
    """Elementwise queries (free segments by length, blocked ones by one multi-source Dijkstra)
    equal the matrix; a second call, from the per-point caches, too; free segments are exactly
    those shapely finds inside the area."""
    area = _rooms()
    t = Visibility()
    t.prepare(area, 0)
    pts = _random_free_points(area, 30, seed=4)
    c = t.cost_matrix(pts, pts)
    i, j = np.meshgrid(np.arange(len(pts)), np.arange(len(pts)), indexing="ij")
    i, j = i.ravel(), j.ravel()
    got = t.pair_costs(pts[i], pts[j])
    assert np.allclose(got, c[i, j], rtol=1e-12, atol=1e-12)
    sel = np.random.default_rng(0).permutation(len(i))[:100]
    assert np.allclose(t.pair_costs(pts[i[sel]], pts[j[sel]]), c[i[sel], j[sel]], rtol=1e-12, atol=1e-12)
    free = t.segments_free(pts[i], pts[j])
    ref = shapely.covers(area.buffer(1e-6), shapely.linestrings(np.stack([pts[i], pts[j]], axis=1)))
    assert np.array_equal(free | (i == j), ref | (i == j))
    assert (~free).any() and np.all(got[~free] > np.linalg.norm(pts[i] - pts[j], axis=1)[~free] + 1e-9)
    with pytest.raises(PlanningError, match="outside the area"):
        t.pair_costs(np.array([[1.0, 1.0]]), np.array([[15.5, 3.2]]))


def _plain_tangent(v, prv, nxt, a, b) -> np.ndarray:
    """Does the line v[a] -> v[b] keep both ring neighbours of v[a] on one side?"""
    d = v[b] - v[a]
    s1 = d[:, 0] * (prv[a] - v[a])[:, 1] - d[:, 1] * (prv[a] - v[a])[:, 0]
    s2 = d[:, 0] * (nxt[a] - v[a])[:, 1] - d[:, 1] * (nxt[a] - v[a])[:, 0]
    return ~(((s1 > 1e-9) & (s2 < -1e-9)) | ((s1 < -1e-9) & (s2 > 1e-9)))


def test_graph_matches_the_all_pairs_tangent_filter():
    """The blocked upper-triangle tangent filter keeps exactly the edges of a plain all-pairs
    test (both ends tangent, segment inside), on an area with holes and on a jagged ring."""
    rng = np.random.default_rng(9)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 300))
    r = 20 * (1 + 0.05 * np.cos(3 * ang)) + rng.normal(0, 0.2, 300)
    jagged = orient(Polygon(np.column_stack((r * np.cos(ang), r * np.sin(ang)))), 1.0)
    for area in (_rooms(), jagged):
        t = Visibility()
        t.prepare(area, 0)
        v, prv, nxt = reflex_vertices(area)
        m = len(v)
        i, j = np.triu_indices(m, 1)

        ok = _plain_tangent(v, prv, nxt, i, j) & _plain_tangent(v, prv, nxt, j, i)
        i, j = i[ok], j[ok]
        inside = shapely.covers(t.reflex.free, shapely.linestrings(np.stack([v[i], v[j]], axis=1)))
        want = {(int(a), int(b)) for a, b in zip(i[inside], j[inside], strict=True)}
        rows, cols, _ = t.reflex.graph
        got = {(int(a), int(b)) for a, b in zip(rows, cols, strict=True) if a < b}
        assert got == want


def test_bounded_pair_costs_exact_below_the_bound():
    """With a bound, a blocked pair costs exactly its transit below it and 'at least the bound'
    (inf) otherwise; free pairs always cost their length."""
    area = _rooms()
    t = Visibility()
    t.prepare(area, 0)
    pts = _random_free_points(area, 24, seed=5)
    i, j = np.meshgrid(np.arange(len(pts)), np.arange(len(pts)), indexing="ij")
    i, j = i.ravel(), j.ravel()
    exact = t.pair_costs(pts[i], pts[j])
    fresh = Visibility()
    fresh.prepare(area, 0)  # nothing cached: the ellipse-restricted tests run
    for bound in (5.0, 12.0, 30.0):
        got = fresh.pair_costs(pts[i], pts[j], bound=bound)
        below = exact < bound
        assert np.allclose(got[below], exact[below], rtol=1e-12, atol=1e-12)
        assert np.all(np.isinf(got[~below]) | (got[~below] >= bound))
    assert np.isinf(fresh.pair_costs(pts[i], pts[j], bound=exact.max() / 4)).any()
