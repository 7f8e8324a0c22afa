"""Stitching many cells: the lazy 4n x 4n greedy makes the full matrix's choices, and the
candidate-list local search gives valid, exact, locally optimal centre tours."""

from __future__ import annotations

import numpy as np
import pytest

from covplan.testing import pillar_room as pillar_room_instance
from covplan_plugins.stitching._tsp import (
    INF,
    LazyCosts,
    _two_opt_moves,
    endpoint_table,
    lazy_greedy,
    local_search,
    nearest_neighbour,
    pair_costs,
    representative_points,
    sparse_local_search,
    transit_blocks,
)
from covplan_plugins.stitching.classic_tsp import ClassicTsp, ClassicTspParams
from covplan_plugins.stitching.modified_tsp import (
    ModifiedTsp,
    ModifiedTspParams,
    modified_tsp_visits,
)
from covplan_plugins.transit.visibility import Visibility


def pillar_room(n: int, seed: int):
    """:func:`covplan.testing.pillar_room` with its visibility transit prepared."""
    pats, start, area = pillar_room_instance(n, seed)
    tr = Visibility()
    tr.prepare(area, 0)
    return pats, start, tr


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lazy_greedy_makes_the_full_matrix_choices(seed):
    pats, start, tr = pillar_room(60, seed)
    s0, a = transit_blocks(pats, start, tr)
    full = modified_tsp_visits(s0, a)
    lazy = ModifiedTsp().stitch(pats, start, tr)
    assert lazy == full
    assert ModifiedTsp(ModifiedTspParams(matrix="full")).stitch(pats, start, tr) == full
    # and some of the links it compared were really blocked (the bound was not exact)
    st, en = endpoint_table(pats)
    euclid = np.linalg.norm(en[:, :, None, None, :] - st[None, None, :, :, :], axis=-1)
    assert (a > euclid + 1e-6).any()


def test_lazy_greedy_generic_transit_without_pair_queries():
    """A transit with only ``cost_matrix`` (no pair_costs / segments_free) gets the same visits."""
    pats, start, tr = pillar_room(20, 3)

    class MatrixOnly:
        area = tr.area

        def cost_matrix(self, s, t):
            return tr.cost_matrix(s, t)

    st, en = endpoint_table(pats)
    s0, a = transit_blocks(pats, start, tr)
    assert lazy_greedy(st, en, start, MatrixOnly()) == modified_tsp_visits(s0, a)


def _tour_cost(order, d) -> float:
    return float(sum(d[p, q] for p, q in zip(order[:-1], order[1:], strict=True)))


@pytest.mark.parametrize("seed", [0, 4])
def test_sparse_local_search_is_exact_valid_and_near_the_dense_one(seed):
    pats, start, tr = pillar_room(80, seed)
    centres = representative_points(pats, tr.area)
    full = tr.cost_matrix(centres, centres)
    costs = LazyCosts(tr, centres)
    nn = [v.cell for v in lazy_greedy(centres[:, None, :], centres[:, None, :], start, tr)]
    order = sparse_local_search(nn, costs, time_budget=30.0)
    assert sorted(order) == list(range(80)) and order[0] == nn[0]
    # every link of the result is exact, and the tour is no longer than nearest neighbour's
    assert costs.exact[order[:-1], order[1:]].all()
    assert np.allclose(costs.d[order[:-1], order[1:]], full[order[:-1], order[1:]], rtol=1e-12, atol=1e-12)
    assert _tour_cost(order, full) <= _tour_cost(nn, full) + 1e-9
    # a local optimum of its own move set on the exact costs
    t = np.asarray(order)
    pos = np.empty(80, dtype=int)
    pos[t] = np.arange(80)
    gains = _two_opt_moves(t, pos, costs.neighbours(10), full)[0]
    assert gains.max() <= 1e-9 * _tour_cost(order, full)
    # within a few per cent of the dense 2-opt/Or-opt over all pairs
    v0 = np.full((80, 1), INF)
    v0[nn[0], 0] = 0.0
    d = full.copy()
    np.fill_diagonal(d, INF)
    dense = local_search(nearest_neighbour(v0, d[:, None, :, None]), v0, d[:, None, :, None], 30.0)
    assert _tour_cost(order, full) <= 1.05 * _tour_cost(dense, full)


def test_classic_tsp_above_the_dense_limit():
    pats, start, tr = pillar_room(50, 5)
    sparse = ClassicTsp(ClassicTspParams(dense_limit=20)).stitch(pats, start, tr)
    dense = ClassicTsp().stitch(pats, start, tr)
    assert sorted(v.cell for v in sparse) == list(range(50))
    centres = representative_points(pats, tr.area)
    assert sparse[0].cell == dense[0].cell == int(np.argmin(tr.cost_matrix(start, centres)[0]))
    full = tr.cost_matrix(centres, centres)
    c_sparse = _tour_cost([v.cell for v in sparse], full)
    c_dense = _tour_cost([v.cell for v in dense], full)
    assert c_sparse <= 1.05 * c_dense


def test_pair_costs_helper_matches_the_matrix_for_any_transit():
    pats, start, tr = pillar_room(12, 6)
    st, en = endpoint_table(pats)
    a, b = en.reshape(-1, 2), st.reshape(-1, 2)[::-1]

    class MatrixOnly:
        def cost_matrix(self, s, t):
            return tr.cost_matrix(s, t)

    want = np.diag(tr.cost_matrix(a, b))
    assert np.allclose(pair_costs(tr, a, b), want, rtol=1e-12, atol=1e-12)
    assert np.allclose(pair_costs(MatrixOnly(), a, b), want, rtol=1e-12, atol=1e-12)
