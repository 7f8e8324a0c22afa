"""The boustrophedon's slivers: a cell much narrower than a swath, of a small area, gets no lines
(its neighbours' run-on lines sweep it) instead of a visit that can cost a long transit."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from covplan.metrics import coverage_figures
from covplan.planner import plan_area
from covplan.plugins import default_registry
from covplan_plugins.pattern.boustrophedon import Boustrophedon, BoustrophedonParams

#: the pattern these tests are about: lines run to the walls, spurs into the corners they miss
SPURS = BoustrophedonParams(walls="spurs")

#: an L of two corridors meeting at a junction whose walls are 0.08 m out of line (as
#: heidelberg_corridors): the decomposition leaves a 0.08 m sliver between the corridors
L_AREA = Polygon([(0, 0), (1.6, 0), (1.6, 3), (20, 3), (20, 4.4), (1.68, 4.4), (1.68, 20), (0, 20)])
SLIVER = box(1.6, 3, 1.68, 4.4)


def test_a_sliver_gets_no_lines_and_a_wide_cell_keeps_them():
    w = 0.5
    p = Boustrophedon(SPURS).pattern(SLIVER, w, w, 0, L_AREA)
    assert p.lines == []
    assert len(Boustrophedon.tuned(walls="spurs", sliver_width=0).pattern(SLIVER, w, w, 0, L_AREA).lines) >= 1
    assert len(Boustrophedon(SPURS).pattern(box(1.68, 3, 20, 4.4), w, w, 0, L_AREA).lines) == 3
    # only where the area is large enough to hold wider cells
    assert len(Boustrophedon(SPURS).pattern(SLIVER, w, w, 0, SLIVER.buffer(0.3)).lines) >= 1


def _corridors():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "decomposition"))
    from decomp_shapes import real_areas, width_for

    found = [a for f, a in real_areas() if f.endswith("heidelberg_corridors")]
    if not found:
        pytest.skip("../shared/data/areas with heidelberg_corridors is absent")
    return found[0], width_for(found[0])


def _plan(area: Polygon, w: float, **params) -> tuple[float, float]:
    reg = default_registry()
    plan = plan_area(area, np.asarray(area.exterior.coords[0], dtype=float),
                     decomposer=reg.get("decomposition", "bcd").cls(),
                     pattern=Boustrophedon.tuned(walls="spurs", **params),
                     stitcher=reg.get("stitching", "modified_tsp").cls(),
                     transit=reg.get("transit", "visibility").cls(), spacing=w, width=w)
    path = plan.path
    return float(np.hypot(*np.diff(path, axis=0).T).sum()), coverage_figures(path, area, w)["coverage_ratio"]


def test_the_corridors_junction_slivers_cost_no_transit():
    """heidelberg_corridors: bcd leaves two slivers at the junction; visiting them last costs a
    transit back along the whole corridor."""
    area, w = _corridors()
    length, cov = _plan(area, w)
    length0, cov0 = _plan(area, w, sliver_width=0)
    assert length < 0.95 * length0
    assert cov >= cov0 - 1e-4 and cov >= 0.995
