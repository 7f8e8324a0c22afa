"""Hill-climbing scan matching of many poses at once against likelihood fields (GMapping's matcher)."""

from __future__ import annotations

import numpy as np

from covplan.types import wrap_angle
from covplan_plugins.slam._fields import DistanceField, NearestPointField


def compose_poses(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Row-wise p (+) d for (..., 3) arrays."""
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    return np.stack(
        (p[..., 0] + c * d[..., 0] - s * d[..., 1], p[..., 1] + s * d[..., 0] + c * d[..., 1], wrap_angle(p[..., 2] + d[..., 2])),
        axis=-1,
    )


def between_poses(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise pose of b in a's frame."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack((c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])), axis=-1)


_MOVES = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def match_scans(
    field: DistanceField | NearestPointField,
    x: np.ndarray,
    pts: np.ndarray,
    valid: np.ndarray,
    fidx: np.ndarray,
    stages: list[tuple[float, float, float, int]],
) -> tuple[np.ndarray, np.ndarray]:
    """GMapping-style hill climbing of poses ``x`` (n, 3), all at once.

    ``pts`` (n, m, 2) robot-frame endpoints with ``valid`` (n, m) masks, matched against fields
    ``fidx``; each stage is (sigma, linear step, angular step, refinements): the score
    sum(exp(-d^2 / 2 sigma^2)) is climbed by +-step moves in x, y, theta, halving the steps when no
    move improves it; only the poses still refining are scored. Returns the poses and their
    final-stage scores.
    """
    x = x.copy()
    n = len(x)
    best = np.zeros(n)
    for sigma, lstep, astep, iters in stages:
        k2 = 1.0 / (2 * sigma * sigma)

        def score(cand: np.ndarray, rows: np.ndarray, k2: float = k2) -> np.ndarray:
            return (np.exp(-k2 * field.lookup(cand, pts[rows], fidx[rows]) ** 2) * valid[rows, None, :]).sum(-1)

        step = np.tile([lstep, lstep, astep], (n, 1))
        refine = np.zeros(n, dtype=int)
        best = score(x[:, None, :], slice(None))[:, 0]
        for _ in range(8 * (iters + 1)):
            act = np.flatnonzero(refine <= iters)
            if not len(act):
                break
            cand = x[act, None, :] + _MOVES[None, 1:] * step[act, None, :]
            sc = score(cand, act)
            j = np.argmax(sc, axis=1)
            top = sc[np.arange(len(act)), j]
            up = top > best[act]
            better, worse = act[up], act[~up]
            x[better] = cand[up, j[up]]
            best[better] = top[up]
            step[worse] *= 0.5
            refine[worse] += 1
    x[:, 2] = wrap_angle(x[:, 2])
    return x, best
