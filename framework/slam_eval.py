"""Offline SLAM evaluation on CARMEN logs with the relation-based metric of Kummerle et al. 2009.

* :func:`read_carmen` reads ``FLASER`` / ``ODOM`` lines (any beam count), drops no-return ranges
  (the sensor maximum and zeros become ``nan``) and sorts the records by ``ipc_timestamp``.
* :func:`read_relations` reads ``timestamp_i timestamp_j dx dy dz droll dpitch dyaw`` lines.
* :func:`relation_errors` / :func:`relation_metrics`: for every relation, the estimated relative
  pose ``delta = x_i (-) x_j`` (pose j in i's frame, timestamps matched to the nearest scan) against
  the given ``delta*``; the error is ``e = delta* (-)^-1 delta``, i.e. ``delta`` expressed in the frame
  of ``delta*``; the translational error is ``|e.xy|``, the rotational ``|wrap(e.theta)|``; the metric
  reports mean and (population) standard deviation of both absolute errors.
* :func:`read_log` reads a CARMEN log or a ROS 1/2 bag (:mod:`covplan.rosbag_io`) into the same
  records, so everything after it is the same for both.
* :func:`run_slam_eval` runs a SLAM plugin over a log and writes metrics, trajectory (CSV and
  TUM) and map.

The filter is driven by the *laser* pose of each ``FLASER`` record (``x y theta``): odometry
increments are taken between consecutive laser poses, so the estimated trajectory is the laser's,
which is what the relations refer to. (Where the laser sits at the robot's centre, the laser pose
equals the odometry pose.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from covplan.errors import MissionError
from covplan.types import Odometry, Pose2D, Scan, wrap_angle


@dataclass
class LaserRecord:
    """One ``FLASER`` line: ranges (``nan`` = no return), laser pose, odometry pose, timestamp."""

    t: float
    angles: np.ndarray
    ranges: np.ndarray
    max_range: float
    laser_pose: Pose2D
    odom_pose: Pose2D
    logger_t: float

    def scan(self) -> Scan:
        return Scan(self.t, self.angles, self.ranges, self.max_range)


@dataclass
class OdomRecord:
    """One ``ODOM`` line."""

    t: float
    pose: Pose2D
    tv: float
    rv: float


@dataclass
class CarmenLog:
    """A CARMEN log: laser records and odometry records, each sorted by ipc timestamp."""

    scans: list[LaserRecord]
    odometry: list[OdomRecord] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)
    #: a reference trajectory of the robot, rows (t, x, y, theta), where the source has one
    truth: np.ndarray | None = None

    @property
    def times(self) -> np.ndarray:
        return np.array([s.t for s in self.scans], dtype=float)

    @property
    def duration(self) -> float:
        return float(self.scans[-1].t - self.scans[0].t) if len(self.scans) > 1 else 0.0


def _beam_angles(n: int) -> np.ndarray:
    return -math.pi / 2 + np.arange(n) * (math.pi / (n - 1)) if n > 1 else np.zeros(n)


def read_carmen(path: str | Path, max_range: float | None = None) -> CarmenLog:
    """Read a CARMEN log (``.clf``/``.log``, optionally ``.gz``).

    ``max_range`` is the no-return value; by default ``PARAM robot_front_laser_max`` where present,
    else the largest range of the log when it recurs and lies 20 % beyond every other range (a
    sentinel such as 81.91 m), else none. Ranges at or
    above it, and ranges <= 0, become ``nan``.
    """
    import gzip

    path = Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    raw: list[tuple[float, np.ndarray, Pose2D, Pose2D, float]] = []
    odom: list[OdomRecord] = []
    params: dict[str, str] = {}
    try:
        with opener(path, "rt") as f:  # type: ignore[operator]
            for lineno, line in enumerate(f, 1):
                parts = line.split()
                if not parts or parts[0].startswith("#"):
                    continue
                try:
                    if parts[0] == "FLASER":
                        n = int(parts[1])
                        r = np.array(parts[2 : 2 + n], dtype=float)
                        v = [float(x) for x in parts[2 + n : 8 + n]]
                        ts = float(parts[8 + n])
                        lt = float(parts[10 + n]) if len(parts) > 10 + n else ts
                        raw.append((ts, r, Pose2D(*v[:3]), Pose2D(*v[3:6]), lt))
                    elif parts[0] == "ODOM":
                        v = [float(x) for x in parts[1:7]]
                        odom.append(OdomRecord(float(parts[7]), Pose2D(*v[:3]), v[3], v[4]))
                    elif parts[0] == "PARAM" and len(parts) >= 3:
                        params[parts[1]] = parts[2]
                except (ValueError, IndexError):
                    raise MissionError(f"malformed {parts[0]} record", file=path, line=lineno) from None
    except OSError as exc:
        raise MissionError(f"cannot read the log: {exc}", file=path) from None
    if not raw:
        raise MissionError("no FLASER records in the log", file=path)
    if max_range is None:
        for key in ("robot_front_laser_max", "laser_front_laser_max_range"):
            if key in params:
                try:
                    max_range = float(params[key])
                    break
                except ValueError:
                    pass
    if max_range is None:
        allr = np.concatenate([r[1] for r in raw])
        top = float(allr.max())
        below = allr[allr < top - 1e-6]
        recurs = np.count_nonzero(np.abs(allr - top) < 1e-6) >= 2
        # a sentinel: the largest value, recurring, and well beyond every real return
        max_range = top if recurs and len(below) and top >= 1.2 * float(below.max()) else math.inf
    scans = []
    angle_cache: dict[int, np.ndarray] = {}
    for ts, r, lp, op, lt in raw:
        r = r.copy()
        r[(r <= 0.0) | (r >= max_range - 1e-3)] = np.nan
        n = len(r)
        if n not in angle_cache:
            angle_cache[n] = _beam_angles(n)
        finite_max = max_range if math.isfinite(max_range) else float(np.nanmax(r, initial=0.0)) + 1.0
        scans.append(LaserRecord(ts, angle_cache[n], r, finite_max, lp, op, lt))
    scans.sort(key=lambda s: s.t)
    odom.sort(key=lambda o: o.t)
    return CarmenLog(scans, odom, params)


def read_log(path: str | Path, topics: Any = None) -> CarmenLog:
    """A CARMEN log, or a ROS bag (``.bag`` file or ROS 2 bag folder) read with ``topics``
    (a :class:`covplan.rosbag_io.BagTopics`, or a dict of its fields)."""
    from covplan.rosbag_io import BagTopics, is_bag, read_bag

    if is_bag(path):
        if isinstance(topics, dict):
            topics = BagTopics(**topics)
        return read_bag(path, topics)
    given = topics.model_fields_set if isinstance(topics, BagTopics) else {
        k for k, v in (topics or {}).items() if v is not None}
    if given:
        raise MissionError(f"{', '.join(sorted(given))}: options of ROS bags, not of a CARMEN log",
                           file=Path(path))
    return read_carmen(path)


def portion(log: CarmenLog, max_scans: int | None) -> CarmenLog:
    """The first ``max_scans`` scans of a log (all where None)."""
    if max_scans is None or max_scans >= len(log.scans):
        return log
    if max_scans < 1:
        raise MissionError("the portion needs at least one scan")
    scans = log.scans[:max_scans]
    t1 = scans[-1].t
    truth = None if log.truth is None else log.truth[log.truth[:, 0] <= t1 + 1e-6]
    return CarmenLog(scans, [o for o in log.odometry if o.t <= t1], dict(log.params), truth)


def relations_within(relations: np.ndarray, times: np.ndarray, tolerance: float = 1e-3) -> np.ndarray:
    """The relations whose two stamps both lie within the scans' time span (give or take
    ``tolerance`` s): on a portion of a log, the others would be matched to its end scans."""
    rel = np.asarray(relations, dtype=float).reshape(-1, 5)
    if not len(times):
        return rel[:0]
    lo, hi = float(np.min(times)) - tolerance, float(np.max(times)) + tolerance
    keep = (rel[:, 0] >= lo) & (rel[:, 0] <= hi) & (rel[:, 1] >= lo) & (rel[:, 1] <= hi)
    return rel[keep]


def read_relations(path: str | Path) -> np.ndarray:
    """Relations as an (m, 5) array: t_i, t_j, dx, dy, dyaw (frame of pose i)."""
    rows = []
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MissionError(f"cannot read the relations: {exc}", file=path) from None
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        try:
            v = [float(x) for x in parts[:8]]
        except ValueError:
            raise MissionError("malformed relation", file=path, line=lineno) from None
        if len(v) < 8:
            raise MissionError("a relation needs 8 numbers", file=path, line=lineno)
        rows.append((v[0], v[1], v[2], v[3], v[7]))
    return np.array(rows, dtype=float).reshape(-1, 5)


def nearest_indices(times: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Index of the nearest entry of sorted ``times`` for every query time."""
    times = np.asarray(times, dtype=float)
    idx = np.clip(np.searchsorted(times, query), 1, len(times) - 1)
    left = times[idx - 1]
    right = times[idx]
    return np.where(np.abs(query - left) <= np.abs(right - query), idx - 1, idx)


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise pose of b in a's frame for (n, 3) arrays."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])))


def relation_errors(trajectory: np.ndarray, relations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute translational (m) and rotational (rad) errors per relation.

    ``trajectory`` rows are (t, x, y, theta) sorted by t; ``relations`` rows (t_i, t_j, dx, dy, dyaw).
    """
    traj = np.asarray(trajectory, dtype=float)
    rel = np.asarray(relations, dtype=float).reshape(-1, 5)
    i = nearest_indices(traj[:, 0], rel[:, 0])
    j = nearest_indices(traj[:, 0], rel[:, 1])
    est = _between(traj[i, 1:4], traj[j, 1:4])
    err = _between(rel[:, 2:5], est)
    return np.hypot(err[:, 0], err[:, 1]), np.abs(wrap_angle(err[:, 2]))


def relation_metrics(trajectory: np.ndarray, relations: np.ndarray) -> dict[str, float]:
    """Mean/std of the absolute (and squared) relation errors; rotations in degrees."""
    et, er = relation_errors(trajectory, relations)
    erd = np.degrees(er)
    return {
        "relation_trans_mean_m": float(et.mean()) if len(et) else math.nan,
        "relation_trans_std_m": float(et.std()) if len(et) else math.nan,
        "relation_rot_mean_deg": float(erd.mean()) if len(et) else math.nan,
        "relation_rot_std_deg": float(erd.std()) if len(et) else math.nan,
        "relation_trans_sq_mean_m2": float((et**2).mean()) if len(et) else math.nan,
        "relation_rot_sq_mean_deg2": float((erd**2).mean()) if len(et) else math.nan,
        "n_relations": int(len(et)),
    }


def odometry_trajectory(log: CarmenLog) -> np.ndarray:
    """The raw laser-pose trajectory of a log, rows (t, x, y, theta)."""
    return np.array([(s.t, s.laser_pose.x, s.laser_pose.y, s.laser_pose.theta) for s in log.scans])


def run_slam(log: CarmenLog, slam: Any, seed: int = 0, progress: bool = False) -> np.ndarray:
    """Feed a SLAM plugin with a log; returns one (t, x, y, theta) row per scan (its final estimate)."""
    first = log.scans[0]
    slam.reset(first.laser_pose, seed)
    prev = first.laser_pose
    it = log.scans
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=getattr(slam, "name", "slam"), unit="scan")
    for rec in it:
        slam.predict(Odometry(rec.t, prev.between(rec.laser_pose)))
        prev = rec.laser_pose
        slam.correct(rec.scan())
    traj = np.asarray(slam.trajectory(), dtype=float).reshape(-1, 4)
    if len(traj) != len(log.scans):  # a plugin keeping fewer rows: sample its trajectory
        idx = nearest_indices(traj[:, 0], log.times) if len(traj) > 1 else np.zeros(len(log.scans), int)
        traj = np.column_stack((log.times, traj[idx, 1:4]))
    return traj


def run_slam_eval(
    log: str | Path,
    relations: str | Path | None,
    slam_name: str,
    options: dict[str, Any] | None = None,
    out_dir: str | Path | None = None,
    seed: int = 0,
    progress: bool = False,
    *,
    topics: Any = None,
    max_scans: int | None = None,
    truth: str | Path | None = None,
) -> dict[str, Any]:
    """Run SLAM plugin ``slam_name`` (options validated by its ``Params``) over ``log`` (a CARMEN
    log or a ROS bag, see :func:`read_log`; its first ``max_scans`` scans where given), score it
    against ``relations`` (those within the scans' time span) and write ``metrics.json``,
    ``trajectory.csv``, ``trajectory.tum``, ``odometry.tum`` and the map into ``out_dir``.

    With a ground truth (``truth``, a TUM file, or the bag's ``truth_topic``) it also writes
    ``truth.tum`` and scores the estimate like evo: ``ate_rmse_m`` after an SE(3) Umeyama
    alignment (evo ``ape -a``: the truth's frame is not the odometry's), ``ate_unaligned_rmse_m``
    (evo ``ape``), ``rpe_trans_rmse_m`` / ``rpe_rot_rmse_deg`` (evo ``rpe``, delta 1 frame).
    """
    params, slam = _slam_plugin(slam_name, options)
    data = portion(read_log(log, topics), max_scans)
    t0 = time.perf_counter()
    traj = run_slam(data, slam, seed=seed, progress=progress)
    wall = time.perf_counter() - t0
    metrics: dict[str, Any] = {}
    if relations is not None:
        rel = read_relations(relations)
        if max_scans is not None:
            rel = relations_within(rel, data.times)
        metrics.update(relation_metrics(traj, rel))
    metrics.update(_run_facts(slam_name, log, data, wall, params))
    reference = data.truth
    if truth is not None:
        from covplan.tum import read_tum, tum_to_planar

        reference = tum_to_planar(read_tum(truth))
    if reference is not None:
        metrics.update(truth_metrics(reference, traj))
    if data.params.get("source") == "rosbag":
        metrics["bag_topics"] = {k: data.params[k] for k in ("scan_topic", "odometry", "odometry_kind")}
    if max_scans is not None:
        metrics["max_scans"] = max_scans
    stats = getattr(slam, "stats", None)
    if callable(stats):  # a plugin's own counters (a pose graph's loop closures, ...)
        metrics["slam_stats"] = stats()
    if out_dir is not None:
        write_slam_outputs(Path(out_dir), traj, slam.occupancy_grid(), metrics, odometry_trajectory(data))
        if reference is not None:
            from covplan.tum import write_tum

            write_tum(Path(out_dir) / "truth.tum", reference)
    return metrics


def _slam_plugin(slam_name: str, options: dict[str, Any] | None) -> tuple[Any, Any]:
    """(params, plugin) of the installed SLAM plugin ``slam_name``; PluginError on invalid options."""
    from pydantic import ValidationError

    from covplan.errors import PluginError
    from covplan.plugins import default_registry

    entry = default_registry().get("slam", slam_name)
    try:
        params = entry.cls.Params(**(options or {}))
    except ValidationError as exc:
        msgs = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise PluginError(f"invalid options for slam plugin '{slam_name}': {msgs}") from None
    return params, entry.cls(params)


def _run_facts(slam_name: str, log: str | Path, data: CarmenLog, wall: float, params: Any) -> dict[str, Any]:
    """What was run on what, and how fast: the plugin, its options, the log, the wall time."""
    facts: dict[str, Any] = {
        "slam": slam_name,
        "log": str(log),
        "log_format": "rosbag" if data.params.get("source") == "rosbag" else "carmen",
        "n_scans": len(data.scans),
        "wall_time_s": wall,
        "log_duration_s": data.duration,
        "realtime_factor": data.duration / wall if wall > 0 else math.inf,
        "options": params.model_dump(),
    }
    for key in ("particles", "delta"):
        if hasattr(params, key):
            facts[key] = getattr(params, key)
    return facts


def truth_metrics(reference: np.ndarray, traj: np.ndarray, max_diff: float = 0.01) -> dict[str, Any]:
    """ATE (SE(3)-aligned and not) and RPE (delta 1) of planar ``traj`` against planar
    ``reference``, matched by stamp within ``max_diff`` s (see :mod:`covplan.tum`)."""
    from covplan.tum import ate, planar_to_tum, rpe

    ref, est = planar_to_tum(reference), planar_to_tum(traj)
    try:
        aligned = ate(ref, est, "se3", max_diff)
        plain = ate(ref, est, "none", max_diff)
        rel = rpe(ref, est, 1, max_diff)
    except ValueError as exc:
        raise MissionError(f"cannot score against the ground truth: {exc}") from None
    return {
        "ate_rmse_m": aligned["rmse"], "ate_mean_m": aligned["mean"], "ate_max_m": aligned["max"],
        "ate_unaligned_rmse_m": plain["rmse"], "ate_alignment": "se3 (Umeyama; evo ape -a)",
        "rpe_trans_rmse_m": rel["trans_rmse"], "rpe_rot_rmse_deg": rel["rot_rmse_deg"],
        "n_truth_matched": aligned["n"],
    }


def write_slam_outputs(out_dir: Path, traj: np.ndarray, grid: Any, metrics: dict[str, Any],
                       odometry: np.ndarray | None = None) -> None:
    """metrics.json, trajectory.csv, trajectory.tum (the estimate), odometry.tum (the raw
    odometry it started from, where given), map.pgm + map.yaml and map.png (trajectory drawn)."""
    from covplan.outputs import atomic_write_json, atomic_write_text
    from covplan.tum import write_tum

    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out_dir / "metrics.json", metrics)
    lines = ["t,x_est,y_est,theta_est"] + [f"{t:.6f},{x:.6f},{y:.6f},{th:.6f}" for t, x, y, th in traj]
    atomic_write_text(out_dir / "trajectory.csv", "\n".join(lines) + "\n")
    write_tum(out_dir / "trajectory.tum", traj)
    if odometry is not None:
        write_tum(out_dir / "odometry.tum", odometry)
    grid.save_ros(out_dir / "map.yaml")
    _write_map_png(out_dir / "map.png", grid, traj, str(metrics.get("slam", "")))


def _write_map_png(path: Path, grid: Any, traj: np.ndarray, title: str) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = grid.to_image()
    h, w = img.shape
    x0, y0 = grid.origin
    extent = (x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution)
    fig, ax = plt.subplots(figsize=(8, 8 * h / max(w, 1) + 0.5), dpi=120)
    ax.imshow(img, cmap="gray", vmin=0, vmax=255, extent=extent, interpolation="nearest")
    ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:red", lw=0.8)
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    try:
        from covplan.outputs import atomic_write_bytes
    except ImportError:  # pragma: no cover - older core
        path.write_bytes(buf.getvalue())
    else:
        atomic_write_bytes(path, buf.getvalue())
