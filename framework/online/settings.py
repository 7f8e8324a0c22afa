"""The online loop's tuning, one pydantic model per part, gathered in :class:`LoopSettings`.

These are the loop's internal constants, not mission options: a mission sets the loop through
``online:`` (:class:`covplan.mission.OnlineSpec`). A caller may pass other values to
:class:`covplan.online.CoverageLoop` (``settings=``) to study them.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class _Settings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RecoverySettings(_Settings):
    """After a bump: back off at ``speed`` (m/s) for ``time`` (s), then turn away from the bumped
    side by ``turn`` rad at ``omega`` rad/s before the controller takes over again. After
    ``skip_after_bumps`` bumps without progress the current leg is skipped; after
    ``max_bumps_without_progress`` the run gives up ("stuck")."""

    speed: float = Field(0.1, gt=0)
    time: float = Field(0.6, ge=0)
    turn: float = Field(0.35, ge=0)
    omega: float = Field(1.0, gt=0)
    skip_after_bumps: int = Field(3, ge=1)
    max_bumps_without_progress: int = Field(8, ge=1)


class GuardSettings(_Settings):
    """The motion guard (``online.guard``): no forward motion that brings the centre within the
    robot radius of a mapped wall or an unexplained occupied cell ``lookahead`` m ahead; held
    ``patience`` s without progress, a transit is re-linked around the obstacle and a sweep leg is
    skipped. Only the walls within ``reach`` m are checked. A point of the latest scan that a step
    brings ``scan_approach`` m nearer, and within the radius, stops it too (range noise moves all
    points alike, not the difference). A robot the guard keeps stopping at one spot (within
    ``spot_radius`` m) is wedged: from the ``back_off_after``-th stop there it backs off and turns
    away from the nearest scan point; at ``max_stops_at_spot`` stops there the obstacle it is
    wedged against is kept out of the free space (``keep_out`` m round its nearest scan point,
    grown by the links' safety margin) and the rest re-planned from there, up to ``escapes``
    times a run; then the run ends ("stuck")."""

    lookahead: float = Field(0.04, ge=0)
    patience: float = Field(1.5, ge=0)
    reach: float = Field(1.0, gt=0)
    scan_approach: float = Field(0.002, ge=0)
    spot_radius: float = Field(0.15, gt=0)
    back_off_after: int = Field(3, ge=1)
    max_stops_at_spot: int = Field(12, ge=1)
    keep_out: float = Field(0.1, ge=0)
    escapes: int = Field(3, ge=0)


class WallSettings(_Settings):
    """The wall reference (``online.wall_reference``): each scan measures the distance to the
    mapped walls within ``reach`` m, and the pose the follower steers by is the SLAM pose shifted
    by the filtered difference (``gain`` per scan). Where no wall is seen the shift fades with the
    distance from where one was last seen (1/e per ``fade_distance`` m): a SLAM map's error
    changes with the place, not with time."""

    gain: float = Field(0.5, gt=0, le=1)
    reach: float = Field(2.0, gt=0)
    fade_distance: float = Field(3.0, gt=0)


class AlignmentSettings(_Settings):
    """The map alignment (with ``online.wall_reference``): the SLAM map's rigid offset from the
    mission map, from each dynamic area update's ICP that has ``min_inliers`` wall vertices, an
    RMS residual under ``max_rms`` m, a rotation under ``max_deg`` and a rotation standard error
    (RMS over the inliers' spread) under ``max_se_deg``; blended in by ``gain``. A SLAM map grown
    a little rotated about the start is off by distance x angle far from it; the alignment takes
    that out everywhere, the wall reference what is left where walls are seen."""

    gain: float = Field(0.5, gt=0, le=1)
    min_inliers: int = Field(6, ge=4)
    max_rms: float = Field(0.1, gt=0)
    max_deg: float = Field(3.0, gt=0)
    max_se_deg: float = Field(0.25, gt=0)


class RouteSettings(_Settings):
    """The route keeps ``follow_margin`` beyond the robot radius from the mapped walls (points
    nearer are moved off by at most ``follow_shift``); links and re-plans keep ``safety_margin``
    beyond the radius from obstacles where they can, and never less than the robot's margin.
    The route is cut where its centre would come nearer than the radius plus the robot's
    ``margin`` (``robot.margin``, which the offline plan keeps too) to the exact map's walls, and
    the gaps linked around (see :mod:`covplan.drivable`). The
    guard refuses steps within the radius of a scan point: a passage with less clearance than
    the range noise and the pose error together wedges the robot between refusals."""

    follow_margin: float = Field(0.03, ge=0)
    follow_shift: float = Field(0.1, ge=0)
    safety_margin: float = Field(0.1, ge=0)


class ReplanSettings(_Settings):
    """Re-plans bounded by progress: one followed by less than ``min_gain`` of coverage (ratio of
    the area) is fruitless; ``without_gain`` fruitless ones in a row end the run short. Once
    nothing is left in pieces worth a re-plan, at most ``fill_rounds`` routes of single passes
    sweep the slivers of ``fill_min_area`` m^2 or more that the swaths left (strips along walls
    and obstacles, gaps the following error opened between lines); each sliver is passed once,
    the pieces re-plans gave up on too. Then one more round keeps only ``close_in_margin`` beyond
    the radius (less than ``robot.margin``) for what is still left: recesses and strips behind
    passages only the radius fits through. It trades guard stops for coverage; None: no such round."""

    min_gain: float = Field(0.003, ge=0)
    without_gain: int = Field(3, ge=1)
    fill_rounds: int = Field(2, ge=0)
    fill_min_area: float = Field(0.02, gt=0)
    close_in_margin: float | None = Field(0.03, ge=0)


class CorrectionSettings(_Settings):
    """A delta-A shift of a sweep keeps ``clearance`` beyond the robot radius from the walls."""

    clearance: float = Field(0.06, ge=0)


class LoopSettings(_Settings):
    """Every part's tuning; the defaults are the loop's."""

    recovery: RecoverySettings = Field(default_factory=RecoverySettings)
    guard: GuardSettings = Field(default_factory=GuardSettings)
    wall: WallSettings = Field(default_factory=WallSettings)
    alignment: AlignmentSettings = Field(default_factory=AlignmentSettings)
    route: RouteSettings = Field(default_factory=RouteSettings)
    replan: ReplanSettings = Field(default_factory=ReplanSettings)
    correction: CorrectionSettings = Field(default_factory=CorrectionSettings)
    #: control periods between two progress snapshots
    progress_every: int = Field(10, ge=1)
