"""Dynamic area update (paper Sec. V): the occupancy grid's boundary against the mission map.

1. extract the polygonal boundary of the current SLAM grid's free space around the robot
   (contours, then Douglas-Peucker);
2. register its *observed-wall* vertices to the mission map's boundary with ICP (2D rigid,
   trimmed point-to-point, SVD);
3. split inliers / outliers by their residual, and compute
   ``E_area = |Area(V_c) - Area(V_c,inliers)|`` (outlier vertices dropped from their rings);
4. the caller re-plans when ``E_area > epsilon_th`` (default: average sweep length x coverage radius).

Frontier vertices (free next to unknown) are not evidence against the map and count as inliers.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy import ndimage
from scipy.spatial import cKDTree
from shapely.geometry import Point, Polygon

from covplan.geometry import point_segment_distance
from covplan.grid import FREE, OCCUPIED, OccupancyGrid


@dataclass
class AreaUpdate:
    e_area: float
    n_inliers: int
    n_outliers: int
    transform: tuple[float, float, float]
    rms: float
    boundary: Polygon | None
    outliers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: root of the summed squared distances of the inlier wall vertices from their centroid, m:
    #: the ICP rotation's standard error is about ``rms / spread`` rad
    spread: float = 0.0

    def as_dict(self) -> dict:
        return {
            "e_area_m2": self.e_area,
            "n_inliers": self.n_inliers,
            "n_outliers": self.n_outliers,
            "icp_dx_m": self.transform[0],
            "icp_dy_m": self.transform[1],
            "icp_dtheta_deg": math.degrees(self.transform[2]),
            "icp_rms_m": self.rms,
            "icp_spread_m": self.spread,
        }


def free_space_polygon(grid: OccupancyGrid, near: np.ndarray, tolerance: float) -> Polygon | None:
    """The free-space component of ``grid`` containing (or nearest to) ``near``, simplified."""
    import cv2

    from covplan.grid import mask_to_polygons

    free = (grid.states() == FREE).astype(np.uint8)
    # unobserved specks between far beams are not obstacles: close them before tracing
    free = cv2.morphologyEx(free, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)).astype(bool)
    labels, n = ndimage.label(free)
    if n == 0:
        return None
    ix, iy = grid.world_to_cell(near)[0]
    h, w = free.shape
    lab = labels[iy, ix] if 0 <= iy < h and 0 <= ix < w else 0
    if lab == 0:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        lab = int(np.argmax(sizes))
    min_cells = max(1, int((0.2 / grid.resolution) ** 2))  # holes under ~0.2 x 0.2 m are noise
    geom = mask_to_polygons(labels == lab, grid.origin, grid.resolution, min_cells=min_cells)
    best = reachable_component(geom, near)
    if best is None:
        return None
    out = shapely.simplify(best, tolerance, preserve_topology=True)
    return out if isinstance(out, Polygon) and out.is_valid else best


def _boundary_samples(area: Polygon, step: float) -> np.ndarray:
    """Points every ``step`` m along the rings of ``area``."""
    pts = []
    for ring in [area.exterior, *area.interiors]:
        n = max(4, int(math.ceil(ring.length / step)))
        d = np.linspace(0, ring.length, n, endpoint=False)
        pts.append(shapely.get_coordinates(shapely.line_interpolate_point(ring, d)))
    return np.vstack(pts)


_BOUNDARY_TREES: dict[tuple[int, float], tuple[Polygon, np.ndarray, cKDTree]] = {}


def _boundary_tree(area: Polygon, step: float) -> tuple[np.ndarray, cKDTree]:
    """:func:`_boundary_samples` and a k-d tree over them, kept for the last few areas: a run
    compares every map update with the same mission area."""
    key = (id(area), step)
    hit = _BOUNDARY_TREES.get(key)
    if hit is not None and hit[0] is area:
        return hit[1], hit[2]
    pts = _boundary_samples(area, step)
    if len(_BOUNDARY_TREES) >= 4:
        _BOUNDARY_TREES.pop(next(iter(_BOUNDARY_TREES)))
    _BOUNDARY_TREES[key] = (area, pts, cKDTree(pts))
    return pts, _BOUNDARY_TREES[key][2]


def icp_2d(source: np.ndarray, target_tree: cKDTree, target: np.ndarray, iterations: int = 30,
           max_correspondence: float = 0.5) -> tuple[np.ndarray, float, float, float]:
    """Rigid 2D ICP (trimmed by ``max_correspondence``): returns (residuals, dx, dy, dtheta)."""
    R = np.eye(2)
    t = np.zeros(2)
    src = source.copy()
    for _ in range(iterations):
        d, idx = target_tree.query(src)
        keep = d < max_correspondence
        if keep.sum() < 3:
            break
        a, b = src[keep], target[idx[keep]]
        ca, cb = a.mean(axis=0), b.mean(axis=0)
        H = (a - ca).T @ (b - cb)
        U, _, Vt = np.linalg.svd(H)
        dR = Vt.T @ U.T
        if np.linalg.det(dR) < 0:
            Vt[1] *= -1
            dR = Vt.T @ U.T
        dt = cb - dR @ ca
        src = src @ dR.T + dt
        R, t = dR @ R, dR @ t + dt
        if np.linalg.norm(dt) < 1e-5 and abs(math.atan2(dR[1, 0], dR[0, 0])) < 1e-6:
            break
    d, _ = target_tree.query(src)
    return d, float(t[0]), float(t[1]), math.atan2(R[1, 0], R[0, 0])


def area_error(grid: OccupancyGrid, mission_area: Polygon, robot_xy: np.ndarray, *,
               simplify_tolerance: float = 0.1, inlier_distance: float | None = None) -> AreaUpdate:
    """Compare the SLAM grid's free-space boundary with the mission map (see module doc)."""
    poly = free_space_polygon(grid, robot_xy, simplify_tolerance)
    if poly is None:
        return AreaUpdate(0.0, 0, 0, (0.0, 0.0, 0.0), 0.0, None)
    res = grid.resolution
    inlier_distance = inlier_distance if inlier_distance is not None else max(3 * res, simplify_tolerance + res)
    occ = grid.states() == OCCUPIED
    dist_occ = ndimage.distance_transform_edt(~occ) * res if occ.any() else None
    rings = [np.asarray(poly.exterior.coords)[:-1]] + [np.asarray(r.coords)[:-1] for r in poly.interiors]
    allv = np.vstack(rings)

    def near_wall(v: np.ndarray) -> np.ndarray:
        if dist_occ is None:
            return np.zeros(len(v), dtype=bool)
        c = grid.world_to_cell(v)
        ok = grid.in_grid(c)
        out = np.zeros(len(v), dtype=bool)
        out[ok] = dist_occ[c[ok, 1], c[ok, 0]] <= 2.5 * res
        return out

    walls = near_wall(allv)
    target, tree = _boundary_tree(mission_area, res / 2)
    resid = np.zeros(len(allv))
    transform = (0.0, 0.0, 0.0)
    if walls.sum() >= 3:
        r, dx, dy, dth = icp_2d(allv[walls], tree, target, max_correspondence=max(0.5, 5 * inlier_distance))
        resid[walls] = r
        transform = (dx, dy, dth)
    outlier = walls & (resid > inlier_distance)
    # area with and without the outlier vertices
    kept_rings, k = [], 0
    for ring in rings:
        mask = ~outlier[k:k + len(ring)]
        k += len(ring)
        kept_rings.append(ring[mask] if mask.sum() >= 3 else None)
    full = poly.area
    shell = kept_rings[0]
    if shell is None:
        inl_area = 0.0
    else:
        holes = [r for r in kept_rings[1:] if r is not None]
        cand = Polygon(shell, holes)
        inl_area = cand.area if cand.is_valid else cand.buffer(0).area
    good = walls & ~outlier
    rms = float(np.sqrt(np.mean(resid[good] ** 2))) if good.any() else 0.0
    spread = float(np.sqrt(np.sum((allv[good] - allv[good].mean(axis=0)) ** 2))) if good.any() else 0.0
    return AreaUpdate(abs(full - inl_area), int((~outlier).sum()), int(outlier.sum()), transform, rms, poly,
                      allv[outlier], spread)


def default_epsilon(sweep_lengths: list[float], coverage_width: float) -> float:
    """The paper's threshold: average sweep length x coverage radius."""
    if not sweep_lengths:
        return coverage_width
    return float(np.mean(sweep_lengths)) * coverage_width / 2.0


@functools.lru_cache(maxsize=8)
def _mission_regions(mission_area: Polygon, band: float):
    """(the mission map's walls grown by ``band``, a copy of the area), both prepared: built once
    per (area, band), not once per map refresh (the online loop asks several times a second);
    the caller's area itself is left unprepared."""
    walls = mission_area.boundary.buffer(band)
    inside = shapely.from_wkb(shapely.to_wkb(mission_area))
    shapely.prepare([walls, inside])
    return walls, inside


def unmapped_occupied(grid: OccupancyGrid, mission_area: Polygon | None, band: float | None = None,
                      states: np.ndarray | None = None) -> np.ndarray:
    """Occupied cells the mission map does not explain: farther than ``band`` from its walls.

    The map's own walls are planned around already (sweeps keep half a swath, transits the robot
    radius from them); what is left is what the online loop has to react to.
    """
    st = grid.states() if states is None else states
    occ = st == OCCUPIED
    if mission_area is None or not occ.any():
        return occ
    band = 3 * grid.resolution if band is None else band
    iy, ix = np.nonzero(occ)
    xs = grid.origin[0] + (ix + 0.5) * grid.resolution
    ys = grid.origin[1] + (iy + 0.5) * grid.resolution
    walls, inside = _mission_regions(mission_area, band)
    explained = shapely.contains_xy(walls, xs, ys)
    outside = ~shapely.contains_xy(inside, xs, ys)
    out = occ.copy()
    out[iy[explained | outside], ix[explained | outside]] = False
    return out


def observed_obstacles(grid: OccupancyGrid, inflate: float, mission_area: Polygon | None = None):
    """Occupied cells of the grid as polygons, inflated by ``inflate`` metres; with
    ``mission_area``, only those the map does not explain (see :func:`unmapped_occupied`)."""
    from covplan.grid import mask_to_polygons

    occ = unmapped_occupied(grid, mission_area)
    if not occ.any():
        return shapely.geometry.Polygon()
    return mask_to_polygons(occ, grid.origin, grid.resolution, min_cells=2).buffer(inflate, quad_segs=4)


def reachable_component(free, xy: np.ndarray) -> Polygon | None:
    """The polygon of ``free`` (a (multi)polygon) containing xy, or the nearest one."""
    parts = [g for g in getattr(free, "geoms", [free]) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return None
    p = Point(xy)
    for g in parts:
        if g.covers(p):
            return g
    return min(parts, key=lambda g: g.distance(p))


def remaining_area(mission_area: Polygon, grid: OccupancyGrid | None, covered, robot_xy: np.ndarray,
                   radius: float, width: float) -> list[Polygon]:
    """What is left to cover and can be reached: the mission area minus the obstacles the SLAM
    map has seen (inflated by the robot radius), the component holding the robot, minus what is
    covered; pieces narrower than half a swath are dropped. Largest first."""
    free = mission_area
    if grid is not None:
        obstacles = observed_obstacles(grid, radius)
        if not obstacles.is_empty:
            free = free.difference(obstacles)
    reach = reachable_component(free, robot_xy)
    if reach is None:
        return []
    left = reach.difference(covered.buffer(-width / 4)) if covered is not None and not covered.is_empty else reach
    left = left.buffer(-width / 4).buffer(width / 4)  # open: drop slivers along covered edges
    parts = [g for g in getattr(left, "geoms", [left]) if isinstance(g, Polygon) and g.area >= width * width]
    return sorted(parts, key=lambda g: -g.area)


def map_edges(area: Polygon, min_length: float = 0.0) -> np.ndarray:
    """Every wall of the mission map (outer ring and holes) as an (E, 4) array (ax, ay, bx, by)."""
    parts = []
    for ring in [area.exterior, *area.interiors]:
        c = np.asarray(ring.coords, dtype=float)[:, :2]
        parts.append(np.column_stack((c[:-1], c[1:])))
    edges = np.vstack(parts)
    return edges[np.hypot(edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]) > max(min_length, 1e-9)]


@dataclass
class WallFix:
    """A wall of the map seen in a scan: its unit normal (map frame, from the robot toward the
    wall) and ``offset`` = distance estimated from the pose minus distance measured by the scan
    (positive: the robot is really that much closer to the wall than its estimate says)."""

    normal: np.ndarray
    offset: float
    points: int
    rms: float


def wall_fixes(points: np.ndarray, pose: tuple[float, float, float], edges: np.ndarray, *,
               reach: float = 0.8, overhang: float = 0.5, end_margin: float = 0.1, window: float = 0.8,
               gate: float = 0.12,
               max_angle_deg: float = 8.0, min_points: int = 12, max_rms: float = 0.03) -> list[WallFix]:
    """Mapped walls near the pose, measured in a scan (robot-frame ``points``).

    For each map edge whose line passes within ``reach`` of the pose, its foot on the line at most
    ``overhang`` beyond the edge's ends (passing a corner, the wall ahead already counts): the scan
    points within ``gate`` of where the wall should be, on the edge at least ``end_margin`` from its
    ends (not the crossing wall at a corner) and within ``window`` of the foot along it, get a
    total-least-squares line. Its distance from the robot
    does not depend on the heading estimate (the scan rotates about the robot), so comparing it
    with the estimated distance measures the position error across the wall. Lines off the
    expected direction by more than ``max_angle_deg``, with too few points or a residual above
    ``max_rms`` (a corner, an unmapped object against the wall) are not used.
    """
    if not len(edges) or len(points) < min_points:
        return []
    x, y, th = pose
    here = np.array([x, y])
    a, b = edges[:, :2], edges[:, 2:]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    t = np.einsum("ij,ij->i", here - a, u)
    foot = a + t[:, None] * u
    dist = np.linalg.norm(foot - here, axis=1)
    near = (dist < reach) & (dist > 1e-6) & (t >= -overhang) & (t <= length + overhang)
    if not near.any():
        return []
    c, s = math.cos(th), math.sin(th)
    world = here + points @ np.array([[c, s], [-s, c]])
    out: list[WallFix] = []
    for k in np.nonzero(near)[0]:
        n = (foot[k] - here) / dist[k]
        across = (world - here) @ n
        along = (world - foot[k]) @ u[k]
        on_edge = (along > end_margin - t[k]) & (along < length[k] - t[k] - end_margin)
        sel = (np.abs(across - dist[k]) < gate) & (np.abs(along) < window) & on_edge
        if sel.sum() < min_points:
            continue
        q = world[sel]
        centre = q.mean(axis=0)
        _, sv, vt = np.linalg.svd(q - centre, full_matrices=False)
        direction = vt[0]
        if abs(float(direction @ u[k])) < math.cos(math.radians(max_angle_deg)):
            continue
        rms = float(sv[1] / math.sqrt(len(q)))
        if rms > max_rms:
            continue
        normal = np.array([-direction[1], direction[0]])
        measured = abs(float((centre - here) @ normal))
        out.append(WallFix(n, float(dist[k] - measured), int(sel.sum()), rms))
    return out


def distance_to_edges(edges: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each of ``points`` (n, 2) to the nearest of ``edges`` (E, 4), metres."""
    p = np.asarray(points, float).reshape(-1, 1, 2)
    return point_segment_distance(p, edges[None, :, :2], edges[None, :, 2:]).min(axis=1)


def cell_runs_polygon(mask: np.ndarray, origin: tuple[float, float], resolution: float):
    """The True cells of ``mask`` (row 0 = lowest y) as a (Multi)Polygon with exactly the cells'
    edges: every run of True cells in a row is a box and the boxes are merged by a coverage union
    (they never overlap). Nothing is simplified or dropped: a single occupied cell stays a hole."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return Polygon()
    pad = np.zeros((m.shape[0], m.shape[1] + 2), dtype=np.int8)
    pad[:, 1:-1] = m
    d = np.diff(pad, axis=1)
    rs, cs = np.nonzero(d == 1)
    re, ce = np.nonzero(d == -1)  # both in row-major order: the k-th start pairs with the k-th end
    x0, y0 = origin
    boxes = shapely.box(x0 + cs * resolution, y0 + rs * resolution,
                        x0 + ce * resolution, y0 + (rs + 1) * resolution)
    out = shapely.union_all(boxes, grid_size=resolution / 64)
    return shapely.simplify(out, 0.0)  # collinear vertices of merged boxes


def exact_free_space(grid: OccupancyGrid, near: np.ndarray | None = None,
                     route: np.ndarray | None = None) -> Polygon:
    """The free cells of ``grid`` as an exact polygon (see :func:`cell_runs_polygon`): occupied
    and unknown cells are solid, as the planner treats them by default. With ``near``, only the
    4-connected piece holding it (or the nearest piece): a world a simulator can be put in. With
    ``route`` ((n, 2) points, a plan's path), the piece holding most of them: a default start on
    a wall vertex can lie in a hairline of cells that touch the room at a corner only."""
    free = grid.states() == FREE
    if near is not None:
        labels, n = ndimage.label(free)
        if n == 0:
            return Polygon()
        ix, iy = grid.world_to_cell(np.asarray(near, float))[0]
        h, w = free.shape
        lab = int(labels[iy, ix]) if 0 <= iy < h and 0 <= ix < w else 0
        if route is not None and len(route):
            cells = grid.world_to_cell(route)
            ok = grid.in_grid(cells)
            held = np.bincount(labels[cells[ok, 1], cells[ok, 0]], minlength=n + 1)
            held[0] = 0
            if held.max() > 0:
                lab = int(np.argmax(held))
        if lab == 0:
            # the piece nearest to ``near``: the free cell nearest to it
            fy, fx = np.nonzero(free)
            k = int(np.argmin((fx - ix) ** 2 + (fy - iy) ** 2))
            lab = int(labels[fy[k], fx[k]])
        free = labels == lab
    geom = cell_runs_polygon(free, grid.origin, grid.resolution)
    if near is not None and not isinstance(geom, Polygon):
        geom = reachable_component(geom, np.asarray(near, float)) or geom
    return geom


def keep_off_walls(points: np.ndarray, edges: np.ndarray, clearance: float, max_shift: float,
                   tree=None) -> np.ndarray:
    """``points`` (n, 2), each one nearer than ``clearance`` to an edge moved straight away from
    its nearest edge until it is ``clearance`` off (a few rounds, for corners). A point that would
    have to move more than ``max_shift`` stays where it is: it lies in a passage too narrow for
    the clearance (or inside a wall), which is the guard's business, not a nudge's.

    ``tree``: a shapely STRtree over the edges as line strings, when the caller has one.
    """
    import shapely

    from covplan.geometry import project_onto_segments

    p0 = np.asarray(points, float).reshape(-1, 2)
    if not len(p0) or not len(edges):
        return p0.copy()
    if tree is None:
        tree = shapely.STRtree(shapely.linestrings(edges.reshape(-1, 2, 2)))
    p = p0.copy()
    for _ in range(4):
        idx, dist = tree.query_nearest(shapely.points(p), return_distance=True, all_matches=False)
        k = np.empty(len(p), dtype=int)
        k[idx[0]] = idx[1]
        d = np.empty(len(p))
        d[idx[0]] = dist
        near = (d < clearance - 1e-6) & (d > 1e-9)
        if not near.any():
            break
        _, q = project_onto_segments(p[near], edges[k[near], :2], edges[k[near], 2:])
        away = (p[near] - q) / d[near, None]
        p[near] += away * (clearance - d[near])[:, None]
    moved = np.linalg.norm(p - p0, axis=1)
    p[moved > max_shift] = p0[moved > max_shift]
    return p
