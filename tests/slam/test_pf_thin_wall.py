"""s5's 0.2 m wall between the rooms: its room-1 face mapped, the robot in room 2 next to its other
face. The matcher laid the room-2 returns onto the mapped room-1 face (x off by the wall's
thickness for the rest of the run). With ``freeSide`` an endpoint matches an occupied cell only
when its beam comes from the side where the cell's observed-free neighbours are."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.types import Pose2D, Scan
from covplan_plugins.slam._scan_match import match_scans
from covplan_plugins.slam.particle_filter import ParticleFilterParams, ParticleFilterSlam

from ._sim import ray_cast

ANGLES = -math.pi + np.arange(400) * (2 * math.pi / 400)


def rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


# a 0.2 m thick wall along y = 0 .. 0.2 with a 1.5 m door (x 3.5 .. 5), a wall at y = 3 behind it
DOOR = np.array(rect(0, 0, 3.5, 0.2) + rect(5, 0, 8, 0.2) + [[0, 3, 8, 3]], dtype=float)
WALL = np.array(rect(0, 0, 8, 0.2), dtype=float)  # the same wall without a door, nothing behind


def scan(world: np.ndarray, x: np.ndarray, rng: np.random.Generator) -> Scan:
    return Scan(0.0, ANGLES, ray_cast(x, ANGLES, world, 6.0) + rng.normal(0.0, 0.01, len(ANGLES)), 6.0)


def mapped_from(world: np.ndarray, poses: np.ndarray, params: ParticleFilterParams, seed: int) -> ParticleFilterSlam:
    """One particle's map of ``world`` from scans (1 cm range noise) integrated at the true
    ``poses`` (k, 3), no matching."""
    rng = np.random.default_rng(seed)
    slam = ParticleFilterSlam(params)
    slam.reset(Pose2D(*poses[0]), seed)
    for x in poses:
        slam.poses[:] = x
        slam.first = True  # map at the given pose
        slam.correct(scan(world, x, rng))
    return slam


SOUTH = np.column_stack((1.0 + 0.2 * np.arange(31), np.full(31, -0.5), np.zeros(31)))  # y = -0.5, x 1 .. 7


def climb(slam: ParticleFilterSlam, world: np.ndarray, truth: np.ndarray, start: np.ndarray,
          rng: np.random.Generator) -> tuple[np.ndarray, float, int]:
    """The pose the matcher climbs to from ``start`` with a scan taken at ``truth``; its score and
    the number of returns."""
    hits, rays = slam._beams(scan(world, truth, rng))
    slam.poses[:] = start
    bounds = slam._window(rays, 1.0)
    slam.maps.ensure(*bounds)
    field = slam._pool_field(*bounds, threads=1)
    x, score = match_scans(field, start[None], hits[None], np.ones((1, len(hits))), np.zeros(1, dtype=np.int64),
                           slam._stages())
    return x[0], float(score[0]), len(hits)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_returns_from_the_far_face_are_not_laid_on_the_mapped_face(seed: int) -> None:
    """Mapped from the south (through the door: the wall behind it and the door's jambs), then a
    scan from 0.25 m north of the wall's unmapped north face, matched from the true pose."""
    rng = np.random.default_rng(seed + 100)
    truth = np.array([5.6 + rng.uniform(0.0, 1.5), 0.45, rng.uniform(-math.pi, math.pi)])
    moved = {}
    for on in (False, True):
        slam = mapped_from(DOOR, SOUTH, ParticleFilterParams(particles=1, freeSide=on), seed)
        moved[on] = climb(slam, DOOR, truth, truth, np.random.default_rng(seed))[0] - truth
    assert -0.25 < moved[False][1] < -0.15  # pulled south by about the wall's thickness
    assert abs(moved[True][1]) < 0.02
    assert abs(moved[True][0]) < 0.08  # along the wall only the door's jambs hold it
    assert abs(moved[True][2]) < 0.01


def test_through_the_wall_scores_nothing() -> None:
    """No door, nothing else mapped: at the pose that lays the north-face returns on the mapped
    south face the score is almost every return without the test, almost none with it."""
    rng = np.random.default_rng(5)
    truth = np.array([4.0, 0.45, 0.7])
    shifted = truth - [0.0, 0.2, 0.0]
    for on, lo, hi in ((False, 0.8, 1.0), (True, 0.0, 0.02)):
        slam = mapped_from(WALL, SOUTH, ParticleFilterParams(particles=1, freeSide=on), 5)
        hits, rays = slam._beams(scan(WALL, truth, rng))
        slam.poses[:] = truth
        bounds = slam._window(rays, 1.0)
        slam.maps.ensure(*bounds)
        field = slam._pool_field(*bounds, threads=1)
        d = field.lookup(shifted[None, None], hits[None], np.zeros(1, dtype=np.int64))[0, 0]
        score = float(np.exp(-(d**2) / (2 * 0.05**2)).mean())  # per return
        assert lo <= score <= hi, (on, score)


def test_returns_from_the_mapped_side_still_count() -> None:
    """From the mapped side every return still counts: an offset pose is corrected onto the wall
    with the score it has without the test, grazing beams included."""
    for on in (False, True):
        slam = mapped_from(WALL, SOUTH, ParticleFilterParams(particles=1, freeSide=on), 7)
        truth = np.array([4.0, -0.4, 0.3])
        x, score, n = climb(slam, WALL, truth, truth + [0.0, 0.06, 0.0], np.random.default_rng(7))
        assert abs(x[1] - truth[1]) < 0.015, on
        assert score > 0.9 * n, on


def test_a_wall_first_seen_grazing_matches_grazing_beams_from_its_other_end() -> None:
    """``sameSide``'s failure on s5: a wall first seen at a grazing angle from its west end has
    a mean beam direction along it, so grazing beams from its east end read as the other side.
    The free side is across the wall whatever the beams' angles."""
    west = np.array([[0.5, -1.0, 0.0], [0.7, -1.0, 0.0]])  # the face y = 0 seen at 10 .. 35 deg
    x_east = np.array([7.5, -1.0, math.pi])
    refused = {}
    for opt in ("sameSide", "freeSide"):
        slam = mapped_from(WALL, west, ParticleFilterParams(particles=1, **{opt: True}), 9)
        rng = np.random.default_rng(9)
        hits, rays = slam._beams(scan(WALL, x_east, rng))
        slam.poses[:] = x_east
        bounds = slam._window(rays, 1.0)
        slam.maps.ensure(*bounds)
        field = slam._pool_field(*bounds, threads=1)
        world = np.column_stack((x_east[0] - hits[:, 0], x_east[1] - hits[:, 1]))
        mapped = (world[:, 0] > 2.0) & (world[:, 0] < 5.0) & (np.abs(world[:, 1]) < 0.05)  # seen from both ends
        d, any_side = (field.lookup(x_east[None, None], hits[None], np.zeros(1, dtype=np.int64), sided=s)[0, 0]
                       for s in (True, False))
        assert mapped.sum() > 10 and (any_side[mapped] < 0.1).mean() > 0.5
        refused[opt] = float((d[mapped] != any_side[mapped]).mean())
    assert refused["sameSide"] > 0.9
    assert refused["freeSide"] == 0.0
