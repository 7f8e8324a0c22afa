"""``wallAlong``: an endpoint's distance to the wall through its nearest cell's mean return, not to
the mean return itself. Along a wall the mean returns sit a cell apart, so a point-to-point
distance adds up to a cell of along-wall offset to every beam; far returns, a beam spacing apart,
then hold the heading by their along-wall quantisation. Measured to the wall, they don't."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from covplan_plugins.slam._fields import NearestPointField
from covplan_plugins.slam.particle_filter import ParticleFilterParams

from .test_pf_thin_wall import climb, mapped_from

RES = 0.05


def wall_field(along: float | None, side: tuple[float, float] = (0.0, 1.0)) -> NearestPointField:
    """A 60 x 40 cell window whose only occupied cells are a wall along row 20 from column 10 to
    49, each cell's mean return at its centre, free side ``side``."""
    h, w = 40, 60
    near = np.empty((1, h, w, 4), dtype=np.float32)
    cols = np.clip(np.arange(w), 10, 49) + 0.5  # the nearest wall cell of each column
    near[0, :, :, 0] = cols[None, :]
    near[0, :, :, 1] = 20.5
    near[0, :, :, 2:] = side
    return NearestPointField(near, np.zeros(2), RES, along=along)


def lookup(field: NearestPointField, pts: np.ndarray) -> np.ndarray:
    return field.lookup(np.zeros((1, 1, 3)), pts[None] * RES, np.zeros(1, dtype=np.int64), sided=False)[0, 0]


def test_along_the_wall_only_the_perpendicular_offset_counts() -> None:
    off = np.array([-0.45, -0.3, 0.0, 0.3, 0.45])  # along-wall offset from the cell's mean, cells
    perp = np.array([0.1, -0.3, 0.2, 0.5, -0.05])
    pts = np.column_stack((30.5 + off, 20.5 + perp))
    np.testing.assert_allclose(lookup(wall_field(None), pts), np.hypot(off, perp) * RES, atol=1e-6)
    np.testing.assert_allclose(lookup(wall_field(1.0), pts), np.abs(perp) * RES, atol=1e-6)
    # beyond ``along`` cells the excess counts
    got = lookup(wall_field(0.25), pts)
    np.testing.assert_allclose(got, np.hypot(np.maximum(np.abs(off) - 0.25, 0), perp) * RES, atol=1e-6)


def test_past_the_wall_end_and_without_a_side_the_point_counts() -> None:
    """Past the wall's last cell the distance grows again (a corner is not an endless wall); a cell
    with no free side (free all round or nowhere) is measured to its point."""
    pts = np.array([[55.5, 20.5], [57.5, 21.0]])
    end = np.array([49.5, 20.5])
    along, perp = pts[:, 0] - end[0], pts[:, 1] - end[1]
    np.testing.assert_allclose(lookup(wall_field(1.0), pts), np.hypot(along - 1.0, perp) * RES, atol=1e-6)
    np.testing.assert_allclose(lookup(wall_field(1.0, (0.0, 0.0)), pts), np.hypot(along, perp) * RES, atol=1e-6)


def test_the_option_needs_free_sides() -> None:
    with pytest.raises(ValidationError, match="wallAlong needs freeSide"):
        ParticleFilterParams(wallAlong=1.0)
    assert ParticleFilterParams(wallAlong=1.0, freeSide=True).wallAlong == 1.0


# a 6 x 5 m room with a pillar, mapped from 12 true poses along its middle
ROOM = np.array([[0, 0, 6, 0], [6, 0, 6, 5], [6, 5, 0, 5], [0, 5, 0, 0],
                 [2.5, 2.8, 3.1, 2.8], [3.1, 2.8, 3.1, 3.3], [3.1, 3.3, 2.5, 3.3], [2.5, 3.3, 2.5, 2.8]], dtype=float)
ALONG = np.column_stack((0.8 + 0.4 * np.arange(12), np.full(12, 1.6), np.linspace(0.0, 2.5, 12)))


def test_matches_are_closer_to_the_truth() -> None:
    """A scan from a pose between the mapped ones, matched from 2 cm and 1 deg off: over seeded
    trials, position and heading errors with ``wallAlong`` are well under the point-to-point
    matcher's (8 refinements, so the climb's last step is far below both)."""
    err: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
    for seed in range(12):
        rng = np.random.default_rng(seed)
        truth = np.array([rng.uniform(1.0, 5.0), rng.uniform(1.2, 2.2), rng.uniform(-math.pi, math.pi)])
        start = truth + [0.02, -0.02, math.radians(1.0)]
        for on in (False, True):
            params = ParticleFilterParams(particles=1, freeSide=True, wallAlong=1.0 if on else 0.0, iterations=8)
            slam = mapped_from(ROOM, ALONG, params, seed)
            x = climb(slam, ROOM, truth, start, np.random.default_rng(seed + 50))[0]
            err[on].append((math.hypot(*(x[:2] - truth[:2])), abs(math.remainder(x[2] - truth[2], math.tau))))
    rms = {k: np.sqrt(np.mean(np.square(v), axis=0)) for k, v in err.items()}
    assert rms[True][0] < 0.8 * rms[False][0], rms  # metres
    assert rms[True][1] < 0.8 * rms[False][1], rms  # radians
    assert rms[True][0] < 0.005 and rms[True][1] < math.radians(0.1), rms
