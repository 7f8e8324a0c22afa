"""Scan matching for pose graphs: point-to-line ICP and a correlative branch-and-bound search.

* :func:`scan_points` / :func:`scan_normals`: a scan's returns in the robot frame and, per return,
  the unit normal of the surface it lies on (a principal-axis fit over its neighbours along the
  scan, pointing back at the sensor; NaN where the neighbours do not form a surface).
* :class:`PointMap` holds points and normals of several scans in the world and a k-d tree over
  them (exact nearest points: a nearest-cell lookup biased the heading). :func:`icp` aligns a scan to it point-to-line (Censi's PL-ICP objective, Huber-weighted,
  shrinking correspondence gates); a return is paired only with a map point whose surface faces
  the same way, so the two faces of a thin wall are never confused. It returns the pose, the
  Gauss-Newton Hessian of the final fit (the match's information: large across walls, small along
  a corridor) and the share of returns that found a partner.
* :class:`CorrelativeMatcher` rasterises a point map into a likelihood grid (Gaussian of the
  distance to the nearest point) and finds the best pose on a lattice of headings and cells in a
  search window by branch and bound (Olson's multi-resolution matching as Cartographer does it):
  a coarse level, whose cells hold the maximum of the fine cells they cover, bounds the score of
  every fine pose below it, so coarse poses are expanded best first and the search stops when no
  bound beats the best fine score. It also reports the best score of a pose far from the winner,
  which tells a unique match from an aliased one (a corridor of identical doors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.linalg
from scipy.spatial import cKDTree

from covplan.types import Scan


def scan_points(scan: Scan, max_range: float, min_range: float = 0.05) -> np.ndarray:
    """Returns closer than ``max_range`` as (n, 2) robot-frame points, in beam order."""
    a = np.asarray(scan.angles, dtype=float)
    r = np.asarray(scan.ranges, dtype=float)
    ok = np.isfinite(r) & (r > min_range) & (r < min(max_range, scan.max_range))
    return np.column_stack((r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])))


def scan_normals(pts: np.ndarray, k: int = 3, max_gap: float = 0.25, max_flatness: float = 0.3) -> np.ndarray:
    """(n, 2) unit normals of ordered scan points, facing the sensor at the origin; NaN where fewer
    than three neighbours within ``k`` beams lie within ``max_gap`` (or four beam spacings at their
    range, if more; times the number of beams between them) or
    the neighbourhood is not flat (minor/major spread above ``max_flatness``)."""
    n = len(pts)
    out = np.full((n, 2), np.nan)
    if n < 3:
        return out
    # neighbours a beam apart lie r * dalpha apart on a wall facing the sensor, and several times
    # that on one seen at a slant: the gap allowed grows with the range (sparse scans still fit)
    rng = np.hypot(pts[:, 0], pts[:, 1])
    dalpha = float(np.median(np.abs(np.diff(np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))))))
    gap = np.maximum(max_gap, 4.0 * rng * dalpha)
    sx = np.zeros(n)
    sy = np.zeros(n)
    sxx = np.zeros(n)
    syy = np.zeros(n)
    sxy = np.zeros(n)
    cnt = np.zeros(n)
    for o in range(-k, k + 1):  # 2k + 1 shifts
        lo, hi = max(0, -o), min(n, n - o)
        idx = np.arange(lo, hi)
        q = pts[idx + o]
        near = np.hypot(*(q - pts[idx]).T) <= gap[idx] * max(1, abs(o))
        w = near.astype(float)
        sx[idx] += w * q[:, 0]
        sy[idx] += w * q[:, 1]
        sxx[idx] += w * q[:, 0] ** 2
        syy[idx] += w * q[:, 1] ** 2
        sxy[idx] += w * q[:, 0] * q[:, 1]
        cnt[idx] += w
    ok = cnt >= 3
    c = np.maximum(cnt, 1)
    mx, my = sx / c, sy / c
    cxx, cyy, cxy = sxx / c - mx * mx, syy / c - my * my, sxy / c - mx * my
    tr = cxx + cyy
    det = cxx * cyy - cxy * cxy
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
    lmax, lmin = tr / 2 + disc, tr / 2 - disc
    ok &= lmin <= (max_flatness**2) * np.maximum(lmax, 1e-12)
    # normal: eigenvector of the smaller eigenvalue
    nx, ny = cxy, lmin - cxx
    alt = np.abs(cxy) < 1e-12
    nx = np.where(alt, np.where(cxx < cyy, 1.0, 0.0), nx)
    ny = np.where(alt, np.where(cxx < cyy, 0.0, 1.0), ny)
    norm = np.hypot(nx, ny)
    ok &= norm > 1e-12
    nx, ny = nx / np.maximum(norm, 1e-12), ny / np.maximum(norm, 1e-12)
    flip = nx * pts[:, 0] + ny * pts[:, 1] > 0  # face the sensor
    nx, ny = np.where(flip, -nx, nx), np.where(flip, -ny, ny)
    out[ok, 0], out[ok, 1] = nx[ok], ny[ok]
    return out


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])  # right-multiplying row vectors rotates them by theta


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Robot-frame points (n, 2) to the world at ``pose``."""
    return points @ _rot(pose[2]) + pose[:2]


def rotate(vectors: np.ndarray, theta: float) -> np.ndarray:
    return vectors @ _rot(theta)


class PointMap:
    """World-frame points with normals (rows with a NaN normal are dropped) and a k-d tree over
    them: :meth:`nearest` returns the exact nearest point.

    Exactness matters for the heading. A nearest-cell lookup (one point kept per 5 cm cell, the
    last one written) hands ICP a partner up to a cell away along the wall, in an order fixed by
    the scans (newest scan, last beam); the partner's normal, fitted to a few noisy returns, then
    turns that along-wall offset into a residual whose lever arm is one-sided, and every match came
    out rotated the same way: +0.013 deg per match against ten scans at their true poses on the
    60 x 40 m floor, 0.0005 deg with the exact nearest point (docs/results.md, session 10)."""

    def __init__(self, points: np.ndarray, normals: np.ndarray) -> None:
        ok = np.isfinite(normals[:, 0])
        self.points = np.ascontiguousarray(points[ok])
        self.normals = np.ascontiguousarray(normals[ok])
        self.empty = len(self.points) == 0
        if not self.empty:
            self.tree = cKDTree(self.points, balanced_tree=False, compact_nodes=False)

    def nearest(self, pw: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
        """(index of the map point nearest each world point, found within ``gate``)."""
        if self.empty:
            return np.zeros(len(pw), dtype=np.int64), np.zeros(len(pw), dtype=bool)
        d, j = self.tree.query(pw, distance_upper_bound=gate)
        found = np.isfinite(d)
        return np.where(found, j, 0), found

    @classmethod
    def from_scans(cls, scans: list[tuple[np.ndarray, np.ndarray]], poses: np.ndarray) -> PointMap:
        """``scans``: (robot-frame points, normals) per scan; ``poses``: their world poses."""
        pts = [transform(p, x) for (p, _), x in zip(scans, poses, strict=True)]
        nrm = [rotate(n, x[2]) for (_, n), x in zip(scans, poses, strict=True)]
        if not pts:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)))
        return cls(np.vstack(pts), np.vstack(nrm))


@dataclass
class IcpResult:
    pose: np.ndarray
    hessian: np.ndarray  #: J'J of the final fit, world-frame (x, y, theta) perturbations, per m^2
    inliers: float  #: share of the scan's returns paired within the final gate
    rms: float  #: point-to-line RMS of the pairs, m
    pairs: int
    prior_info: np.ndarray | None = None  #: the part of the prior's information the fit weighed


def icp(points: np.ndarray, normals: np.ndarray, target: PointMap, x0: np.ndarray,
        gates: tuple[float, ...] = (0.5, 0.25, 0.1), iterations: int = 24, huber: float = 0.03,
        damping: float = 1e-3, prior: np.ndarray | None = None, prior_info: np.ndarray | None = None,
        prior_weak: float = math.inf) -> IcpResult:
    """Point-to-line ICP of robot-frame ``points`` (with ``normals``, NaN allowed) to ``target``
    from pose ``x0``; each gate (pair distance, m) is iterated to convergence before the next.

    With ``prior`` (a pose) and ``prior_info`` (3 x 3, world-frame, in the units of the pairs'
    summed squared residuals: an information matrix times the variance of one pair) the fit also
    pays ``(x - prior)' P (x - prior) / 2``, as Cartographer's Ceres scan matcher does with its
    translation and rotation weights: where the scan does not tell (along a featureless corridor
    the cost is flat, and Gauss-Newton steps there follow the noise) the pose stays at the prior.
    ``P`` is ``prior_info`` restricted to the directions in which the pairs' information is below
    ``prior_weak`` times the prior's (generalised eigenvectors of the two, so the split does not
    depend on units): a biased prior (odometry turning a little every metre) then does not leak
    into what the scan measures well. The returned Hessian is the scan's alone; ``prior_info`` of
    the result is the ``P`` of the final fit."""
    x = np.asarray(x0, dtype=float).copy()
    if target.empty or len(points) < 5:
        return IcpResult(x, np.zeros((3, 3)), 0.0, math.inf, 0)
    has_n = np.isfinite(normals[:, 0])
    normals = np.where(has_n[:, None], normals, 0.0)
    stage = 0
    H = np.zeros((3, 3))
    sel = np.zeros(0, dtype=bool)
    res = np.zeros(0)
    per_stage = max(3, iterations // len(gates))
    for stage, gate in enumerate(gates):  # noqa: B007
        for _ in range(per_stage):
            pw = transform(points, x)
            jj, found = target.nearest(pw, gate)
            q, nq = target.points[jj], target.normals[jj]
            # same-facing surfaces only (where the scan point has its own normal)
            nw = rotate(normals, x[2])
            facing = np.where(has_n, (nw * nq).sum(1) > 0.3, True)
            sel = found & facing
            if sel.sum() < 5:
                return IcpResult(x, np.zeros((3, 3)), 0.0, math.inf, int(sel.sum()))
            d = pw[sel] - q[sel]
            n_ = nq[sel]
            res = (d * n_).sum(1)
            rx, ry = pw[sel, 0] - x[0], pw[sel, 1] - x[1]
            J = np.column_stack((n_[:, 0], n_[:, 1], n_[:, 0] * -ry + n_[:, 1] * rx))
            a = np.abs(res)
            w = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
            H = (J * w[:, None]).T @ J
            g = (J * w[:, None]).T @ res
            if prior_info is not None:
                P = weak_part(prior_info, H, prior_weak)
                e = x - prior
                e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
                H = H + P
                g = g + P @ e
            dx = -np.linalg.solve(H + damping * np.diag(np.maximum(np.diag(H), 1e-6)) + 1e-9 * np.eye(3), g)
            x = x + dx
            if abs(dx[0]) + abs(dx[1]) < 1e-5 and abs(dx[2]) < 1e-6:
                break
    # the Hessian at the final pose, unweighted (the information of the fit)
    pw = transform(points, x)
    jj, found = target.nearest(pw, gates[-1])
    nq = target.normals[jj]
    nw = rotate(normals, x[2])
    sel = found & np.where(has_n, (nw * nq).sum(1) > 0.3, True)
    if sel.sum() < 5:
        return IcpResult(x, np.zeros((3, 3)), 0.0, math.inf, int(sel.sum()))
    n_ = nq[sel]
    res = ((pw[sel] - target.points[jj[sel]]) * n_).sum(1)
    rx, ry = pw[sel, 0] - x[0], pw[sel, 1] - x[1]
    J = np.column_stack((n_[:, 0], n_[:, 1], n_[:, 0] * -ry + n_[:, 1] * rx))
    H = J.T @ J
    P = weak_part(prior_info, H, prior_weak) if prior_info is not None else None
    return IcpResult(x, H, float(sel.mean()), float(np.sqrt(np.mean(res**2))), int(sel.sum()), P)


def weak_part(info: np.ndarray, H: np.ndarray, ratio: float) -> np.ndarray:
    """``info`` restricted to the directions in which ``H`` is below ``ratio`` times it: with the
    generalised eigenvectors ``H v = l info v`` (``v' info v = 1``), ``info V_w V_w' info`` over
    those with ``l < ratio`` (all of ``info`` for an infinite ratio)."""
    if not math.isfinite(ratio):
        return info
    lam, v = scipy.linalg.eigh(H, info)
    w = v[:, lam < ratio]
    return info @ w @ w.T @ info


@dataclass
class SearchResult:
    pose: np.ndarray  #: the best lattice pose
    score: float  #: its mean likelihood over the scan's returns (0..1)
    runner_up: float  #: the best score of a pose more than the ambiguity distance from it
    evaluated: int


class CorrelativeMatcher:
    """A likelihood grid over a point map, for :meth:`search` (branch and bound)."""

    def __init__(self, points: np.ndarray, resolution: float = 0.05, smear: float = 0.05,
                 margin: float = 2.0, branch: int = 4) -> None:
        self.res = float(resolution)
        self.branch = int(branch)
        lo = points.min(axis=0) - margin
        hi = points.max(axis=0) + margin
        self.origin = lo
        w, h = (np.ceil((hi - lo) / self.res).astype(int) + 1).tolist()
        occ = np.ones((h, w), dtype=np.uint8)
        c = np.floor((points - lo) / self.res).astype(int)
        occ[c[:, 1], c[:, 0]] = 0
        dist = cv2.distanceTransform(occ, cv2.DIST_L2, 5) * self.res
        self.fine = np.exp(-(dist**2) / (2 * smear * smear)).astype(np.float32)
        # coarse[y, x] = max of fine[y : y + b, x : x + b]: an upper bound for every pose whose
        # offset lies in that block (a square kernel anchored at its corner)
        b = self.branch
        padded = cv2.copyMakeBorder(self.fine, 0, b, 0, b, cv2.BORDER_CONSTANT, value=0)
        self.coarse = cv2.dilate(padded, np.ones((b, b), np.uint8), anchor=(0, 0))[:h, :w]
        self.h, self.w = h, w

    def score(self, points: np.ndarray, pose: np.ndarray) -> float:
        """Mean fine likelihood of robot-frame ``points`` at ``pose`` (0 outside the grid)."""
        if not len(points):
            return 0.0
        c = np.floor((transform(points, pose) - self.origin) / self.res).astype(int)
        ok = (c[:, 0] >= 0) & (c[:, 0] < self.w) & (c[:, 1] >= 0) & (c[:, 1] < self.h)
        return float(self.fine[c[ok, 1], c[ok, 0]].sum() / len(points))

    def search(self, points: np.ndarray, x0: np.ndarray, linear_window: float, angular_window: float,
               angular_step: float, ambiguity_distance: float = 0.5, ambiguity_angle: float = 0.2,
               ambiguity_ratio: float = 0.8, min_score: float = 0.0) -> SearchResult:
        """The best pose within +-``linear_window`` (m) and +-``angular_window`` (rad) of ``x0``
        on a lattice of grid cells and ``angular_step`` headings. Every coarse pose whose bound
        reaches ``ambiguity_ratio`` x the best score is expanded, so ``runner_up`` (the best pose
        farther than ``ambiguity_distance`` or ``ambiguity_angle`` from the winner) is exact
        wherever it matters, at the cost of expanding more than the optimum alone needs."""
        b, res = self.branch, self.res
        n_lin = int(math.ceil(linear_window / res))
        n_lin = int(math.ceil(n_lin / b)) * b
        n_ang = int(math.ceil(angular_window / angular_step))
        thetas = x0[2] + angular_step * np.arange(-n_ang, n_ang + 1)
        m = len(points)
        if m == 0:
            return SearchResult(x0.copy(), 0.0, 0.0, 0)
        cx, cy = _rotated_cells(points, x0, thetas, self.origin, res)  # (A, m)
        offs_coarse = np.arange(-n_lin, n_lin, b)
        # pad both grids by 2P zero cells (P beyond the window) and clip the points' cells to P
        # cells outside the grid: a clipped point stays in the zeros at any offset, so a lookup
        # needs no bounds test, one flat gather per pose
        pad = n_lin + b + 1
        wp = self.w + 4 * pad
        cx = np.clip(cx, -pad, self.w + pad - 1) + 2 * pad
        cy = np.clip(cy, -pad, self.h + pad - 1) + 2 * pad
        flat_pts = cy * wp + cx  # (A, m)
        grids = {}
        for name, g in (("coarse", self.coarse), ("fine", self.fine)):
            grids[name] = np.pad(g, 2 * pad).reshape(-1)

        def scores(grid: np.ndarray, a: np.ndarray, ox: np.ndarray, oy: np.ndarray) -> np.ndarray:
            """Mean over points of ``grid`` at the cells of headings ``a`` shifted by (ox, oy)."""
            return grid[flat_pts[a] + (oy * wp + ox)[:, None]].sum(1) / m

        ca, cox, coy = _coarse_poses(len(thetas), offs_coarse)
        ub = np.empty(len(ca))
        chunk = 4096
        for k in range(0, len(ca), chunk):  # bounded memory
            ub[k : k + chunk] = scores(grids["coarse"], ca[k : k + chunk], cox[k : k + chunk], coy[k : k + chunk])
        order = np.argsort(-ub)
        sub = np.arange(b)
        fx, fy = np.meshgrid(sub, sub)
        fx, fy = fx.reshape(-1), fy.reshape(-1)
        best = -1.0
        best_pose = (0, 0, 0)
        found: list[tuple[float, int, int, int]] = []  # best fine pose of every expanded coarse one
        evaluated = len(ca)
        for o in order:  # best bound first
            # every coarse pose that might hold a fine pose above ``ratio`` x best is expanded, so
            # the runner-up is exact down to that ratio
            if ub[o] < max(best * ambiguity_ratio, min_score):
                break
            a = np.full(b * b, ca[o])
            ox, oy = cox[o] + fx, coy[o] + fy
            sc = scores(grids["fine"], a, ox, oy)
            evaluated += len(sc)
            k = int(np.argmax(sc))
            found.append((float(sc[k]), int(ca[o]), int(ox[k]), int(oy[k])))
            if sc[k] > best:
                best = float(sc[k])
                best_pose = (int(ca[o]), int(ox[k]), int(oy[k]))
        runner = _runner_up(found, best_pose, thetas, res, ambiguity_distance, ambiguity_angle)
        a, ox, oy = best_pose
        pose = np.array([x0[0] + ox * res, x0[1] + oy * res, thetas[a]])
        return SearchResult(pose, max(best, 0.0), runner, evaluated)


def _rotated_cells(points: np.ndarray, x0: np.ndarray, thetas: np.ndarray, origin: np.ndarray,
                   res: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, m) grid cells (x, y) of robot-frame ``points`` rotated by each heading of ``thetas``,
    with the robot at ``x0``'s cell corner (the sub-cell remainder kept in the points)."""
    base = np.floor((x0[:2] - origin) / res).astype(int)
    frac = (x0[:2] - origin) / res - base
    cx = []
    cy = []
    for th in thetas:  # one per heading
        c, s = math.cos(th), math.sin(th)
        px = (c * points[:, 0] - s * points[:, 1]) / res + frac[0]
        py = (s * points[:, 0] + c * points[:, 1]) / res + frac[1]
        cx.append(np.floor(px).astype(np.int64) + base[0])
        cy.append(np.floor(py).astype(np.int64) + base[1])
    return np.array(cx), np.array(cy)


def _coarse_poses(n_headings: int, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(heading index, x offset, y offset) of every coarse pose: each heading x each offset pair."""
    gx, gy = np.meshgrid(offsets, offsets)
    gx, gy = gx.reshape(-1), gy.reshape(-1)
    return np.repeat(np.arange(n_headings), len(gx)), np.tile(gx, n_headings), np.tile(gy, n_headings)


def _runner_up(found: list[tuple[float, int, int, int]], best: tuple[int, int, int], thetas: np.ndarray,
               res: float, distance: float, angle: float) -> float:
    """The best score of the expanded poses ``found`` farther than ``distance`` (m) or ``angle``
    (rad) from the ``best`` pose (heading index, x and y offsets in cells); 0 where none is."""
    runner = 0.0
    ba, bx, by = best
    for s_, a_, x_, y_ in found:
        far = math.hypot((x_ - bx) * res, (y_ - by) * res) > distance
        far = far or abs(thetas[a_] - thetas[ba]) > angle
        if far and s_ > runner:
            runner = s_
    return runner
