"""The online drive loop (``covplan run``): robot + SLAM + path follower in closed loop.

Every control period (``online.dt``): the controller turns the SLAM pose into (v, omega), the
robot drives for ``dt``, its odometry goes to ``slam.predict`` and, at most every
``online.scan_period``, its newest scan to ``slam.correct``. The loop stops when the controller
has finished the path, on the time or distance budget, or on a robot fault (the robot is stopped,
everything recorded so far is kept, then the fault is re-raised).

Outputs in the run directory: ``trajectory.csv`` (appended and flushed row by row, so a crash
keeps what was driven), the online metrics merged into ``metrics.json`` and the figure
``figures/driven.png``. Plugins are found through the registry only; the core never imports
``covplan_plugins``.

:class:`CoverageLoop` keeps each concern in a small method so that the coverage function and
dynamic re-planning (issue 7) can be added by overriding or extending them.
"""

from __future__ import annotations

import inspect
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from covplan.errors import RobotFault
from covplan.interfaces import Controller, Robot, Slam
from covplan.mission import Mission
from covplan.outputs import write_metrics
from covplan.registry import Registry
from covplan.types import Plan, Pose2D
from shapely.geometry import Polygon

TRAJECTORY_HEADER = "t,x_true,y_true,theta_true,x_est,y_est,theta_est,v_cmd,omega_cmd"
TRAJECTORY_COLUMNS = TRAJECTORY_HEADER.split(",")


@dataclass
class RunResult:
    """What an online run produced."""

    metrics: dict[str, Any]
    out_dir: Path | None
    trajectory: np.ndarray  # rows of TRAJECTORY_COLUMNS, NaN where unknown
    grid: Any = None  # the final SLAM map (OccupancyGrid) if the back-end gave one
    stop_reason: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        return self.stop_reason == "finished"

    def summary(self) -> str:
        m = self.metrics
        parts = [
            f"drove {m.get('driven_length_m', 0.0):.1f} m in {m.get('duration_s', 0.0):.1f} s "
            f"(wall {m.get('wall_time_s', 0.0):.1f} s)",
            f"cross-track RMS {m.get('cross_track_rms_m', float('nan')):.3f} m",
            f"{int(m.get('collisions', 0))} collisions",
        ]
        if m.get("ate_rmse_m") is not None:
            parts.append(f"ATE {m['ate_rmse_m']:.3f} m")
        parts.append(f"stop: {self.stop_reason}")
        return "ran " + ", ".join(parts)


class TrajectoryWriter:
    """``trajectory.csv``, one row per control period, flushed as it is written."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._f: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115 - kept open
            self._f.write(TRAJECTORY_HEADER + "\n")
            self._f.flush()

    @staticmethod
    def _fmt(x: float, digits: int) -> str:
        return "" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"

    def write(self, row: tuple[float, ...]) -> None:
        if self._f is None:
            return
        digits = (3, 4, 4, 5, 4, 4, 5, 4, 4)
        self._f.write(",".join(self._fmt(v, d) for v, d in zip(row, digits, strict=True)) + "\n")
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def start_pose(plan: Plan) -> Pose2D:
    """The plan's start point, heading toward the first path point that differs from it."""
    path = plan.path
    p0 = np.asarray(plan.start, dtype=float)
    for q in path[1:]:
        d = q - p0
        if math.hypot(d[0], d[1]) > 1e-6:
            return Pose2D(float(p0[0]), float(p0[1]), math.atan2(d[1], d[0]))
    return Pose2D(float(p0[0]), float(p0[1]), 0.0)


def mission_world(mission: Mission, plan: Plan) -> Polygon:
    """The true world for simulators: ``robot.world`` prepared like an area, else the plan's area."""
    if mission.robot.world is None:
        return plan.area
    from covplan.area import prepare_area

    return prepare_area(mission.robot.world, mission.base_dir).polygon


class CoverageLoop:
    """One online run. ``run()`` = build, begin, ``step()`` until a stop reason, finish."""

    #: after a bump: back off this fast (m/s) for this long (s), then turn away from the bumped
    #: side by ``recovery_turn`` rad before the controller takes over again
    recovery_speed = 0.1
    recovery_time = 0.6
    recovery_turn = 0.35
    recovery_omega = 1.0
    #: after this many bumps without progress, skip the current leg of the path if the
    #: controller can (``skip_leg()``); give up ("stuck") after ``max_bumps_without_progress``
    skip_after_bumps = 3
    max_bumps_without_progress = 8

    def __init__(
        self,
        mission: Mission,
        plan: Plan,
        out_dir: str | Path | None,
        *,
        figures: bool = True,
        registry: Registry | None = None,
        robot: Robot | None = None,
        slam: Slam | None = None,
        controller: Controller | None = None,
    ) -> None:
        self.mission = mission
        self.plan = plan
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.figures = figures
        self.registry = registry
        self.robot, self.slam, self.controller = robot, slam, controller
        self.online = mission.online
        self.rows: list[tuple[float, ...]] = []
        self.cte: list[float] = []
        self.bumps = 0
        self.skipped_legs = 0
        self.notes: list[str] = []
        self._writer: TrajectoryWriter | None = None

    # ----- setup -------------------------------------------------------------------------

    def build(self) -> None:
        """Instantiate the plugins the caller did not give and configure the robot."""
        from covplan.planner import instantiate

        if self.registry is None and None in (self.robot, self.slam, self.controller):
            from covplan.plugins import default_registry

            self.registry = default_registry()
        if self.robot is None:
            self.robot = instantiate(self.mission, "robot", self.registry)  # type: ignore[assignment]
        if self.slam is None:
            self.slam = instantiate(self.mission, "slam", self.registry)  # type: ignore[assignment]
        if self.controller is None:
            self.controller = instantiate(self.mission, "controller", self.registry)  # type: ignore[assignment]
        self.world = mission_world(self.mission, self.plan)
        self.start = start_pose(self.plan)
        self._configure_robot()

    def _configure_robot(self) -> None:
        """``configure(world, start, seed)``, plus ``radius=`` (core robot.radius) if it takes it."""
        kwargs: dict[str, Any] = {}
        try:
            params = inspect.signature(self.robot.configure).parameters
            if "radius" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
                kwargs["radius"] = self.mission.robot.radius
        except (TypeError, ValueError):
            pass
        self.robot.configure(self.world, self.start, self.mission.seed, **kwargs)

    def begin(self) -> None:
        """Reset SLAM and the controller, open the trajectory file (robot already connected)."""
        self.slam.reset(self.start, self.mission.seed)
        self.controller.reset(self.plan.path)
        self._writer = TrajectoryWriter(self.out_dir / "trajectory.csv" if self.out_dir else None)
        self.t0 = self.robot.now()
        self.wall0 = time.perf_counter()
        self._last_correct = -math.inf
        self._recover_until = -math.inf
        self._recover_turn_until = -math.inf
        self._recover_turn_dir = 0.0
        self._bumped = False
        self._bumps_here = 0
        self._progress_at_bump = -math.inf
        self._record(0.0, 0.0)

    # ----- one control period ------------------------------------------------------------

    def step(self) -> str | None:
        """Command, drive ``dt``, sense, record, check. Returns a stop reason or None."""
        if self.controller.done:
            return "finished"
        v, w = self.command()
        self.robot.drive(v, w)
        self.robot.wait(self.online.dt)
        self.sense()
        self._record(v, w)
        self.check_health()
        return self.stop_reason()

    def command(self) -> tuple[float, float]:
        """(v, omega) from the controller, or a back-off while recovering from a bump."""
        pose = self.slam.pose
        now = self.robot.now()
        if now < self._recover_until:
            return -self.recovery_speed, 0.0
        if now < self._recover_turn_until:
            return 0.0, self._recover_turn_dir * self.recovery_omega
        v, w = self.controller.command(pose)
        self.cte.append(float(self.controller.cross_track_error))
        return v, w

    def sense(self) -> None:
        """Odometry into ``slam.predict``; the newest scan into ``slam.correct`` when due."""
        self.slam.predict(self.robot.read_odometry())
        scan = self.robot.read_scan()
        if scan is not None and scan.t - self._last_correct >= self.online.scan_period - 1e-9:
            self.slam.correct(scan)
            self._last_correct = scan.t

    def check_health(self) -> None:
        """Raise RobotFault on reported faults; start a back-off on a new bump."""
        h = self.robot.health()
        if h.faults:
            raise RobotFault("; ".join(h.faults))
        bumped = h.bumper_left or h.bumper_right
        if bumped and not self._bumped:
            self.on_bump(h.bumper_left, h.bumper_right)
        self._bumped = bumped

    def on_bump(self, left: bool = True, right: bool = True) -> None:
        """Count the bump; schedule a back-off and a turn away from the bumped side."""
        self.bumps += 1
        progress = getattr(self.controller, "progress", None)
        if progress is not None and progress <= self._progress_at_bump + 0.1:
            self._bumps_here += 1
        else:
            self._bumps_here = 1
            self._progress_at_bump = progress if progress is not None else -math.inf
        self._recover_until = self.robot.now() + self.recovery_time
        skip = getattr(self.controller, "skip_leg", None)
        if skip is not None and self._bumps_here >= self.skip_after_bumps:
            self.skipped_legs += 1
            self.notes.append(f"t={self.robot.now():.1f} s: skipped an unreachable leg after {self._bumps_here} bumps")
            skip()
            self._bumps_here = 0
            self._progress_at_bump = getattr(self.controller, "progress", -math.inf)
        self._recover_turn_dir = 0.0 if left == right else (-1.0 if left else 1.0)
        turn = self.recovery_turn / self.recovery_omega if self._recover_turn_dir else 0.0
        self._recover_turn_until = self._recover_until + turn

    def stop_reason(self) -> str | None:
        if self.controller.done:
            return "finished"
        elapsed = self.robot.now() - self.t0
        if elapsed >= self.online.max_duration:
            return f"time budget ({self.online.max_duration:g} s)"
        if self.online.max_distance is not None and self.driven_length() >= self.online.max_distance:
            return f"distance budget ({self.online.max_distance:g} m)"
        if self._bumps_here >= self.max_bumps_without_progress:
            return f"stuck ({self._bumps_here} bumps without progress)"
        return None

    # ----- recording ---------------------------------------------------------------------

    def _record(self, v: float, w: float) -> None:
        t = self.robot.now() - self.t0
        tp = self.robot.true_pose()
        e = self.slam.pose
        nan = math.nan
        row = (
            t,
            tp.x if tp else nan, tp.y if tp else nan, tp.theta if tp else nan,
            e.x, e.y, e.theta, v, w,
        )
        row = tuple(float(x) for x in row)
        self.rows.append(row)
        if self._writer is not None:
            self._writer.write(row)

    def trajectory(self) -> np.ndarray:
        return np.asarray(self.rows, dtype=float).reshape(-1, len(TRAJECTORY_COLUMNS))

    def driven_length(self) -> float:
        """Metres driven: from ground truth where there is some, else from the estimate."""
        if len(self.rows) < 2:
            return 0.0
        tr = self.trajectory()
        xy = tr[:, 1:3] if np.isfinite(tr[:, 1]).all() else tr[:, 4:6]
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())

    # ----- results -----------------------------------------------------------------------

    def metrics(self, reason: str) -> dict[str, Any]:
        tr = self.trajectory()
        m: dict[str, Any] = {
            "driven_length_m": self.driven_length(),
            "duration_s": float(tr[-1, 0]) if len(tr) else 0.0,
            "wall_time_s": time.perf_counter() - self.wall0 if hasattr(self, "wall0") else 0.0,
            "cross_track_rms_m": float(np.sqrt(np.mean(np.square(self.cte)))) if self.cte else None,
            "cross_track_max_m": float(np.max(self.cte)) if self.cte else None,
            "collisions": int(getattr(self.robot, "collisions", self.bumps)),
            "skipped_legs": self.skipped_legs,
            "ate_rmse_m": None,
            "run_completed": reason == "finished",
            "stop_reason": reason,
        }
        length = getattr(self.controller, "length", None)
        progress = getattr(self.controller, "progress", None)
        if length and progress is not None:
            m["path_progress_ratio"] = float(progress) / float(length)
        if len(tr) and np.isfinite(tr[:, 1]).all():
            err = np.hypot(tr[:, 1] - tr[:, 4], tr[:, 2] - tr[:, 5])
            m["ate_rmse_m"] = float(np.sqrt(np.mean(err**2)))
        return m

    def finish(self, reason: str) -> RunResult:
        """Close the trajectory, merge the metrics into metrics.json, draw the figure."""
        if self._writer is not None:
            self._writer.close()
        metrics = self.metrics(reason)
        if self.out_dir is not None:
            merged: dict[str, Any] = {}
            mpath = self.out_dir / "metrics.json"
            if mpath.exists():
                try:
                    merged = json.loads(mpath.read_text(encoding="utf-8"))
                except (OSError, json.JSONDecodeError):
                    merged = {}
            merged.update(metrics)
            write_metrics(self.out_dir, merged)
            if self.figures and len(self.rows) > 1:
                try:
                    self.draw(self.out_dir / "figures" / "driven.png")
                except Exception as exc:  # noqa: BLE001 - a figure must not lose a run
                    self.notes.append(f"figure not drawn: {exc}")
        grid = None
        if self.slam is not None:
            try:
                grid = self.slam.occupancy_grid()
            except Exception as exc:  # noqa: BLE001
                self.notes.append(f"no SLAM map: {exc}")
        return RunResult(metrics, self.out_dir, self.trajectory(), grid, reason, self.notes)

    def draw(self, path: Path) -> None:
        """Planned vs driven (true and estimated) path over the area (and the true world)."""
        import matplotlib.pyplot as plt
        from covplan.figures import _axes, _draw_polygon

        fig, ax = _axes(f"{self.mission.name}: planned vs driven")
        _draw_polygon(ax, self.plan.area, label="area")
        world = getattr(self, "world", None)
        if world is not None and not world.equals(self.plan.area):
            _draw_polygon(ax, world, face="none", edge="#b22222", lw=1.0, label="true world")
        p = self.plan.path
        ax.plot(p[:, 0], p[:, 1], color="#888888", lw=0.8, label="planned")
        tr = self.trajectory()
        if np.isfinite(tr[:, 1]).all():
            ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=1.2, label="driven (true)")
        ax.plot(tr[:, 4], tr[:, 5], color="#ff7f0e", lw=1.0, ls="--", label="estimated")
        ax.plot([self.start.x], [self.start.y], "go", ms=5, label="start")
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
        plt.close(fig)

    # ----- the whole run -----------------------------------------------------------------

    def run(self) -> RunResult:
        self.build()
        reason = "error"
        error: BaseException | None = None
        try:
            with self.robot:
                self.begin()
                try:
                    r = None
                    while r is None:
                        r = self.step()
                    reason = r
                finally:
                    self.robot.stop()
        except RobotFault as exc:
            error, reason = exc, f"robot fault: {exc}"
        except KeyboardInterrupt as exc:
            error, reason = exc, "interrupted"
        finally:
            result = self.finish(reason)
        if error is not None:
            raise error
        return result


def run_online(
    mission: Mission,
    plan: Plan,
    out_dir: str | Path | None,
    figures: bool = True,
    *,
    registry: Registry | None = None,
) -> RunResult:
    """Drive ``plan`` with the mission's robot, SLAM and controller; see :class:`CoverageLoop`."""
    return CoverageLoop(mission, plan, out_dir, figures=figures, registry=registry).run()
