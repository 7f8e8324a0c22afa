"""finish_cells' vectorised pass keeps exactly what the per-cycle cleaning keeps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from decomp_shapes import DEGENERATE_AREAS, WIDE_AREAS, random_area

from covplan.interfaces import PlanContext
from covplan_plugins.decomposition import _polygon_utils as U
from covplan_plugins.decomposition import bcd as bcd_module


def _reference(cycles, pts, min_area=0.0):
    """The per-cycle definition: clean, split at pinches, clean again, keep positive area."""
    out = []
    for cyc in cycles:
        for part in U.split_pinches(U.clean_cycle(cyc, pts), pts):
            part = U.clean_cycle(part, pts)
            if len(part) >= 3 and U.cycle_area(part, pts) > min_area:
                out.append(part)
    return out


SHAPES = {**WIDE_AREAS, **DEGENERATE_AREAS, "random_1000_20": random_area(1000, 20, 4),
          "random_400_3": random_area(400, 3, 5)}


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_finish_cells_equals_the_per_cycle_cleaning(registry, shape, monkeypatch):
    area = SHAPES[shape]
    width = max(math.sqrt(area.area) / 40, 1e-3)
    seen = []

    def spy(cycles, pts, min_area=0.0):
        got = U.finish_cells(cycles, pts, min_area)
        seen.append((got, _reference(cycles, pts, min_area), sum(len(c) for c in cycles)))
        return got

    monkeypatch.setattr(bcd_module, "finish_cells", spy)
    ctx = PlanContext(start=np.asarray(area.exterior.coords[0]), spacing=width, coverage_width=width, seed=0,
                      pattern=registry.get("pattern", "boustrophedon").cls())
    for opts in ({}, {"cells": "monotone", "angle_deg": 37.0}):
        bcd_module.BCD(bcd_module.BCD.Params(**opts)).decompose(area, ctx)
    assert seen
    for got, want, _ in seen:
        assert got == want


def test_finish_cells_vectorised_pass_on_dirty_cycles():
    """Big inputs take the vectorised pass: repeats, spikes and pinches still go the slow way."""
    rng = np.random.default_rng(0)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 500))
    pts = np.column_stack((np.cos(ang), np.sin(ang)))
    out = pts[10] / np.linalg.norm(pts[10])
    pts = np.vstack([pts, [pts[10] + 0.3 * out, [0.0, 0.0], pts[10] + 0.1 * out]])
    ring = list(range(500))
    spike = ring[:11] + [500, 502] + ring[11:]  # out to 500 and straight back to 502: a spike
    repeat = ring[:50] + [49] + ring[50:]  # a repeated vertex: dropped
    pinch = ring[:250] + [501] + ring[250:] + [501]  # the centre met twice: split in two
    cycles = [ring, spike, repeat, pinch, [0, 1, 2][::-1]]
    assert sum(len(c) for c in cycles) >= 400
    assert U.finish_cells(cycles, pts) == _reference(cycles, pts)
