"""The boustrophedon pattern's coverage slack: shorter spurs and no line for a hair-thin strip,
within the share of the cell's area the slack allows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from covplan.geometry import polyline_length
from covplan.metrics import coverage_figures
from covplan_plugins.pattern.boustrophedon import (
    SPUR_ANGLES_DEG,
    SPUR_FRACTIONS,
    SPUR_GAP_LOSS,
    Boustrophedon,
    pooled_spur_fractions,
    sweep_offsets,
)


def _figures(cell: Polygon, width: float, **params) -> tuple[float, float, int]:
    """(path length, coverage ratio, lines) of the cell's own pattern, the cell as the area."""
    pattern = Boustrophedon.tuned(walls="spurs", **params).pattern(cell, width, width, 0, cell)
    path = pattern.variant(0)
    return polyline_length(path), coverage_figures(path, cell, width)["coverage_ratio"], len(pattern.lines)


@pytest.mark.parametrize("cell", [box(0, 0, 20, 10), Polygon([(0, 0), (30, 0), (36, 12), (6, 12)])],
                         ids=["rectangle", "parallelogram"])
def test_slack_shortens_the_spurs_within_its_share_of_the_area(cell):
    width = 1.0
    full_len, full_cov, _ = _figures(cell, width, coverage_slack=0.0)
    len_, cov, _ = _figures(cell, width)
    slack = Boustrophedon.coverage_slack
    assert len_ < full_len * 0.97  # the spurs' last tenths are most of their length
    assert cov >= full_cov - slack - 1e-4  # and leave no more than the slack allows
    assert cov >= 0.995


def test_no_slack_keeps_the_full_spurs():
    """coverage_slack 0 is the pattern as it was: every spur spur_fraction of the way."""
    cell = box(0, 0, 20, 10)
    pattern = Boustrophedon.tuned(walls="spurs", coverage_slack=0.0).pattern(cell, 1.0, 1.0, 0, cell)
    ok = np.isfinite(pattern.spurs[..., 0])
    i, e, side = np.nonzero(ok)
    tips = pattern.spurs[ok]
    lines = np.array(pattern.lines)
    toward = lines[np.where(side == 0, i - 1, i + 1), e]
    base = lines[i, e]
    assert np.allclose(np.hypot(*(tips - base).T), 0.5 * np.hypot(*(toward - base).T))


def test_a_hair_thin_strip_gets_no_line_of_its_own():
    """A cell 10.005 swaths wide: ten lines at exactly the spacing leave 0.05 % unswept (the spurs may take the rest of the slack), an eleventh
    line would add a tenth to the length; without slack (or for a wider strip) it is swept."""
    width = 1.0
    hair = box(0, 0, 30, 10.005)
    _, cov, n = _figures(hair, width)
    _, cov0, n0 = _figures(hair, width, coverage_slack=0.0)
    assert (n, n0) == (10, 11)
    assert cov >= cov0 - Boustrophedon.coverage_slack - 1e-4  # the strip and shorter spurs together
    ys = sweep_offsets(0.0, 10.005, width, width, slack=0.001)
    assert np.diff(ys).max() <= width + 1e-9  # never more than the spacing apart
    assert ys[0] == pytest.approx(width / 2 + 0.0025) and ys[-1] == pytest.approx(10.005 - width / 2 - 0.0025)
    assert len(sweep_offsets(0.0, 10.05, width, width, slack=0.001)) == 11  # a 0.5 % strip is swept


def _pooled(angles, reach, budget):
    unit = np.ones(len(angles))
    f = pooled_spur_fractions(np.asarray(angles, dtype=float), np.asarray(reach, dtype=float), unit, budget)
    k = np.searchsorted(SPUR_FRACTIONS, f)
    rows = np.array([np.interp(a, SPUR_ANGLES_DEG, SPUR_GAP_LOSS[:, j]) for a, j in zip(angles, k, strict=True)])
    return f, float((2 * f * np.asarray(reach)).sum()), float(rows.sum())


def test_pooled_spurs_stay_within_budget_and_cut_the_costly_ones_first():
    rng = np.random.default_rng(3)
    angles = rng.uniform(0, 65, 40)
    reach = 1.0 / np.cos(np.radians(angles))  # a leaning wall: the way to the next line's end is longer
    lengths, losses = [], []
    for budget in (0.0, 0.05, 0.2, 1.0, 5.0):
        f, length, loss = _pooled(angles, reach, budget)
        assert loss <= budget + 1e-9
        lengths.append(length)
        losses.append(loss)
    assert np.all(np.diff(lengths) <= 1e-9) and lengths[-1] < lengths[0]  # more slack, less spur
    assert lengths[0] == pytest.approx(2 * SPUR_FRACTIONS[-1] * reach.sum())  # no slack: full spurs
    # two gaps that lose alike if cut back, one spur reaching three times as far: it is cut first
    f, _, _ = _pooled([20.0, 20.0], [1.0, 3.0], 0.03)
    assert f[1] < f[0]
    # past the table's steepest angle the spur stays whole
    f, _, _ = _pooled([80.0, 0.0], [1.0, 1.0], 10.0)
    assert f[0] == SPUR_FRACTIONS[-1] and math.isclose(f[1], 0.0)


def test_cell_cost_keeps_a_room_one_cell():
    """A room a few centimetres off square: Eq. 4 alone has ear clipping cut it along the diagonal
    (two triangles whose plain patterns undercut the room's by centimetres, swept at 45 degrees to
    every wall); the cell change the default cell_cost adds keeps it whole, and its drawn path is
    shorter and covers more."""
    from covplan.interfaces import PlanContext
    from covplan_plugins.decomposition.msa_ear_clip import MSAEarClip

    room = Polygon([(0, 0), (4, 0), (4.03, 4.35), (0.02, 4.36)])
    width = 0.5
    out = {}
    for cc in (0.0, Boustrophedon.cell_cost):
        pattern = Boustrophedon.tuned(walls="spurs", cell_cost=cc)
        ctx = PlanContext(start=np.zeros(2), spacing=width, coverage_width=width, seed=0, pattern=pattern)
        cells = MSAEarClip().decompose(room, ctx)
        path = np.vstack([pattern.pattern(c, width, width, i, room).variant(0) for i, c in enumerate(cells)])
        out[cc] = (len(cells), polyline_length(path), coverage_figures(path, room, width)["coverage_ratio"])
    (n0, len0, cov0), (n1, len1, cov1) = out.values()
    assert (n0, n1) == (2, 1)
    assert len1 < 0.95 * len0 and cov1 > cov0


def test_packed_lines_put_the_leftover_where_the_cell_is_short():
    """A trapezoid 10.6 swaths high tapering from 40 to 6: eleven lines either way, all at most a
    spacing apart; packed from its base, the leftover is swept by the short top lines, and the
    lines are shorter."""
    width = 1.0
    tri = Polygon([(0, 0), (40, 0), (26, 10.6), (20, 10.6)])
    packed = Boustrophedon.tuned(walls="spurs", coverage_slack=0.0).pattern(tri, width, width, 0, tri)
    even = Boustrophedon.tuned(walls="spurs", coverage_slack=0.0, pack_lines=False).pattern(tri, width, width, 0, tri)
    assert len(packed.lines) == len(even.lines) == 11
    ys = np.array([ln[0, 1] for ln in packed.lines])
    assert np.diff(ys).max() <= width + 1e-9
    assert np.allclose(np.diff(ys)[:-1], width)  # exactly the spacing from the base up
    assert packed.sweep_length < even.sweep_length - 2.0
    cover = [coverage_figures(p.variant(0), tri, width)["coverage_ratio"] for p in (packed, even)]
    assert cover[0] >= cover[1] - 1e-3
