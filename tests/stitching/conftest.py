"""Synthetic stitching instances: rectangles with a few sweep lines each, plus a brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from covplan.testing import rect_pattern
from covplan.types import CellPattern


def random_instance(n: int, seed: int) -> tuple[list[CellPattern], np.ndarray, Polygon]:
    """``n`` random non-overlapping rectangles on a grid inside a big box; start point too."""
    rng = np.random.default_rng(seed)
    slots = rng.permutation(16)[:n]
    pats = []
    for i, s in enumerate(slots):
        gx, gy = divmod(int(s), 4)
        w, h = rng.uniform(2.0, 4.5, 2)
        pats.append(rect_pattern(i, gx * 5.0, gy * 5.0, w, h, int(rng.integers(1, 5)), bool(rng.integers(0, 2))))
    start = rng.uniform(0, 20, 2)
    return pats, start, box(-1, -1, 21, 21)


def brute_force(v0: np.ndarray, e: np.ndarray) -> float:
    """Minimum over every order; variants by exhaustive DP over each order (exact)."""
    n, k = v0.shape
    best = np.inf
    perms = np.array(list(itertools.permutations(range(n))), dtype=int)
    f = v0[perms[:, 0]]
    for i in range(1, n):
        f = (f[:, :, None] + e[perms[:, i - 1], :, perms[:, i], :]).min(axis=1)
    best = float(f.min())
    return best


def brute_force_full(v0: np.ndarray, e: np.ndarray) -> float:
    """Minimum over every order AND every variant assignment, enumerated (small n only)."""
    n, k = v0.shape
    best = np.inf
    for perm in itertools.permutations(range(n)):
        for ks in itertools.product(range(k), repeat=n):
            c = v0[perm[0], ks[0]] + sum(e[perm[i - 1], ks[i - 1], perm[i], ks[i]] for i in range(1, n))
            best = min(best, c)
    return float(best)


class Synth:
    """The helpers above, handed to tests by the ``synth`` fixture."""

    rect_pattern = staticmethod(rect_pattern)
    random_instance = staticmethod(random_instance)
    brute_force = staticmethod(brute_force)
    brute_force_full = staticmethod(brute_force_full)


@pytest.fixture
def synth() -> type[Synth]:
    return Synth
