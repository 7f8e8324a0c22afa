"""What an online run leaves behind: ``trajectory.csv`` (written row by row, so a crash keeps what
was driven), the metrics merged into ``metrics.json``, ``coverage.csv``, ``replans.json``,
``events.json``, the SLAM map, the TUM files and the figures (:mod:`covplan.online.figures`)."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from covplan.frames import IDENTITY, PlanningFrame
from covplan.mission import Mission
from covplan.online.world import coverable_area, footprint_contacts
from covplan.outputs import write_metrics
from covplan.types import Plan, Pose2D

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

    @property
    def target_met(self) -> bool:
        """The run reached its target: the coverage target, or nothing reachable left worth a
        sweep. False for a run that ended short, on a fault or interrupted."""
        return bool(self.metrics.get("target_met", False))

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
        cov = [f"coverage estimated {m.get('coverage_ratio_estimated', float('nan')):.3f}"]
        if m.get("coverage_ratio_actual") is not None:
            cov.append(f"true {m['coverage_ratio_actual']:.3f}")
        if m.get("coverage_ratio_reachable") is not None:
            cov.append(f"true of the reachable {m['coverage_ratio_reachable']:.3f}")
        parts.append(", ".join(cov))
        beyond = m.get("unreachable_m2")
        if isinstance(beyond, float) and beyond >= 0.01:
            # what the run's own account leaves out of the coverage it owes: said, not hidden
            parts.append(f"{beyond:.2f} m^2 of the area counted unreachable (behind obstacles, or passages the "
                         "robot cannot pass)")
        parts.append(f"stop: {self.stop_reason}")
        return "ran " + ", ".join(parts)


class TrajectoryWriter:
    """``trajectory.csv``, one row per control period, flushed as it is written."""

    def __init__(self, path: Path | None, frame: PlanningFrame = IDENTITY) -> None:
        self.path = path
        self.frame = frame  # rows are planning-frame poses; the file is in the caller's frame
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
        if not self.frame.is_identity:
            xy, th = self.frame.poses_to_output(np.array([row[1:3], row[4:6]]), np.array([row[3], row[6]]))
            row = (row[0], *xy[0], th[0], *xy[1], th[1], *row[7:])
        digits = (3, 4, 4, 5, 4, 4, 5, 4, 4)
        self._f.write(",".join(self._fmt(v, d) for v, d in zip(row, digits, strict=True)) + "\n")
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None



@dataclass
class RunLogs:
    """The parts' event logs, as ``events.json`` lists them."""

    replans: list[dict[str, Any]]
    area_updates: list[dict[str, Any]]
    corrections: list[dict[str, Any]]
    route_cuts: list[dict[str, Any]]
    trajectory_corrections: list[dict[str, Any]]
    bumps: list[dict[str, Any]]
    guard: list[dict[str, Any]]
    skips: list[dict[str, Any]]


class Recorder:
    """The run's record (one row per control period, the cross-track errors, the notes) and, at
    the end, its metrics and every output file. ``notes`` is shared: every part adds to it."""

    def __init__(self, mission: Mission, plan: Plan, out_dir: Path | None, figures: bool,
                 notes: list[str]) -> None:
        self.mission, self.plan, self.out_dir, self.figures = mission, plan, out_dir, figures
        self.notes = notes
        self.rows: list[tuple[float, ...]] = []
        self.cte: list[float] = []
        #: per period, metres between the pose the follower steers by and the true pose
        self.follow_errors: list[float] = []
        self.wall0: float | None = None
        self._writer: TrajectoryWriter | None = None

    def open(self) -> None:
        """Open ``trajectory.csv`` and start the wall clock."""
        self._writer = TrajectoryWriter(self.out_dir / "trajectory.csv" if self.out_dir else None, self.plan.frame)
        self.wall0 = time.perf_counter()

    def record(self, t: float, true: Pose2D | None, est: Pose2D, v: float, w: float,
               follow: Pose2D | None = None) -> None:
        nan = math.nan
        if true is not None and follow is not None:
            self.follow_errors.append(math.hypot(follow.x - true.x, follow.y - true.y))
        row = (
            t,
            true.x if true else nan, true.y if true else nan, true.theta if true else nan,
            est.x, est.y, est.theta, v, w,
        )
        row = tuple(float(x) for x in row)
        self.rows.append(row)
        if self._writer is not None:
            self._writer.write(row)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()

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

    def metrics(self, reason: str, *, collisions: int, skipped_legs: int, outcome: dict[str, Any],
                progress: float | None, length: float | None) -> dict[str, Any]:
        """The drive's metrics and the run's outcome (the parts' own metrics follow them)."""
        tr = self.trajectory()
        m: dict[str, Any] = {
            "driven_length_m": self.driven_length(),
            "duration_s": float(tr[-1, 0]) if len(tr) else 0.0,
            "wall_time_s": time.perf_counter() - self.wall0 if self.wall0 is not None else 0.0,
            "cross_track_rms_m": float(np.sqrt(np.mean(np.square(self.cte)))) if self.cte else None,
            "cross_track_max_m": float(np.max(self.cte)) if self.cte else None,
            "collisions": int(collisions),
            "skipped_legs": skipped_legs,
            "ate_rmse_m": None,
            "run_completed": reason == "finished",
            "stop_reason": reason,
        }
        outcome = dict(outcome)
        if reason.startswith("robot fault"):
            outcome = {"run_outcome": "robot fault", "target_met": False}
        elif reason == "interrupted":
            outcome = {"run_outcome": "interrupted", "target_met": False}
        elif not outcome:
            outcome = {"run_outcome": "short", "target_met": False}
        m.update(outcome)
        if length and progress is not None:
            m["path_progress_ratio"] = float(progress) / float(length)
        if len(tr) and np.isfinite(tr[:, 1]).all():
            err = np.hypot(tr[:, 1] - tr[:, 4], tr[:, 2] - tr[:, 5])
            m["ate_rmse_m"] = float(np.sqrt(np.mean(err**2)))
        return m

    def ground_truth_metrics(self, world, start: Pose2D) -> dict[str, Any]:
        """Where ground truth exists: the true coverage (of the world, and of what the robot can
        cover of it), the overlap, the footprint's contacts and the loop-closure error."""
        m: dict[str, Any] = {
            "coverage_ratio_actual": None,
            "overlap_ratio_actual": None,
            "loop_closure_error_m": None,
            "loop_closure_error_deg": None,
        }
        tr = self.trajectory()
        if not len(tr) or not np.isfinite(tr[:, 1]).all():
            return m
        if self.follow_errors:  # the pose the route is followed and the coverage swept by
            m["follow_error_rmse_m"] = float(np.sqrt(np.mean(np.square(self.follow_errors))))
        from covplan.area_update import reachable_component
        from covplan.metrics import swath

        width, radius = self.mission.robot.coverage_width, self.mission.robot.radius
        reach = reachable_component(world, np.array([start.x, start.y])) or world
        xy = tr[:, 1:3]
        keep = np.concatenate(([True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-4))
        xy = xy[keep]
        if len(xy) >= 2:
            sw = swath(xy, width)
            inside = sw.intersection(reach).area
            m["coverage_ratio_actual"] = inside / reach.area
            driven = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
            m["overlap_ratio_actual"] = max(0.0, driven * width - sw.area) / reach.area
            try:
                coverable = coverable_area(world, np.array([start.x, start.y]), radius, width)
                if coverable is not None and coverable.area > 0:
                    m["coverable_area_m2"] = coverable.area
                    m["coverage_ratio_reachable"] = min(1.0, sw.intersection(coverable).area / coverable.area)
            except Exception as exc:  # noqa: BLE001 - a metric must not lose a run
                self.notes.append(f"coverage of the reachable area not measured: {exc}")
        try:
            m.update(footprint_contacts(world, xy, radius))
        except Exception as exc:  # noqa: BLE001
            self.notes.append(f"footprint contacts not measured: {exc}")
        home = np.array([start.x, start.y])
        if np.linalg.norm(tr[-1, 1:3] - home) < 1.0:
            m["loop_closure_error_m"] = float(np.hypot(tr[-1, 1] - tr[-1, 4], tr[-1, 2] - tr[-1, 5]))
            m["loop_closure_error_deg"] = float(abs(math.degrees(
                (tr[-1, 3] - tr[-1, 6] + math.pi) % (2 * math.pi) - math.pi)))
        return m

    def never_began(self, reason: str) -> None:
        """A run that stopped before its first control period: close what is open and say why
        in metrics.json (the plan's outputs stay as written)."""
        self.close()
        if self.out_dir is not None:
            _merge_metrics(self.out_dir, {"stop_reason": reason, "run_outcome": "never began",
                                          "target_met": False, "driven_length_m": 0.0})

    def finish(self, reason: str, metrics: dict[str, Any], *, logs: RunLogs, coverage, slam, world,
               start: Pose2D) -> RunResult:
        """Merge the metrics into metrics.json, write the outputs, draw the figures."""
        if self.out_dir is not None:
            _merge_metrics(self.out_dir, metrics)
            from covplan.tum import write_run_tum

            write_run_tum(self.out_dir, self.trajectory())  # TUM files for evo & co.
            self.write_outputs(logs, coverage, slam, start)
            if self.figures and len(self.rows) > 1:
                try:
                    from covplan.online.figures import draw_driven

                    draw_driven(self.out_dir / "figures" / "driven.png", self.mission.name, self.plan,
                                world, self.trajectory(), start)
                except Exception as exc:  # noqa: BLE001 - a figure must not lose a run
                    self.notes.append(f"figure not drawn: {exc}")
        grid = None
        if slam is not None:
            try:
                grid = slam.occupancy_grid()
            except Exception as exc:  # noqa: BLE001
                self.notes.append(f"no SLAM map: {exc}")
        return RunResult(metrics, self.out_dir, self.trajectory(), grid, reason, self.notes)

    def write_outputs(self, logs: RunLogs, coverage, slam, start: Pose2D) -> None:
        """coverage.csv, replans.json, events.json, the SLAM map and the online figures."""
        from covplan.outputs import atomic_write_json, atomic_write_text

        assert self.out_dir is not None
        hist = coverage.history
        step = max(1, len(hist) // 5000)
        target = coverage.target_area or 1.0
        lines = ["t,covered_ratio,covered_m2"] + [f"{t:.2f},{a / target:.5f},{a:.4f}" for t, a in hist[::step]]
        atomic_write_text(self.out_dir / "coverage.csv", "\n".join(lines) + "\n")
        frame = self.plan.frame
        poses = ("pose", "est", "true", "follow")  # in the caller's frame, as trajectory.csv
        replans = frame.records_to_output(logs.replans, poses)
        atomic_write_json(self.out_dir / "replans.json", replans)
        atomic_write_json(self.out_dir / "events.json", {
            "replans": replans, "area_updates": logs.area_updates, "sweep_corrections": logs.corrections,
            "route_cuts": logs.route_cuts, "trajectory_corrections": logs.trajectory_corrections,
            "bumps": frame.records_to_output(logs.bumps, poses),
            "guard": frame.records_to_output(logs.guard, poses),
            "skips": frame.records_to_output(logs.skips, poses), "notes": self.notes})
        grid = None
        try:
            grid = slam.occupancy_grid()
            moved = frame.origin != (0.0, 0.0) and frame.yaw == 0.0 and frame.unit == 1.0
            out_grid = dataclasses.replace(  # in the caller's frame, as trajectory.csv
                grid, origin=tuple(float(v) for v in np.add(grid.origin, frame.origin))) if moved else grid
            out_grid.save_ros(self.out_dir / "map.yaml")
        except Exception as exc:  # noqa: BLE001 - keep the run without a map
            self.notes.append(f"no SLAM map written: {exc}")
        if self.figures and len(self.rows) > 1:
            try:
                from covplan.online.figures import draw_coverage, draw_events, draw_map

                name, tr, fig = self.mission.name, self.trajectory(), self.out_dir / "figures"
                draw_map(fig / "trajectories.png", name, grid, tr, logs.replans, start)
                draw_coverage(fig / "coverage.png", name, coverage, logs.replans)
                draw_events(fig / "events.png", name, self.plan.area, tr, coverage, logs)
            except Exception as exc:  # noqa: BLE001 - a figure must not lose a run
                self.notes.append(f"online figures not drawn: {exc}")


def _merge_metrics(out_dir: Path, metrics: dict[str, Any]) -> None:
    """Merge ``metrics`` into out_dir/metrics.json (the plan's metrics are already there)."""
    mpath = out_dir / "metrics.json"
    merged: dict[str, Any] = {}
    if mpath.exists():
        try:
            merged = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            merged = {}
    merged.update(metrics)
    write_metrics(out_dir, merged)
