"""covplan.geometry's small helpers."""

from __future__ import annotations

import numpy as np
import pytest


def test_edge_directions_longest_total_first_and_folded_mod_pi():
    from covplan.geometry import edge_directions

    # an L-shaped ring: 12 m of horizontal edges (east and west), 8 m of vertical ones
    ring = np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 4], [0, 4]], float)
    nxt = np.roll(np.arange(len(ring)), -1)
    dirs = edge_directions(ring, nxt)
    assert len(dirs) == 2  # east and west edges are one direction, north and south the other
    assert dirs[0] == pytest.approx(0.0) and dirs[1] == pytest.approx(np.pi / 2)
    assert edge_directions(ring, nxt, max_candidates=1) == dirs[:1]
