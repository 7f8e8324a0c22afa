"""The plugin interfaces: one abstract class per stage kind.

A plugin is a class with three class attributes (``name``, ``description``, ``Params``, a pydantic
model of its options with ``extra="forbid"``) and the methods of its kind below. Plugins are
contributed through the :func:`covplan.hookspecs.covplan_register` hook and selected by ``name``
in the mission file; the mission's options for that stage are validated against ``Params`` and
passed to the constructor.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict
from shapely.geometry import Polygon

from covplan.types import CellPattern, Health, Odometry, Pose2D, Scan, Segment, Visit

if TYPE_CHECKING:
    from covplan.grid import OccupancyGrid


class Options(BaseModel):
    """Base class of every plugin's ``Params``: unknown options are errors."""

    model_config = ConfigDict(extra="forbid")


class Plugin(ABC):
    """What every plugin class has.

    ``presets`` names option sets a mission selects with ``preset: NAME`` beside ``plugin``; the
    mission's explicit options override the preset's, and each preset must validate against
    ``Params`` (the contract checks test it).
    """

    name: ClassVar[str]
    description: ClassVar[str] = ""
    Params: ClassVar[type[Options]] = Options
    presets: ClassVar[dict[str, dict[str, Any]]] = {}

    def __init__(self, params: Options | None = None) -> None:
        self.params = params if params is not None else self.Params()


@dataclass
class PlanContext:
    """What the offline stages know about the mission besides their own options."""

    start: np.ndarray
    spacing: float
    coverage_width: float
    seed: int
    pattern: PatternPlanner
    clearance: float = 0.0  #: the robot's radius: its centre keeps this far from walls


# ----- Offline planning ---------------------------------------------------------------


class Decomposer(Plugin):
    """Partitions a polygon with holes into cells (kind ``decomposition``)."""

    @abstractmethod
    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        """Cells whose union is ``area`` and whose interiors are pairwise disjoint."""


class PatternPlanner(Plugin):
    """Covers one cell with a sweep pattern (kind ``pattern``)."""

    @abstractmethod
    def pattern(
        self,
        cell: Polygon,
        spacing: float,
        width: float,
        index: int = 0,
        area: Polygon | None = None,
        clearance: float = 0.0,
    ) -> CellPattern:
        """The sweep pattern of ``cell``: lines ``spacing`` apart for a swath ``width`` wide.

        ``area`` (the whole area) tells which cell edges are walls: the swath may spill over an
        edge shared with another cell, never over a wall, and the path keeps ``clearance`` (the
        robot's radius) from walls.
        """

    def touch_up(self, segments: list[Segment], area: Polygon, width: float, clearance: float = 0.0,
                 region: Polygon | None = None) -> list[Segment]:
        """A last pass over the whole stitched route (default: none): what no single cell's
        pattern sees, such as the gaps between cells' sweeps, measured on the route's swath.
        ``region`` is what the route is to cover (default the area: a re-plan that left out
        cells already covered passes the cells it kept). The result must start and end where
        ``segments`` do and stay ``clearance`` inside ``area``."""
        return segments

    def aiming_higher(self, extra: float) -> PatternPlanner | None:
        """This pattern with its fills (:meth:`touch_up`) aiming ``extra`` (a share of the area)
        higher, or None (default: no fills to aim). The planner asks for it when the route, fitted
        to the free space as given, fell short of its coverage target, and touches it up again."""
        return None

    def replanning(self) -> PatternPlanner:
        """The pattern an online re-plan sweeps what is left with (default this one): what is left
        is pieces of cells along walls already swept, where a pattern may choose other means."""
        return self

    def wall_passes(self, area: Polygon, width: float, clearance: float = 0.0, region: Polygon | None = None,
                    first_index: int = 0) -> list[CellPattern]:
        """Passes the route makes besides the cells' patterns (default: none), such as one round
        every wall and obstacle of ``area`` that the cells' lines then end against. ``region``
        (default the area) is what the route is to cover: a re-plan's passes run only there.
        Their indices count on from ``first_index`` (the cells' patterns come first)."""
        return []

    def cost(self, cell: Polygon, spacing: float, width: float) -> float:
        """The length of the cell's pattern (sweeps plus turns); used by merge criteria."""
        return float(np.linalg.norm(np.diff(self.pattern(cell, spacing, width).variant(0), axis=0), axis=1).sum())


class TransitPlanner(Plugin):
    """Connects two points of the area without leaving it (kind ``transit``).

    :meth:`prepare` is called once per area before any query; queries then reuse what it built.
    """

    def prepare(self, area: Polygon, seed: int) -> None:
        self.area = area
        self.seed = seed

    @abstractmethod
    def link(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A collision-free polyline from ``a`` to ``b`` as (n, 2) points, or raise PlanningError."""

    def cost(self, a: np.ndarray, b: np.ndarray) -> float:
        """The length of :meth:`link` (override where it can be had cheaper)."""
        p = self.link(a, b)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def cost_matrix(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Costs from every source to every target, shape (len(sources), len(targets))."""
        return np.array([[self.cost(a, b) for b in targets] for a in sources], dtype=float)


class Stitcher(Plugin):
    """Chooses the order of cells and each cell's pattern variant (kind ``stitching``)."""

    @abstractmethod
    def stitch(
        self, patterns: Sequence[CellPattern], start: np.ndarray, transit: TransitPlanner
    ) -> list[Visit]:
        """Every cell exactly once, with the variant it is swept in, in visiting order."""


# ----- Online execution ---------------------------------------------------------------


class Robot(Plugin):
    """A robot: simulated or real, always used as a context manager (kind ``robot``).

    Units are SI. Time advances through :meth:`wait`: a simulator integrates ``dt`` at once, a real
    robot sleeps until ``dt`` has passed in the wall clock.
    """

    #: contacts with the world so far (simulators count them; a real robot counts its bumps)
    collisions: int = 0
    #: the true world the robot moves in (set by :meth:`configure`; a simulator may replace it with
    #: its own, e.g. with obstacles the map lacks); None for a real robot
    world: Polygon | None = None

    @property
    def recording_ended(self) -> bool:
        """True once a robot that plays back a recording has played all of it (the run stops)."""
        return False

    def configure(self, world: Polygon | None, start: Pose2D, seed: int, *, radius: float | None = None) -> None:
        """Called before ``__enter__`` with the true world (simulators only), the start pose, the
        seed and the footprint radius (the mission's ``robot.radius``)."""
        self.world = world
        self.start_pose = start
        self.seed = seed
        self.radius = radius

    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.stop()
        finally:
            self.close()

    def connect(self) -> None:  # noqa: B027 - optional
        """Open the connection (serial port, simulator state)."""

    def close(self) -> None:  # noqa: B027 - optional
        """Stop streams and release the connection. Must be safe to call twice."""

    @abstractmethod
    def drive(self, v: float, omega: float) -> None:
        """Command a body velocity: ``v`` m/s forward, ``omega`` rad/s CCW."""

    @abstractmethod
    def wait(self, dt: float) -> None:
        """Let ``dt`` seconds pass with the current command."""

    @abstractmethod
    def now(self) -> float:
        """The robot's clock in seconds."""

    @abstractmethod
    def read_odometry(self) -> Odometry:
        """The odometry increment since the previous call."""

    @abstractmethod
    def read_scan(self) -> Scan | None:
        """The newest laser scan since the previous call, or None."""

    def stop(self) -> None:
        """Emergency stop: zero wheel speeds now."""
        self.drive(0.0, 0.0)

    def health(self) -> Health:
        return Health()

    def true_pose(self) -> Pose2D | None:
        """Ground truth, for evaluation only (None on a real robot). Never given to SLAM."""
        return None


class Slam(Plugin):
    """Estimates pose and map from odometry and scans (kind ``slam``). Never sees ground truth."""

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        """Start (or restart) estimation at ``initial_pose``."""
        self.initial_pose = initial_pose
        self.seed = seed

    @abstractmethod
    def predict(self, odometry: Odometry) -> None:
        """Motion update from an odometry increment."""

    @abstractmethod
    def correct(self, scan: Scan) -> None:
        """Measurement update from one scan (robot frame)."""

    @property
    @abstractmethod
    def pose(self) -> Pose2D:
        """The current pose estimate."""

    @property
    def covariance(self) -> np.ndarray:
        return np.zeros((3, 3))

    @abstractmethod
    def trajectory(self) -> np.ndarray:
        """The estimated trajectory so far, rows (t, x, y, theta)."""

    @property
    def trajectory_revision(self) -> int:
        """Grows each time past poses of :meth:`trajectory` moved (a pose graph's loop closure).
        A caller that keeps what it derived from them (the coverage swept so far) re-derives it
        when this changes. A filter, whose past poses never move, keeps 0."""
        return 0

    @abstractmethod
    def occupancy_grid(self) -> OccupancyGrid:
        """The current map estimate."""


class Controller(Plugin):
    """Follows a path from pose estimates (kind ``controller``)."""

    @abstractmethod
    def reset(self, path: np.ndarray) -> None:
        """Start following ``path`` ((n, 2) points) from its beginning."""

    @abstractmethod
    def command(self, pose: Pose2D) -> tuple[float, float]:
        """(v, omega) for the robot at ``pose``."""

    @property
    @abstractmethod
    def done(self) -> bool:
        """True once the end of the path is reached."""

    @property
    def cross_track_error(self) -> float:
        return 0.0

    #: metres along the path reached so far, and the path's length (None where not tracked)
    progress: float | None = None
    length: float | None = None
    #: metres from the progress to the current leg's end, its stop point (None where not tracked)
    leg_remaining: float | None = None

    @property
    def leg_points(self) -> np.ndarray:
        """The current leg's vertices from the progress on, (n, 2); empty where not tracked."""
        return np.zeros((0, 2))

    def skip_leg(self) -> bool:
        """Give up the current leg of the path (it is blocked) and go on with the next one.

        Returns False where the controller cannot skip.
        """
        return False


KINDS: dict[str, type[Plugin]] = {
    "decomposition": Decomposer,
    "pattern": PatternPlanner,
    "stitching": Stitcher,
    "transit": TransitPlanner,
    "robot": Robot,
    "slam": Slam,
    "controller": Controller,
}
