"""The visibility graph's quick "no" (``OutsideRaster``): segments through a pixel wholly outside
the area are rejected before GEOS's exact test. It must never reject a free segment, whatever
the area's slivers, and the graph and links must be those of the exact test alone."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from covplan_plugins.transit._blocked import OutsideRaster
from covplan_plugins.transit.visibility import Visibility, VisibilityParams

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data"))


def comb_with_slivers(gap: float) -> Polygon:
    """A 40 x 30 m room whose middle is a block cut by diagonal slits ``gap`` wide (the raster's
    pixel is 0.01 m here: 0.002 m slits cover no pixel centre): the slits are free space."""
    block = box(10, 5, 30, 25)
    slits = [shapely.LineString([(10 + 4 * k, 5), (14 + 4 * k, 25)]).buffer(gap / 2, cap_style="flat")
             for k in range(5)]
    hole = block.difference(shapely.union_all(slits))
    holes = [g.exterior.coords for g in shapely.get_parts(hole)]
    return Polygon(box(0, 0, 40, 30).exterior.coords, holes)


def all_pairs(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(len(p), 1)
    return p[i], p[j]


@pytest.mark.parametrize("gap", [0.002, 0.02])
def test_no_free_segment_is_rejected_even_along_a_slit_thinner_than_a_pixel(gap):
    area = comb_with_slivers(gap)
    raster = OutsideRaster(area)
    assert raster.res < 0.05 and (gap > raster.res or gap < raster.res / 4)
    # segments along the slits' axes (free), across the block (not), and between random points
    k = np.arange(5)
    along = (np.column_stack([10 + 4 * k + 0.2, np.full(5, 5.0 + 1.0)]),
             np.column_stack([14 + 4 * k - 0.2, np.full(5, 25.0 - 1.0)]))
    rng = np.random.default_rng(3)
    pts = rng.uniform((0, 0), (40, 30), (300, 2))
    pts = pts[shapely.covers(area, shapely.points(pts))]
    a, b = all_pairs(pts)
    a, b = np.vstack([along[0], a]), np.vstack([along[1], b])
    free = shapely.covers(area, shapely.linestrings(np.stack([a, b], axis=1)))
    blocked = raster.blocked(a, b)
    assert free[:5].all() and not blocked[:5].any()
    assert not (blocked & free).any()
    # and it does its job: most segments through the block are caught before the exact test
    assert blocked.sum() > 0.8 * (~free).sum()


def test_a_segment_leaving_the_raster_is_blocked():
    raster = OutsideRaster(box(0, 0, 10, 10))
    a = np.array([[5.0, 5.0], [1.0, 1.0]])
    b = np.array([[50.0, 5.0], [9.0, 9.0]])
    np.testing.assert_array_equal(raster.blocked(a, b), [True, False])


def _areas() -> list[tuple[str, Polygon]]:
    import sys

    sys.path.insert(0, str(REPO / "tests" / "decomposition"))
    from decomp_shapes import random_area

    out = [("random_1000_h20", random_area(1000, 20, seed=1020)), ("slits", comb_with_slivers(0.005))]
    maps = sorted((DATA / "maps").glob("*/*.yaml")) if (DATA / "maps").is_dir() else []
    for m in maps:
        if m.parent.name in ("gdc_1n", "yujin_rnd_hokuyo"):
            from covplan.area import polygon_from_map, simplify
            from covplan.mission import AreaSpec

            out.append((m.parent.name, simplify(polygon_from_map(m, AreaSpec(file=str(m)), None), 0.1)))
    return out


@pytest.mark.parametrize("name, area", _areas(), ids=lambda x: x if isinstance(x, str) else "")
def test_the_graph_and_links_are_those_of_the_exact_test(name, area, monkeypatch):
    import covplan_plugins.transit.visibility as vis

    monkeypatch.setattr(vis, "_RASTER_MIN_SEGMENTS", 10)  # these areas' batches are smaller than intel's
    monkeypatch.setattr(vis, "_RASTER_USE_SEGMENTS", 1)
    fast, exact = Visibility(), Visibility(VisibilityParams(raster=False))
    fast.prepare(area, 0)
    exact.prepare(area, 0)
    assert fast.reflex.raster is not None and exact.reflex.raster is None
    for x, y in zip(fast.reflex.graph, exact.reflex.graph, strict=True):
        np.testing.assert_array_equal(x, y)
    rng = np.random.default_rng(7)
    x0, y0, x1, y1 = area.bounds
    pts = rng.uniform((x0, y0), (x1, y1), (400, 2))
    pts = pts[shapely.covers(area.buffer(-1e-3), shapely.points(pts))][:40]
    src, dst = pts[: len(pts) // 2], pts[len(pts) // 2:]
    np.testing.assert_allclose(fast.cost_matrix(src, dst), exact.cost_matrix(src, dst))
    for a, b in zip(src[:5], dst[:5], strict=False):
        np.testing.assert_allclose(fast.link(a, b), exact.link(a, b))
