"""Turns between sweep lines kept inside the free space, and corner cuts in place of spurs.

A turn a wall stands across has its line ends pulled back; a spur pointing away from a turn along a
straight wall is swept by a diagonal instead of out and back."""

from __future__ import annotations

import numpy as np
import shapely

from covplan.geometry import point_segment_distance


def corner_cut_depths(lines: np.ndarray, spurs: np.ndarray, width: float, inner) -> np.ndarray:
    """For each spur ``spurs[i, e, side]``: how far back along line ``i`` from its end ``e`` the
    path may leave it for a diagonal to the spur's tip when that end is joined by a turn to the
    neighbour on the other side (``side`` 0: line ``i + 1``), instead of visiting the tip and
    returning (0: no cut). A cut needs the spur tip, the line end and the turn's far end on one
    straight line (the turn then passes the end: its swath sweeps the end's disc and, within
    half a swath of the turn, the line's last piece on the turn's side); the piece's swath on the
    spur's side must lie within half a swath of the diagonal, and the diagonal inside ``inner``.
    Tried at 1/2, 3/8, 1/4 and 1/8 of a swath, every spur at once; shape (n, 2, 2)."""
    n = len(lines)
    depth = np.zeros((n, 2, 2))
    if n < 2 or spurs is None:
        return depth
    h = width / 2.0
    tol = 1e-9 * (1.0 + width)
    i, e, side = np.argwhere(~np.isnan(spurs[:, :, :, 0])).T
    j = np.where(side == 0, i + 1, i - 1)
    ok = (j >= 0) & (j < n)
    i, e, side, j = i[ok], e[ok], side[ok], j[ok]
    p, s, t = lines[i, e], spurs[i, e, side], lines[j, e]
    ln = np.hypot(*(lines[i, 1] - lines[i, 0]).T)
    ds, dt = s - p, t - p
    ls, lt = np.hypot(*ds.T), np.hypot(*dt.T)
    ok = (ls >= 1e-9 * width) & (lt >= 1e-9 * width) & (ln >= 1e-9)
    ok &= np.abs(ds[:, 0] * dt[:, 1] - ds[:, 1] * dt[:, 0]) <= 1e-6 * width * lt
    ok &= np.einsum("ki,ki->k", ds, dt) < 0
    i, e, side, j, p, s, t, ln = i[ok], e[ok], side[ok], j[ok], p[ok], s[ok], t[ok], ln[ok]
    if not len(i):
        return depth
    u = (lines[i, 1 - e] - p) / ln[:, None]
    nrm = np.column_stack([-u[:, 1], u[:, 0]])
    nrm[np.einsum("ki,ki->k", nrm, t - p) < 0] *= -1.0
    todo = np.ones(len(i), dtype=bool)
    for f in (0.5, 0.375, 0.25, 0.125):
        a = f * width
        k = np.flatnonzero(todo & (a <= 0.45 * ln))
        if not len(k):
            continue
        q = p[k] + a * u[k]
        hn = h * nrm[k]
        turn_side = np.stack([q, p[k], q + hn, p[k] + hn], axis=1)
        spur_side = np.stack([q, p[k], q - hn, p[k] - hn], axis=1)
        fits = ((point_segment_distance(turn_side, s[k, None], t[k, None]) <= h + tol).all(axis=1)
                & (point_segment_distance(spur_side, q[:, None], s[k, None]) <= h + tol).all(axis=1))
        k, q = k[fits], q[fits]
        if not len(k):
            continue
        inside = shapely.covers(inner, shapely.linestrings(np.stack([q, s[k]], axis=1)))
        k = k[inside]
        depth[i[k], e[k], side[k]] = a
        todo[k] = False
    return depth


def safe_turns(lines: np.ndarray, spurs: np.ndarray | None, region, width: float, reach_back: bool = False
               ) -> tuple[np.ndarray, np.ndarray | None]:
    """Line ends pulled back, a quarter swath at a time (for three swaths, then by 15 % of
    what is left), where the
    straight turn joining them to a neighbouring line's same end would leave ``region`` (the
    area shrunk by a tenth of the inset): in a non-convex cell a wall between two lines' ends
    (a notch, a step, a hole's corner) can stand across it. Either variant may join an end to
    either neighbour, so both gaps at each end are checked. A line pulled back to nothing is
    dropped; the spurs of a moved end are dropped, or with ``reach_back`` (the shared grid, where
    no neighbour's lines sweep what the pulled line leaves) replaced by one back along the line to
    where it ended (either side: whichever the variant leaves free)."""
    lines = lines.copy()
    start = lines.copy()
    spurs = None if spurs is None else spurs.copy()
    for rnd in range(60):
        n = len(lines)
        if n < 2:
            break
        gaps = np.array([(i, e) for i in range(n - 1) for e in (0, 1)], dtype=int)
        segs = shapely.linestrings(np.stack([lines[gaps[:, 0], gaps[:, 1]],
                                             lines[gaps[:, 0] + 1, gaps[:, 1]]], axis=1))
        bad = gaps[~shapely.covers(region, segs)]
        if not len(bad):
            break
        d = lines[:, 1] - lines[:, 0]
        length = np.hypot(d[:, 0], d[:, 1])
        u = d / np.maximum(length, 1e-12)[:, None]
        pull = np.zeros((n, 2))
        for i, e in bad:
            for j in (i, i + 1):
                pull[j, e] = width / 4.0 if rnd < 12 else max(width / 4.0, 0.15 * length[j])
        gone = pull.sum(axis=1) >= length - 1e-9
        lines[:, 0] += pull[:, 0, None] * u
        lines[:, 1] -= pull[:, 1, None] * u
        if spurs is not None:
            spurs[pull > 0] = np.nan
            spurs = spurs[~gone]
        lines, start = lines[~gone], start[~gone]
    moved = np.hypot(*(lines - start).transpose(2, 0, 1)) > 1e-9
    if reach_back and moved.any():
        spurs = np.full((len(lines), 2, 2, 2), np.nan) if spurs is None else spurs
        spurs[moved] = start[moved][:, None, :]
    return lines, spurs
