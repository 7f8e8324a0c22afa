"""covplan.geometry's small helpers."""

from __future__ import annotations

import math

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


def test_turning_counts_sharp_corners_and_the_heading_change():
    """A boustrophedon of three lines: four right-angle corners, one revolution in all; a
    spur out and back adds a sharp corner and half a turn; collinear and duplicate points add
    nothing."""
    from covplan.geometry import turning

    zig = np.array([[0, 0], [4, 0], [4, 0.5], [0, 0.5], [0, 1.0], [4, 1.0]], dtype=float)
    sharp, turned = turning(zig)
    assert sharp == 4 and turned == pytest.approx(2 * math.pi)
    spur = np.array([[0, 0], [2, 0], [3, 0], [3, 0], [2, 0]], dtype=float)
    sharp, turned = turning(spur)
    assert sharp == 1 and turned == pytest.approx(math.pi)
    gentle = np.array([[0, 0], [1, 0], [2, 0.2], [3, 0.5]], dtype=float)
    assert turning(gentle)[0] == 0 and 0 < turning(gentle)[1] < math.radians(35)
    assert turning(np.array([[0.0, 0.0], [1.0, 0.0]])) == (0, 0.0)
