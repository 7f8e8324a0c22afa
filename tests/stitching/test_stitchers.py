"""Stitchers: optimal is the exact optimum, never worse than the paper's method; TSP parts exact."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Polygon, box

from covplan.interfaces import Decomposer
from covplan.planner import plan_area
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams
from covplan_plugins.stitching._tsp import (
    endpoint_table,
    gtsp_tables,
    held_karp,
    local_search,
    nearest_neighbour,
    route_cost,
    transit_blocks,
    viterbi,
)
from covplan_plugins.stitching.classic_tsp import ClassicTsp, ClassicTspParams
from covplan_plugins.stitching.modified_tsp import ModifiedTsp
from covplan_plugins.stitching.optimal import Optimal, OptimalParams
from covplan_plugins.transit.visibility import Visibility


def _prepared(area: Polygon) -> Visibility:
    t = Visibility()
    t.prepare(area, 0)
    return t


def _visits_ok(visits, n: int) -> None:
    assert sorted(v.cell for v in visits) == list(range(n))
    assert all(v.variant in (0, 1, 2, 3) for v in visits)


@pytest.mark.parametrize("n", range(1, 9))
@pytest.mark.parametrize("seed", [0, 1])
def test_optimal_equals_brute_force(n, seed, synth):
    pats, start, area = synth.random_instance(n, 100 * seed + n)
    tr = _prepared(area)
    v0, e = gtsp_tables(pats, start, tr)
    visits = Optimal().stitch(pats, start, tr)
    _visits_ok(visits, n)
    best = synth.brute_force(v0, e)
    assert route_cost(visits, v0, e) == pytest.approx(best, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_brute_force_dp_matches_full_enumeration(n, synth):
    """The brute force over orders x variants (variants by DP) equals plain enumeration."""
    pats, start, area = synth.random_instance(n, 7 + n)
    v0, e = gtsp_tables(pats, start, _prepared(area))
    assert synth.brute_force(v0, e) == pytest.approx(synth.brute_force_full(v0, e), rel=1e-12)


@pytest.mark.parametrize("n", [3, 8, 12, 16, 30])
def test_optimal_never_worse_than_modified(n):
    rng = np.random.default_rng(n)
    pats, start, area = _grid_instance(n, rng)
    tr = _prepared(area)
    v0, e = gtsp_tables(pats, start, tr)
    opt = route_cost(Optimal(OptimalParams(time_budget=5.0)).stitch(pats, start, tr), v0, e)
    mod = route_cost(ModifiedTsp().stitch(pats, start, tr), v0, e)
    assert opt <= mod + 1e-9


def test_heuristic_close_to_exact_and_above_it(synth):
    """Above the exact limit the local search is used: on 10 cells it stays within 5 % of the
    Held-Karp optimum and (being a feasible route) never below it."""
    rng = np.random.default_rng(3)
    pats, start, area = _grid_instance(10, rng)
    tr = _prepared(area)
    v0, e = gtsp_tables(pats, start, tr)
    _, _, exact = held_karp(v0, e)
    heur = route_cost(Optimal(OptimalParams(exact_limit=1)).stitch(pats, start, tr), v0, e)
    assert exact - 1e-9 <= heur <= 1.05 * exact


def test_local_search_two_opt_uses_exact_variants():
    """The vectorised 2-opt/Or-opt result is a local optimum: no single reversal improves it."""
    rng = np.random.default_rng(5)
    pats, start, area = _grid_instance(14, rng)
    v0, e = gtsp_tables(pats, start, _prepared(area))
    order = local_search(nearest_neighbour(v0, e), v0, e)
    cost = viterbi(order, v0, e)[1]
    for i, j in itertools.combinations(range(len(order)), 2):
        o = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
        assert viterbi(o, v0, e)[1] >= cost - 1e-9


def test_classic_tsp_order_is_exact_over_centres(synth):
    pats, start, area = synth.random_instance(7, 42)
    tr = _prepared(area)
    cls = ClassicTsp()
    order = cls.order(pats, start, tr)
    centres = np.array([p.centroid for p in pats])
    d = tr.cost_matrix(np.vstack([start, centres]), centres)
    first = int(np.argmin(d[0]))
    assert order[0] == first

    def length(o):
        return sum(d[1 + a, b] for a, b in zip(o[:-1], o[1:], strict=True))

    rest = [c for c in range(7) if c != first]
    best = min(length([first, *p]) for p in itertools.permutations(rest))
    assert length(order) == pytest.approx(best, rel=1e-12)
    # above the exact limit the heuristic gives a valid tour no worse than nearest neighbour
    heur = ClassicTsp(ClassicTspParams(exact_limit=1)).order(pats, start, tr)
    assert sorted(heur) == list(range(7)) and heur[0] == first
    assert length(heur) <= best * 1.10


def test_modified_tsp_follows_the_papers_rule(synth):
    """First (cell, start) nearest the start point, then always the nearest unvisited start."""
    pats, start, area = synth.random_instance(6, 11)
    tr = _prepared(area)
    s0, a = transit_blocks(pats, start, tr)
    visits = ModifiedTsp().stitch(pats, start, tr)
    _visits_ok(visits, 6)
    assert s0[visits[0].cell, visits[0].variant] == pytest.approx(s0.min())
    seen = {visits[0].cell}
    for p, q in zip(visits[:-1], visits[1:], strict=True):
        row = a[p.cell, p.variant].copy()
        row[list(seen)] = np.inf
        assert a[p.cell, p.variant, q.cell, q.variant] == pytest.approx(row.min())
        seen.add(q.cell)


# ----- holes: costs are transit costs -----------------------------------------------------------


def _u_hole_area() -> Polygon:
    """A 20 x 10 room with a U-shaped obstacle in the middle, opening downward; the only ways
    from the left part to the right part are 0.3 m gaps below (y < 0.3) or above (y > 9.7) it.
    The two cells (y in 3..7) sit left and right of it, so every straight join is blocked."""
    u = [(6, 0.3), (7, 0.3), (7, 8), (13, 8), (13, 0.3), (14, 0.3), (14, 9.7), (6, 9.7)]
    return shapely.geometry.polygon.orient(Polygon([(0, 0), (20, 0), (20, 10), (0, 10)], [u]), 1.0)


class _TwoCells(Decomposer):
    name = "two_cells"

    def decompose(self, area, context):
        return [box(0, 3, 4, 7), box(16, 3, 20, 7)]


@pytest.mark.parametrize("stitcher", [ClassicTsp(), ModifiedTsp(), Optimal()])
def test_u_shaped_hole_forces_transit_around(stitcher):
    area = _u_hole_area()
    tr = Visibility()
    plan = plan_area(
        area,
        np.array([0.5, 5.0]),
        decomposer=_TwoCells(),
        # no fills or passes round the walls splitting the transit
        pattern=Boustrophedon(BoustrophedonParams(gap_spurs_to=None, walls="spurs")),
        stitcher=stitcher,
        transit=tr,
        spacing=1.0,
        width=1.0,
        check=False,
    )
    free = area.buffer(1e-7)
    transits = [s for s in plan.segments if s.kind == "transit"]
    assert transits, "the two cells must be joined by a transit"
    between = max(transits, key=lambda s: s.length)
    a, b = between.points[0], between.points[-1]
    assert not free.covers(LineString([a, b])), "the straight segment crosses the U"
    for s in transits:
        assert free.covers(LineString(s.points))
    # the link bends around the obstacle's ends, through one of the gaps
    ys = between.points[:, 1]
    assert ys.min() <= 0.3 + 1e-9 or ys.max() >= 9.7 - 1e-9
    assert between.length > np.linalg.norm(b - a) + 2.0
    # the route length counts the detour, and equals what the stitcher optimised
    assert between.length == pytest.approx(tr.cost(a, b), rel=1e-12)
    assert plan.metrics["transit_length_m"] >= between.length - 1e-9


def test_u_hole_costs_are_transit_costs_not_euclidean():
    area = _u_hole_area()
    tr = _prepared(area)
    pats = [
        Boustrophedon().pattern(box(0, 3, 4, 7), 1.0, 1.0, 0, area),
        Boustrophedon().pattern(box(16, 3, 20, 7), 1.0, 1.0, 1, area),
    ]
    _, a = transit_blocks(pats, np.array([0.5, 5.0]), tr)
    st, en = endpoint_table(pats)
    euclid = np.linalg.norm(en[0][:, None, :] - st[1][None, :, :], axis=2)
    blocked = np.array([[not area.covers(LineString([p, q])) for q in st[1]] for p in en[0]])
    assert blocked.any()
    assert np.all(a[0, :, 1, :][blocked] > euclid[blocked] + 1e-6)
    assert np.allclose(a[0, :, 1, :][~blocked], euclid[~blocked])


# ----- helpers ------------------------------------------------------------------------------------


def _grid_instance(n: int, rng: np.random.Generator):
    """``n`` small rectangles on a jittered grid (any n), a start point and the box around them."""
    from covplan.testing import rectangle_patterns

    pats = rectangle_patterns(n, rng, pitch=4.0, size=(1.5, 3.0))
    side = int(np.ceil(np.sqrt(n)))
    size = side * 4.0 + 1
    return pats, rng.uniform(0, size - 1, 2), box(-1, -1, size, size)


def test_modified_is_not_always_shorter_than_classic(synth):
    """The paper's claim (modified <= classic on every area) is not a theorem: the greedy
    nearest-start rule loses to a TSP over centres on some instances. Measured on 20 random
    8-cell instances (seeds 0..19): modified longer on 10, shorter on 5, equal on 5. This pins
    two counter-examples (seed 1: 127.76 m vs 115.75 m) and one win (seed 4)."""
    out = {}
    for seed in (1, 16, 4):
        pats, start, area = synth.random_instance(8, seed)
        tr = _prepared(area)
        v0, e = gtsp_tables(pats, start, tr)
        c = route_cost(ClassicTsp().stitch(pats, start, tr), v0, e)
        m = route_cost(ModifiedTsp().stitch(pats, start, tr), v0, e)
        o = route_cost(Optimal().stitch(pats, start, tr), v0, e)
        assert o <= min(c, m) + 1e-9
        out[seed] = (c, m)
    assert out[1][1] > out[1][0] + 1.0 and out[16][1] > out[16][0] + 1.0
    assert out[4][1] < out[4][0] - 1.0
