"""Pure pursuit path following for a differential-drive robot.

The path is split into *legs* at sharp corners (heading change above ``corner_deg``): sweep ends
and the 180 deg reversals of a boustrophedon become stop points. Within a leg the robot chases a
lookahead point ``lookahead`` metres ahead of its projection onto the path (the target runs on
past the leg's end along the leg's last direction, so the steering stays calm near the end),
slowing down as it approaches the leg end and at gentle bends. At a leg end it stops and turns in
place toward the next leg, which is what a differential-drive robot does at a reversal.

Progress along the path is an arc length that only grows, and the projection is searched only in
a window of arc length ahead of it, clipped to the current leg: the robot can never be
"captured" by a neighbouring parallel sweep line that happens to be closer in the plane.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from covplan.interfaces import Controller, Options
from covplan.types import Pose2D, wrap_angle


class PurePursuitParams(Options):
    lookahead: float = Field(0.25, gt=0, description="lookahead distance, metres")
    speed: float = Field(0.3, gt=0, description="cruise speed, m/s")
    min_speed: float = Field(0.04, gt=0, description="creep speed near stop points, m/s")
    max_omega: float = Field(1.5, gt=0, description="angular speed limit, rad/s")
    decel: float = Field(0.3, gt=0, description="braking deceleration toward stop points, m/s^2")
    corner_deg: float = Field(35.0, gt=0, le=180, description="heading change that makes a stop point")
    bend_slowdown: float = Field(1.0, ge=0, description="speed factor lost per radian of gentle bend ahead")
    rotate_deg: float = Field(30.0, gt=0, le=180, description="turn in place above this heading error")
    turn_gain: float = Field(2.5, gt=0, description="in-place turn: omega per radian of heading error "
                             "(with turn_decel 0)")
    turn_decel: float = Field(3.0, ge=0, description="in-place turn: angular deceleration toward the "
                              "heading, rad/s^2 (time-optimal: full rate until it must brake); 0 = the "
                              "proportional law of turn_gain, whose tail is slow")
    goal_tolerance: float = Field(0.02, gt=0, description="along-track tolerance at stop points, metres")
    search_window: float = Field(1.0, gt=0, description="arc length searched ahead of the progress, metres")


class PurePursuit(Controller):
    """Pure pursuit with stop-and-turn at corners and monotone progress along the path."""

    name = "pure_pursuit"
    description = "pure pursuit with stop-and-rotate at sweep ends, monotone progress"
    Params = PurePursuitParams

    def __init__(self, params: PurePursuitParams | None = None) -> None:
        super().__init__(params)
        self._done = True
        self._cte = 0.0
        self.path = np.zeros((0, 2))

    # ----- path ---------------------------------------------------------------------------

    def reset(self, path: np.ndarray) -> None:
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(p):
            keep = np.concatenate(([True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9))
            p = p[keep]
        self.path = p
        self._done = len(p) < 2
        self._cte = 0.0
        if self._done:
            self._s_cum = np.zeros(len(p))
            self._legs = []
            return
        seg = np.diff(p, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._seg_dir = seg / self._seg_len[:, None]
        self._s_cum = np.concatenate(([0.0], np.cumsum(self._seg_len)))
        head = np.arctan2(seg[:, 1], seg[:, 0])
        self._turn = np.abs(wrap_angle(np.diff(head)))  # at vertex i+1
        stops = [0] + [i + 1 for i, a in enumerate(self._turn) if a > math.radians(self.params.corner_deg)]
        stops.append(len(p) - 1)
        self._legs = list(zip(stops[:-1], stops[1:], strict=True))  # vertex index ranges
        self._leg = 0
        self._s = 0.0
        self._aligning = True

    @property
    def length(self) -> float:
        return float(self._s_cum[-1]) if len(self._s_cum) else 0.0

    @property
    def progress(self) -> float:
        """Arc length reached along the path, metres (monotone)."""
        return self._s if not self._done else self.length

    @property
    def done(self) -> bool:
        return self._done

    @property
    def leg_remaining(self) -> float:
        """Arc length from the progress to the current leg's end (its stop point), metres."""
        if self._done or not self._legs:
            return 0.0
        return max(float(self._s_cum[self._leg_range()[1]]) - self._s, 0.0)

    @property
    def leg_points(self) -> np.ndarray:
        """The current leg's vertices from the progress on (the first one where the robot has
        got to along it), (n, 2); empty when done."""
        if self._done or not self._legs:
            return np.zeros((0, 2))
        i0, i1 = self._leg_range()
        k = int(np.clip(np.searchsorted(self._s_cum, self._s, side="right") - 1, i0, i1 - 1))
        here = self.path[k] + (self._s - self._s_cum[k]) * self._seg_dir[k]
        return np.vstack([here.reshape(1, 2), self.path[k + 1:i1 + 1]])

    @property
    def cross_track_error(self) -> float:
        """Distance from the last pose to the path near the current progress, metres."""
        return self._cte

    # ----- geometry helpers -------------------------------------------------------------

    def _leg_range(self) -> tuple[int, int]:
        return self._legs[self._leg]

    def _project(self, xy: np.ndarray) -> tuple[float, float]:
        """(arc length, distance) of the closest path point in the search window of the leg."""
        i0, i1 = self._leg_range()
        s_end = self._s_cum[i1]
        s_hi = min(self._s + self.params.search_window, s_end)
        segs = np.arange(i0, i1)
        segs = segs[(self._s_cum[segs + 1] >= self._s - 1e-9) & (self._s_cum[segs] <= s_hi + 1e-9)]
        a = self.path[segs]
        d = self._seg_dir[segs]
        u = np.einsum("ij,ij->i", xy - a, d)
        lo = np.maximum(self._s - self._s_cum[segs], 0.0)
        hi = np.minimum(s_hi - self._s_cum[segs], self._seg_len[segs])
        u = np.clip(u, lo, np.maximum(lo, hi))
        q = a + u[:, None] * d
        dist = np.linalg.norm(q - xy, axis=1)
        k = int(np.argmin(dist))
        return float(self._s_cum[segs[k]] + u[k]), float(dist[k])

    def _point_at(self, s: float) -> np.ndarray:
        """The path point at arc length ``s`` within the current leg (extended past its end)."""
        i0, i1 = self._leg_range()
        s_end = self._s_cum[i1]
        if s >= s_end:
            return self.path[i1] + (s - s_end) * self._seg_dir[i1 - 1]
        k = int(np.clip(np.searchsorted(self._s_cum, s, side="right") - 1, i0, i1 - 1))
        return self.path[k] + (s - self._s_cum[k]) * self._seg_dir[k]

    def _bend_ahead(self, s: float, horizon: float) -> float:
        """The largest gentle heading change at vertices within ``horizon`` ahead in this leg."""
        i0, i1 = self._leg_range()
        v = np.arange(i0 + 1, i1)  # interior vertices of the leg
        if not len(v):
            return 0.0
        near = (self._s_cum[v] >= s) & (self._s_cum[v] <= s + horizon)
        return float(self._turn[v[near] - 1].max()) if near.any() else 0.0

    # ----- control ------------------------------------------------------------------------

    def command(self, pose: Pose2D) -> tuple[float, float]:
        if self._done:
            return 0.0, 0.0
        p = self.params
        xy = np.array([pose.x, pose.y])
        s_proj, dist = self._project(xy)
        self._s = max(self._s, s_proj)
        self._cte = dist
        i0, i1 = self._leg_range()
        s_end = float(self._s_cum[i1])
        # along-track position relative to the leg end, on the leg's last segment direction
        along = float(np.dot(xy - self.path[i1], self._seg_dir[i1 - 1]))
        if s_end - self._s <= p.goal_tolerance and along >= -p.goal_tolerance:
            if self._leg + 1 >= len(self._legs):
                self._done = True
                self._s = s_end
                return 0.0, 0.0
            self._leg += 1
            self._aligning = True
            return self.command(pose)
        target = self._point_at(self._s + p.lookahead)
        to = target - xy
        ld = float(math.hypot(to[0], to[1]))
        alpha = float(wrap_angle(math.atan2(to[1], to[0]) - pose.theta))
        if self._aligning:
            if abs(alpha) > math.radians(4.0):
                return 0.0, self._turn_rate(alpha)
            self._aligning = False
        if abs(alpha) > math.radians(p.rotate_deg):
            return 0.0, self._turn_rate(alpha)
        remaining = max(s_end - self._s, 0.0)
        v = min(p.speed, math.sqrt(2.0 * p.decel * remaining) + p.min_speed)
        bend = self._bend_ahead(self._s, max(p.lookahead, v * v / (2 * p.decel) + p.lookahead))
        v *= max(0.3, 1.0 - p.bend_slowdown * bend)
        v *= max(0.2, math.cos(alpha))
        kappa = 2.0 * math.sin(alpha) / max(ld, 1e-6)
        omega = kappa * v
        if abs(omega) > p.max_omega:
            v *= p.max_omega / abs(omega)
            omega = math.copysign(p.max_omega, omega)
        return float(v), float(omega)

    def skip_leg(self) -> bool:
        """Give up the current leg (e.g. its end is unreachable) and go on with the next one.

        Returns False (and finishes) when it was the last leg."""
        if self._done:
            return False
        self._s = float(self._s_cum[self._leg_range()[1]])
        if self._leg + 1 >= len(self._legs):
            self._done = True
            return False
        self._leg += 1
        self._aligning = True
        return True

    def _turn_rate(self, alpha: float) -> float:
        p = self.params
        # braking at turn_decel from the rate w stops within w^2 / (2 turn_decel) of the heading
        w = math.copysign(math.sqrt(2.0 * p.turn_decel * abs(alpha)), alpha) if p.turn_decel > 0 else p.turn_gain * alpha
        w = math.copysign(max(abs(w), 0.15), w)
        return float(np.clip(w, -p.max_omega, p.max_omega))
