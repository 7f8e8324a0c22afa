"""The route the online loop follows: its segments, where each ends along the path, which one the
robot is on, the legs it gave up, and the transit links that join a route to the robot."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from covplan.area_update import reachable_component
from covplan.drivable import clearance_ladder
from covplan.errors import CovplanError
from covplan.geometry import dedupe, nearest_inside
from covplan.interfaces import Controller, Robot
from covplan.mission import Mission
from covplan.online.context import Clock, Poses
from covplan.online.settings import RouteSettings
from covplan.online.world import KnownMap
from covplan.registry import Registry
from covplan.types import Segment


def transit_link(mission: Mission, registry: Registry, a: np.ndarray, b: np.ndarray, free,
                 safety_margin: float, least_margin: float = 0.01) -> np.ndarray | None:
    """A link from ``a`` to ``b`` in ``free`` with the mission's transit plugin, or None.

    The link runs in ``free`` shrunk by the robot radius plus ``safety_margin`` (less margin,
    down to ``least_margin``, if that space falls apart); an end outside that space (a sweep end half a swath from a
    wall) joins it by a short straight stub to its nearest point. Linking in ``free`` itself
    would let the route graze hole corners with the robot's centre.
    """
    from covplan.planner import instantiate

    a, b = np.asarray(a, float), np.asarray(b, float)
    radius = mission.robot.radius
    try:
        transit = instantiate(mission, "transit", registry)
    except CovplanError:
        return None
    for clearance in clearance_ladder(radius, safety_margin, least_margin):
        # the piece of the space that keeps the clearance by ``a``: a floor whose space falls
        # apart at doors narrower than that elsewhere still links within a room
        shrunk = free.buffer(-clearance, quad_segs=8) if clearance > 0 else free
        space = reachable_component(shrunk, a)
        if space is None:
            continue
        a2, b2 = nearest_inside(space, a, inset=1e-3), nearest_inside(space, b, inset=1e-3)
        if np.linalg.norm(a2 - a) > clearance or np.linalg.norm(b2 - b) > clearance:
            continue  # an end in a pocket of its own: not joined by a short stub
        try:
            transit.prepare(space, mission.seed)
            mid = transit.link(a2, b2)
        except CovplanError:
            continue
        return dedupe(np.vstack([a.reshape(1, 2), mid, b.reshape(1, 2)]))
    try:
        transit.prepare(free, mission.seed)
        return transit.link(a, b)
    except CovplanError:
        return None


class Route:
    """The segments the controller follows, as one path (``path``) with the arc length at which
    each segment ends (``ends``). ``index`` is the segment the sweep corrections last looked at.
    Setting a route moves its points off the mapped walls (see :meth:`off_walls`) and cuts it to
    where the footprint fits (:meth:`drivable`): in ``drive_space`` with gaps linked by
    ``drive_linker``, or, for a route set with another ``margin``, in the space and by the linker
    ``drive_at(margin)`` gives."""

    def __init__(self, controller: Controller, robot: Robot, clock: Clock, poses: Poses, known: KnownMap,
                 radius: float, settings: RouteSettings, drive_space=None, drive_linker=None,
                 drive_at: Callable[[float], tuple[Any, Any]] | None = None) -> None:
        self.controller, self.robot, self.clock, self.poses = controller, robot, clock, poses
        self.known, self.radius, self.settings = known, radius, settings
        self.drive_space, self.drive_linker = drive_space, drive_linker  # see drivable()
        self.drive_at = drive_at
        self.margin: float | None = None  # the margin the route was set with (None: drive_space's)
        self.cuts: list[dict[str, Any]] = []  # where a route was cut to where the footprint fits
        self.segments: list[Segment] = []
        self.ends = np.zeros(0)
        self.path = np.zeros((0, 2))
        self.index = -1
        self.skips: list[dict[str, Any]] = []  # the legs given up: what, where and why

    def set(self, segments: list[Segment], reset: bool = True, origin: np.ndarray | None = None,
            prepared_from: int | None = None, margin: float | None = None) -> None:
        """Make ``segments`` the route; the controller follows it from ``origin`` (default its start).
        ``prepared_from``: the segments from this index on were set before (moved off the walls,
        kept drivable) and are taken as they are, after the one that joins them to the new ones.
        ``margin``: what the route keeps beyond the radius from the walls (see :meth:`drivable`);
        None keeps the margin the route had (a re-link or an added way back)."""
        if margin is not None:
            self.margin = margin
        if prepared_from is not None and prepared_from + 1 < len(segments):
            head = self.drivable(self.off_walls(segments[:prepared_from + 1]), origin)
            segments = head + list(segments[prepared_from + 1:])
        else:
            segments = self.drivable(self.off_walls(segments), origin)
        pts: list[np.ndarray] = [] if origin is None else [np.asarray(origin, float).reshape(1, 2)]
        ends: list[float] = []
        total = 0.0
        last = None if origin is None else np.asarray(origin, float)
        for seg in segments:
            p = seg.points
            if last is not None and len(p) and np.allclose(p[0], last):
                p = p[1:]
            if len(p):
                chain = np.vstack([last.reshape(1, 2), p]) if last is not None else p
                total += float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())
                pts.append(p)
                last = p[-1]
            ends.append(total)
        self.segments = segments
        self.ends = np.asarray(ends)
        self.path = np.vstack(pts) if pts else np.zeros((0, 2))
        self.index = -1
        if reset:
            self.controller.reset(self.path)

    def off_walls(self, segments: list[Segment]) -> list[Segment]:
        """The segments with every point that lies within ``robot.radius + follow_margin`` of a
        mapped wall (the exact map's) moved off it to that distance, by at most ``follow_shift``:
        a route drawn on a simplified outline, or with a swath narrower than the robot, runs at
        the radius or inside it, where the follower's few centimetres of error are contacts."""
        walls = self.known.all_walls
        if not len(walls):
            return segments
        tree = self.known.wall_tree
        from covplan.area_update import keep_off_walls

        lengths = [len(sg.points) for sg in segments]
        if not sum(lengths):
            return segments
        pts = np.vstack([sg.points for sg in segments if len(sg.points)])
        keep = self.settings.follow_margin if self.margin is None else min(self.settings.follow_margin, self.margin)
        moved = keep_off_walls(pts, walls, self.radius + keep, self.settings.follow_shift, tree)
        out, k = [], 0
        for sg, n in zip(segments, lengths, strict=True):
            out.append(sg if not n or np.array_equal(moved[k:k + n], sg.points)
                       else Segment(sg.kind, moved[k:k + n], sg.cell))
            k += n
        return out

    def drivable(self, segments: list[Segment], origin: np.ndarray | None) -> list[Segment]:
        """``segments`` where the footprint fits in the exact map (see :mod:`covplan.drivable`):
        what lies outside is dropped (it stays uncovered, on the to-do list) and the gaps are
        linked inside; each cut is logged in :attr:`cuts`."""
        from covplan.drivable import drivable_route

        space, linker = self.drive_space, self.drive_linker
        if self.margin is not None and self.drive_at is not None:
            space, linker = self.drive_at(self.margin)
        if space is None or space.is_empty:
            return segments
        r = drivable_route(segments, space, linker, origin=origin)
        if r.total_cut_m > 0 or r.unlinked:
            self.cuts.append({"t": self.clock.elapsed(), "cut_m": {k: round(v, 3) for k, v in r.cut_m.items()},
                              "links": r.links, "link_m": round(r.link_m, 3), "unlinked": r.unlinked})
        return r.segments

    def current(self) -> int:
        """The index of the segment the controller's progress is on (-1 where not tracked)."""
        progress = self.controller.progress
        if progress is None or not len(self.ends):
            return -1
        return int(np.searchsorted(self.ends, progress + 1e-6, side="right"))

    def kind(self, k: int) -> str | None:
        """The kind of segment ``k`` ("sweep", "transit"), None off the route."""
        return self.segments[k].kind if 0 <= k < len(self.segments) else None

    def skip_leg(self, reason: str) -> bool:
        """Give up the controller's current leg and log what, where and why in :attr:`skips`: the
        leg left undriven goes back to the to-do list as uncovered area, which the next re-plan
        picks up if it is reachable. False (nothing logged) when the route is already done."""
        if self.controller.done:
            return False
        e, tp = self.poses.follow(), self.robot.true_pose()
        k = self.current()
        leg = np.asarray(self.controller.leg_points, float).reshape(-1, 2)
        rec: dict[str, Any] = {
            "t": self.clock.elapsed(), "reason": reason, "pose": [e.x, e.y, e.theta],
            "true": [tp.x, tp.y, tp.theta] if tp is not None else None,
            "segment": k, "kind": self.kind(k),
            "leg": leg.round(3).tolist(),
            "leg_m": float(np.linalg.norm(np.diff(leg, axis=0), axis=1).sum()) if len(leg) > 1 else 0.0,
        }
        self.skips.append(rec)
        self.controller.skip_leg()
        return True
