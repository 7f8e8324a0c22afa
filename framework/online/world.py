"""The world and the map of an online run: the true world for simulators, the mission map as the
robot knows it (its free space, walls and the small obstacles the plan leaves out), the free space
the robot can reach, and the ground-truth measures of a driven path. Pure functions of geometry,
plus :class:`KnownMap`, the mission map prepared once per run."""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import Polygon

from covplan.geometry import nearest_inside
from covplan.mission import Mission
from covplan.types import Plan, Pose2D


def start_pose(plan: Plan, clearance: float = 0.0) -> Pose2D:
    """The plan's start point, heading toward the first path point that differs from it. With
    ``clearance``, a start nearer than that to the area's walls as given (a default start is a
    boundary vertex) is moved to the nearest point that far inside: a robot is not put down
    touching a wall."""
    path = plan.path
    p0 = np.asarray(plan.start, dtype=float)
    if clearance > 0:
        from shapely.geometry import Point

        area = plan.covered_area  # the walls as given: the simplified ones can lie beyond them
        if area.exterior.distance(Point(p0)) < clearance or any(
                h.distance(Point(p0)) < clearance for h in area.interiors):
            inner = area.buffer(-clearance)
            if not inner.is_empty:
                p0 = nearest_inside(inner, p0, inset=1e-3)
    for q in path[1:]:
        d = q - p0
        if math.hypot(d[0], d[1]) > 1e-6:
            return Pose2D(float(p0[0]), float(p0[1]), math.atan2(d[1], d[0]))
    return Pose2D(float(p0[0]), float(p0[1]), 0.0)


def mission_map(mission: Mission, plan: Plan):
    """The free space of the mission's map as the robot would know it: a map_server area's free
    cells exactly (see :func:`mission_world`), else the area as given (Douglas-Peucker's chords
    across its dents add area the plan's outline has and the walls have not)."""
    spec = mission.area
    if spec.file is not None and Path(spec.file).suffix.lower() in (".yaml", ".yml"):
        from covplan.area_update import exact_free_space
        from covplan.grid import OccupancyGrid

        free = exact_free_space(OccupancyGrid.load_ros(mission.resolve_path(spec.file)),
                                near=np.asarray(plan.start, dtype=float), route=plan.path)
        if isinstance(free, Polygon) and not free.is_empty:
            return free
    return plan.covered_area


def map_specks(area: Polygon, free) -> Polygon:
    """The obstacles of the exact map that the plan's area leaves out and that stand free inside
    it (noise cells, a table leg): islands of ``area`` less ``free`` that touch no wall of the
    area. Re-plans keep clear of them; the slivers where the simplified outline and the cells
    differ along the walls are not among them."""
    from shapely.geometry import MultiPolygon

    if free is area or free.equals(area):
        return Polygon()
    diff = area.difference(free)
    parts = [g for g in getattr(diff, "geoms", [diff]) if isinstance(g, Polygon) and g.area > 0]
    walls = area.boundary
    islands = [g for g in parts if not g.buffer(1e-6).intersects(walls)]
    return MultiPolygon(islands) if islands else Polygon()


def reachable_component_of(geom, xy: np.ndarray):
    """The polygon of ``geom`` holding ``xy`` (or the nearest), None for an empty one."""
    from covplan.area_update import reachable_component

    return reachable_component(geom, xy)


def map_intrusions(area: Polygon, free, min_depth: float = 0.03):
    """Where the exact map's walls stand inside the plan's (simplified) area by more than
    ``min_depth``: the parts of ``area`` less ``free`` that survive an opening by half that.
    Re-plans and detours keep their clearance from these too, as the guard does."""
    if free is area or free.equals(area):
        return Polygon()
    diff = area.difference(free)
    return diff.buffer(-min_depth / 2, join_style="mitre").buffer(min_depth / 2, join_style="mitre")


def mission_world(mission: Mission, plan: Plan):
    """The true world for simulators: ``robot.world``, else the mission's area.

    A map_server map (either of them a ``.yaml`` file) gives its free cells exactly
    (:func:`covplan.area_update.exact_free_space`: occupied and unknown cells solid, every speck
    kept, the piece holding the start), not the simplified polygon the planner extracts from it,
    which drops small obstacles a real robot would hit. Other specs are taken as given, not simplified.
    """
    spec = mission.robot.world if mission.robot.world is not None else mission.area
    if spec.file is not None and Path(spec.file).suffix.lower() in (".yaml", ".yml"):
        import shapely

        from covplan.area_update import exact_free_space
        from covplan.grid import load_map, read_map_yaml

        meta = read_map_yaml(mission.resolve_path(spec.file))
        pivot = np.asarray(meta.origin, dtype=float)
        c, s = math.cos(meta.yaw), math.sin(meta.yaw)

        def to_plan(xy: np.ndarray) -> np.ndarray:  # the map's own axes -> planning metres
            world = (xy - pivot) @ np.array([[c, s], [-s, c]]) + pivot
            return plan.frame.from_output(world)

        def from_plan(xy: np.ndarray) -> np.ndarray:
            return (plan.frame.to_output(xy) - pivot) @ np.array([[c, -s], [s, c]]) + pivot

        near = from_plan(np.asarray(plan.start, dtype=float).reshape(1, 2))[0]
        route = from_plan(plan.path) if len(plan.path) else None
        return shapely.transform(exact_free_space(load_map(meta), near=near, route=route), to_plan)
    if mission.robot.world is None:
        return plan.covered_area
    from covplan.area import prepare_area

    return prepare_area(mission.robot.world, mission.base_dir, frame=plan.frame).raw_local


def shapely_point(p: np.ndarray):
    from shapely.geometry import Point

    return Point(float(p[0]), float(p[1]))


def shapely_line(a: np.ndarray, b: np.ndarray):
    from shapely.geometry import LineString

    return LineString([a, b])


def union_reach(area: Polygon, grid, margin: float, here: np.ndarray, radius: float | None = None,
                 mapped=None, specks=None, speck_margin: float | None = None):
    """The free space the robot can reach: the mission area less the obstacles the map does not
    know (``margin`` kept from them) and less ``specks`` (the map's own small obstacles the area
    leaves out, kept ``speck_margin`` from: default ``margin``; a mapped speck is where the map
    says, an unmapped obstacle seen from one side may be thicker), the piece holding the robot.

    Unmapped obstacles (occupied cells not explained by ``mapped``, default the area) are first
    grown by the band that hides the map's own walls as well, so that a closed door (an obstacle
    between two mapped walls) really closes its gap; the free space is then grown back by that
    band, which leaves ``margin`` around the obstacles.
    """
    from covplan.area_update import observed_obstacles, reachable_component

    if grid is None and (specks is None or specks.is_empty):
        return area
    band = 3 * grid.resolution if grid is not None else 0.0
    near = Polygon()
    if grid is not None:
        near = observed_obstacles(grid, margin, area if mapped is None else mapped)
    if near.is_empty and (specks is None or specks.is_empty):
        return area
    keep_off = near
    if specks is not None and not specks.is_empty:
        sm = margin if speck_margin is None else speck_margin
        grown = specks.buffer(sm, quad_segs=2) if sm > 0 else specks
        keep_off = grown if near.is_empty else near.union(grown)
    # the band hides an obstacle's cells next to a mapped wall: grown by it there only, the
    # obstacle closes its gap to the wall; in the open it keeps just ``margin``
    closing = near.buffer(band, quad_segs=2).intersection(area.boundary.buffer(2 * band + margin, quad_segs=2)) \
        if not near.is_empty else Polygon()
    free = area.difference(keep_off.union(closing) if not closing.is_empty else keep_off)
    piece = reachable_component(free, here)
    if piece is None:
        return area
    grown = piece.buffer(band, join_style="mitre").intersection(area).difference(keep_off) if band > 0 else piece
    grown = reachable_component(grown, here) or piece
    # open by the robot radius: spikes into a doorway the obstacle half closes, narrower than the
    # robot, are no free space to plan in (they made the re-planned cells slivers swept diagonally)
    r = 0.17 if radius is None else radius
    opened = grown.buffer(-r, join_style="mitre").buffer(r, join_style="mitre").intersection(grown)
    return (reachable_component(opened, here) or grown) if not opened.is_empty else grown


def coverable_area(world, start: np.ndarray, radius: float, width: float):
    """What a robot of ``radius`` with a ``width`` swath can cover from ``start``: the positions
    its centre can reach (the world shrunk by the radius, the piece holding the start, or the
    nearest one) grown by half the swath, within the world. The honest denominator of a true
    coverage ratio on a floor with passages narrower than the robot."""
    from covplan.area_update import reachable_component

    centres = world.buffer(-radius, quad_segs=4)
    piece = reachable_component(centres, start) if not centres.is_empty else None
    if piece is None:
        return None
    return piece.buffer(width / 2, quad_segs=4).intersection(world)


def footprint_contacts(world, xy: np.ndarray, radius: float) -> dict[str, Any]:
    """Ground-truth safety of a driven path: ``true_pose_in_obstacle`` counts the poses whose
    centre lies outside the free space, ``min_wall_clearance_m`` is the least distance between
    the footprint (a disc of ``radius``) and an edge of the world (negative: overlapping it)."""
    import shapely

    if world is None or world.is_empty or not len(xy):
        return {}
    pts = shapely.points(xy)
    inside = shapely.covers(world, pts)
    rings = [r for g in getattr(world, "geoms", [world]) for r in (g.exterior, *g.interiors)]
    segs = []
    for r in rings:
        c = np.asarray(r.coords)[:, :2]
        segs.append(np.column_stack((c[:-1], c[1:])))
    e = np.vstack(segs)
    tree = shapely.STRtree(shapely.linestrings(e.reshape(-1, 2, 2)))
    idx, dist = tree.query_nearest(pts, return_distance=True, all_matches=False)
    d = np.full(len(xy), np.inf)
    d[idx[0]] = dist
    clearance = np.where(inside, d, -d) - radius
    return {"true_pose_in_obstacle": int((~inside).sum()), "min_wall_clearance_m": float(clearance.min())}


class KnownMap:
    """The mission map as the robot knows it, prepared once per run: its free space (a map_server
    area's exact cells, see :func:`mission_map`), the long walls the wall reference measures
    against, every wall edge (the guard and the route's clearance), the small obstacles and the
    wall intrusions the plan's simplified area leaves out."""

    def __init__(self, mission: Mission, plan: Plan, start: Pose2D) -> None:
        from covplan.area_update import map_edges

        self.area = plan.area
        # the map as it is: a map_server area's exact cell edges (the plan's polygon is simplified
        # and drops small obstacles, so a wall can stand a tenth of a metre inside it)
        self.free = mission_map(mission, plan)
        walls = map_edges(self.free, min_length=0.6)
        self.walls = walls if len(walls) else map_edges(plan.area, min_length=0.6)
        self.all_walls = map_edges(self.free)
        self.specks = map_specks(plan.area, self.free)
        self.intrusions = map_intrusions(plan.area, self.free)
        self.start = np.array([start.x, start.y])

    @cached_property
    def wall_tree(self):
        """An STRtree over :attr:`all_walls` (built on first use)."""
        import shapely

        return shapely.STRtree(shapely.linestrings(self.all_walls.reshape(-1, 2, 2)))

    @cached_property
    def planning_area(self) -> Polygon:
        """The plan's area less the wall intrusions, the piece holding the start: what re-plans
        and detours plan in before the SLAM map's obstacles are taken out."""
        area = self.area
        if not self.intrusions.is_empty:
            cut = self.area.difference(self.intrusions)
            area = reachable_component_of(cut, self.start) or self.area
        return area
