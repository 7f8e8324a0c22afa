"""Plain value types shared by the core and every plugin.

Coordinates are metres in the area's frame, angles radians, times seconds. Arrays are numpy
``float64`` with shape ``(n, 2)`` for point sequences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from shapely.geometry import Polygon

from covplan.frames import IDENTITY, PlanningFrame

SegmentKind = Literal["sweep", "turn", "transit"]


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position in metres, heading in radians (CCW from +x)."""

    x: float
    y: float
    theta: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta], dtype=float)

    def compose(self, delta: Pose2D) -> Pose2D:
        """This pose followed by ``delta`` expressed in this pose's frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * delta.x - s * delta.y,
            self.y + s * delta.x + c * delta.y,
            wrap_angle(self.theta + delta.theta),
        )

    def between(self, other: Pose2D) -> Pose2D:
        """The relative pose of ``other`` in this pose's frame (``self.compose(r) == other``)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        dx, dy = other.x - self.x, other.y - self.y
        return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(other.theta - self.theta))


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (or array of angles) to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class Scan:
    """One 2D laser scan in the robot frame: beam angles, ranges (``nan`` = no return)."""

    t: float
    angles: np.ndarray
    ranges: np.ndarray
    max_range: float

    def points(self) -> np.ndarray:
        """Valid returns as (n, 2) points in the robot frame."""
        ok = np.isfinite(self.ranges) & (self.ranges < self.max_range)
        r, a = self.ranges[ok], self.angles[ok]
        return np.column_stack((r * np.cos(a), r * np.sin(a)))


@dataclass(frozen=True)
class Odometry:
    """An odometry increment since the previous reading, in the previous pose's frame."""

    t: float
    delta: Pose2D


@dataclass(frozen=True)
class Health:
    """What a robot reports about itself. ``faults`` is empty while all is well."""

    battery_ratio: float | None = None
    voltage_v: float | None = None
    current_a: float | None = None
    bumper_left: bool = False
    bumper_right: bool = False
    wheel_drop: bool = False
    faults: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not (self.faults or self.bumper_left or self.bumper_right or self.wheel_drop)


@dataclass
class CellPattern:
    """The boustrophedon pattern of one cell.

    ``lines`` are the sweep lines in sweeping order, each a (2, 2) array traversed from its first
    to its second point in variant 0. The four variants (``k`` in 0..3) are the classic start/end
    pairs: bit 0 reverses the order of the lines (start from the other side of the cell), bit 1
    flips the direction of travel on the first line.

    ``spurs[i, e, side]`` (optional, NaN where absent) is a point the path visits and returns from
    at end ``e`` of line ``i``, on the side of the previous (``side`` 0) or next (1) line: it sweeps
    the corner a flat-capped swath would miss where a line ends short of a wall.

    ``cuts[i, e, side]`` (optional, 0 where absent) turns the spur at a turn's end into a corner
    cut: the path leaves line ``i`` that far before end ``e`` for the spur's tip and goes on along
    the turn, rather than out to the tip and back.
    """

    index: int
    cell: Polygon
    angle: float
    lines: list[np.ndarray]
    spurs: np.ndarray | None = None
    cuts: np.ndarray | None = None

    def _traversal(self, k: int) -> list[tuple[int, bool]]:
        """(line index, forward?) in the order variant ``k`` sweeps them."""
        order = range(len(self.lines) - 1, -1, -1) if k & 1 else range(len(self.lines))
        forward = not (k & 2)
        out = []
        for i in order:
            out.append((i, forward))
            forward = not forward
        return out

    def _spur(self, i: int, end: int, side: int) -> np.ndarray | None:
        if self.spurs is None:
            return None
        p = self.spurs[i, end, side]
        return None if np.isnan(p).any() else p

    def variant(self, k: int) -> np.ndarray:
        """The pattern polyline for variant ``k``: sweeps joined by turns (and spurs), (n, 2)."""
        pts: list[np.ndarray] = []
        for _, p in self.variant_segments(k):
            pts.extend(p[1:] if pts and np.array_equal(pts[-1], p[0]) else p)
        return np.asarray(pts, dtype=float).reshape(-1, 2)

    def variant_segments(self, k: int) -> list[tuple[SegmentKind, np.ndarray]]:
        """Variant ``k`` as ("sweep" | "turn", points) pieces; consecutive pieces share ends."""
        trav = self._traversal(k)
        out: list[tuple[SegmentKind, np.ndarray]] = []
        turn: list[np.ndarray] = []
        for pos, (i, fwd) in enumerate(trav):
            e_in, e_out = (0, 1) if fwd else (1, 0)
            prev_i = trav[pos - 1][0] if pos > 0 else None
            next_i = trav[pos + 1][0] if pos + 1 < len(trav) else None
            start, lead, cut = self._line_end(i, e_in, e_out, prev_i, next_i)
            turn.extend([*lead, start] if cut else [start, *lead])
            if len(turn) > 1:
                out.append(("turn", np.asarray(turn)))
            end, tail, _ = self._line_end(i, e_out, e_in, next_i, prev_i)
            out.append(("sweep", np.asarray([start, end])))
            turn = [end, *tail]
        if len(turn) > 1:
            out.append(("turn", np.asarray(turn)))
        return out

    def _line_end(self, i: int, e: int, other: int, connected: int | None, beyond: int | None
                  ) -> tuple[np.ndarray, list[np.ndarray], bool]:
        """Where the sweep of line ``i`` ends at its end ``e`` (joined to line ``connected``), the
        points the path visits from there outward (each spur and back), and whether a corner cut
        took the spur: the sweep then ends that far back along the line and the path goes from
        the spur's tip straight on along the turn."""
        line = self.lines[i]
        point, extra, cut = line[e], [], False
        for side in self._spur_sides(i, connected, beyond):
            sp = self._spur(i, e, side)
            if sp is None:
                continue
            c = self.cuts[i, e, side] if self.cuts is not None and connected is not None else 0.0
            if c > 0:
                u = (line[e] - line[other]) / max(float(np.hypot(*(line[e] - line[other]))), 1e-12)
                point, extra, cut = line[e] - c * u, [sp], True
            else:
                extra.extend([sp, line[e]])
        return point, extra, cut

    def _spur_sides(self, i: int, connected: int | None, other: int | None) -> tuple[int, ...]:
        """Sides needing a spur at the end of line ``i`` joined to line ``connected`` (or free)."""
        if connected is not None:
            return (0,) if connected > i else (1,)
        if other is not None:  # a free end: the side toward the neighbour, then the outer side
            return (1, 0) if other > i else (0, 1)
        return (0, 1)

    def endpoints(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) points of variant ``k``."""
        trav = self._traversal(k)
        i0, f0 = trav[0]
        i1, f1 = trav[-1]
        start = self.lines[i0][0 if f0 else 1]
        end = self.lines[i1][1 if f1 else 0]
        return start.copy(), end.copy()

    @property
    def sweep_length(self) -> float:
        return float(sum(np.linalg.norm(line[1] - line[0]) for line in self.lines))

    @property
    def turnarounds(self) -> int:
        """How often the pattern reverses its direction of travel: once between two lines."""
        return max(0, len(self.lines) - 1)

    @property
    def centroid(self) -> np.ndarray:
        c = self.cell.centroid
        return np.array([c.x, c.y])


@dataclass
class PassPattern(CellPattern):
    """One pass along a path (round a room's walls or an obstacle, at the pattern's inset): a
    single sweep with no turns. ``cell`` is the band its swath sweeps.

    ``lines`` holds the path's edges (for what sums sweep lengths). The four variants of a closed
    path start and end at one of its quarter points; an open path's run it forward (even ``k``)
    or backward (odd ``k``)."""

    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @classmethod
    def along(cls, index: int, cell: Polygon, path: np.ndarray) -> PassPattern:
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        edges = [path[i:i + 2].copy() for i in range(len(path) - 1)]
        return cls(index, cell, 0.0, edges, path=path)

    @property
    def closed(self) -> bool:
        return len(self.path) > 2 and bool(np.allclose(self.path[0], self.path[-1], atol=1e-9))

    @property
    def turnarounds(self) -> int:
        return 0

    def variant_segments(self, k: int) -> list[tuple[SegmentKind, np.ndarray]]:
        return [("sweep", self._oriented(k))] if len(self.path) >= 2 else []

    def endpoints(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        p = self._oriented(k)
        return p[0].copy(), p[-1].copy()

    def _oriented(self, k: int) -> np.ndarray:
        p = self.path
        if not self.closed:
            return p[::-1].copy() if k & 1 else p.copy()
        # closed: start at a quarter point (0, 1/2, 1/4, 3/4 of the length), odd k running backward
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        at = np.concatenate(([0.0], np.cumsum(steps)))
        t = (0.0, 0.5, 0.25, 0.75)[k & 3] * at[-1]
        i = int(np.clip(np.searchsorted(at, t, side="right") - 1, 0, len(steps) - 1))
        u = (t - at[i]) / steps[i] if steps[i] > 0 else 0.0
        q = p[i] + u * (p[i + 1] - p[i])
        ring = np.vstack([[q], p[i + 1:-1], p[:i + 1], [q]])
        keep = np.concatenate(([True], np.linalg.norm(np.diff(ring, axis=0), axis=1) > 1e-12))
        ring = ring[keep]
        if not np.allclose(ring[-1], q):
            ring = np.vstack([ring, [q]])
        return ring[::-1].copy() if k & 1 else ring


@dataclass
class Segment:
    """A piece of the route: a sweep line, a turn between sweeps, or a transit between cells."""

    kind: SegmentKind
    points: np.ndarray
    cell: int | None = None

    @property
    def length(self) -> float:
        if len(self.points) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass
class Visit:
    """One cell in the route: which pattern (cell index) and which variant."""

    cell: int
    variant: int


@dataclass
class Plan:
    """The offline planner's result: cells, their patterns, the visiting order and the route."""

    area: Polygon
    start: np.ndarray
    cells: list[Polygon]
    patterns: list[CellPattern]
    visits: list[Visit]
    segments: list[Segment]
    metrics: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: how the caller's coordinates map to the plan's (:class:`covplan.frames.PlanningFrame`);
    #: the plan is in the planning frame, its outputs are written back in the caller's
    frame: PlanningFrame = IDENTITY
    #: the decomposition's cells that got no sweep line (left to their neighbours, or too narrow)
    unswept: list[Polygon] = field(default_factory=list)
    #: the candidate a choosing decomposer (``auto``) kept, by its label; "" otherwise
    chosen: str = ""
    #: the area as given (unsimplified, a map's exact free cells less its specks) where it differs
    #: from ``area``: the coverage figures are measured on it, not on the simplified outline
    given: Polygon | None = None

    @property
    def covered_area(self) -> Polygon:
        """What the coverage figures are measured on: the area as given, else ``area``."""
        return self.given if self.given is not None else self.area

    @property
    def decomposition(self) -> list[Polygon]:
        """The decomposition's cells, swept or not (``unswept``): not the bands of the pattern's
        passes round the walls (:class:`PassPattern`), which overlap them."""
        return [c for c, p in zip(self.cells, self.patterns, strict=True) if not isinstance(p, PassPattern)] + list(
            self.unswept)

    @property
    def path(self) -> np.ndarray:
        """The whole route as one (n, 2) polyline starting at the start point."""
        pts: list[np.ndarray] = [self.start.reshape(1, 2)]
        for seg in self.segments:
            p = seg.points
            if len(p) and np.allclose(p[0], pts[-1][-1]):
                p = p[1:]
            if len(p):
                pts.append(p)
        return np.vstack(pts)
