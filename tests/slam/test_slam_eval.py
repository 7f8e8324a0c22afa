"""The CARMEN reader, the relations reader and the relation metric (Kummerle 2009)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from covplan.slam_eval import (
    nearest_indices,
    odometry_trajectory,
    read_carmen,
    read_relations,
    relation_errors,
    relation_metrics,
)
from covplan.types import Pose2D


def _truth(n: int = 50, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = Pose2D(1.0, -2.0, 0.3)
    rows = []
    for i in range(n):
        rows.append((100.0 + i, p.x, p.y, p.theta))
        p = p.compose(Pose2D(rng.uniform(0.1, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-0.4, 0.4)))
    return np.array(rows)


def _relations(traj: np.ndarray, pairs: list[tuple[int, int]], offset: Pose2D | None = None) -> np.ndarray:
    rows = []
    for i, j in pairs:
        d = Pose2D(*traj[i, 1:]).between(Pose2D(*traj[j, 1:]))
        if offset is not None:
            d = d.compose(offset)
        rows.append((traj[i, 0], traj[j, 0], d.x, d.y, d.theta))
    return np.array(rows)


PAIRS = [(i, i + 1) for i in range(49)] + [(0, 30), (5, 45), (10, 49)]


def test_zero_error_gives_zero() -> None:
    traj = _truth()
    m = relation_metrics(traj, _relations(traj, PAIRS))
    assert m["n_relations"] == len(PAIRS)
    for key in ("relation_trans_mean_m", "relation_trans_std_m", "relation_rot_mean_deg", "relation_rot_std_deg"):
        assert m[key] == pytest.approx(0.0, abs=1e-9)


def test_constant_offset_gives_its_value() -> None:
    traj = _truth()
    rel = _relations(traj, PAIRS, Pose2D(0.1, -0.05, 0.0))
    m = relation_metrics(traj, rel)
    assert m["relation_trans_mean_m"] == pytest.approx(math.hypot(0.1, 0.05), rel=1e-9)
    assert m["relation_trans_std_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["relation_rot_mean_deg"] == pytest.approx(0.0, abs=1e-9)
    rel = _relations(traj, PAIRS, Pose2D(0.0, 0.0, math.radians(2.0)))
    m = relation_metrics(traj, rel)
    assert m["relation_rot_mean_deg"] == pytest.approx(2.0, rel=1e-9)
    assert m["relation_trans_mean_m"] == pytest.approx(0.0, abs=1e-9)


def test_error_of_one_perturbed_pose() -> None:
    """Moving one pose by 0.2 m sideways shows in exactly the relations that touch it."""
    traj = _truth()
    rel = _relations(traj, PAIRS)
    est = traj.copy()
    est[20, 1] += 0.2
    et, er = relation_errors(est, rel)
    touched = np.array([20 in p for p in PAIRS])
    assert np.allclose(et[touched], 0.2)
    assert np.allclose(et[~touched], 0.0)
    assert np.allclose(er, 0.0)


def test_timestamps_matched_to_nearest_scan() -> None:
    times = np.array([0.0, 1.0, 2.0, 3.0])
    assert nearest_indices(times, np.array([-5.0, 0.4, 0.6, 2.49, 2.51, 9.0])).tolist() == [0, 0, 1, 2, 3, 3]
    traj = _truth()
    rel = _relations(traj, PAIRS)
    rel[:, :2] += 0.01  # a little off every scan time
    assert relation_metrics(traj, rel)["relation_trans_mean_m"] == pytest.approx(0.0, abs=1e-9)


EXCERPT = """\
# a comment
PARAM robot_frontlaser_offset 0.0 0 nohost 0
FLASER 5 1.0 81.91 0.00 2.0 3.0  1.0 2.0 0.5  1.0 2.0 0.5  1000.5 b21 0.5
ODOM 1.0 2.0 0.5 0.3 0.0 0.0 1000.45 b21 0.45
FLASER 5 1.5 1.5 81.91 2.5 2.5  1.1 2.0 0.6  1.1 2.0 0.6  1000.7 b21 0.7
FLASER 5 81.91 1.2 1.3 1.4 1.5  0.9 2.0 0.4  0.9 2.0 0.4  1000.2 b21 0.2
"""


def test_carmen_reader_excerpt(tmp_path) -> None:
    f = tmp_path / "mini.clf"
    f.write_text(EXCERPT)
    log = read_carmen(f)
    assert [s.t for s in log.scans] == [1000.2, 1000.5, 1000.7]  # sorted by ipc timestamp
    assert len(log.odometry) == 1 and log.odometry[0].tv == 0.3
    assert log.params["robot_frontlaser_offset"] == "0.0"
    s = log.scans[1]
    assert np.allclose(s.angles, np.linspace(-math.pi / 2, math.pi / 2, 5))
    assert s.ranges[0] == 1.0 and np.isnan(s.ranges[1]) and np.isnan(s.ranges[2])  # sentinel and zero dropped
    assert s.max_range == pytest.approx(81.91)
    assert s.laser_pose == Pose2D(1.0, 2.0, 0.5) and s.odom_pose == Pose2D(1.0, 2.0, 0.5)
    assert len(s.scan().points()) == 3
    assert log.duration == pytest.approx(0.5)
    traj = odometry_trajectory(log)
    assert traj.shape == (3, 4) and traj[0, 1] == pytest.approx(0.9)


def test_carmen_reader_other_beam_count(tmp_path) -> None:
    r = " ".join(["2.0"] * 180)
    f = tmp_path / "intel.log"
    f.write_text(f"FLASER 180 {r} 0 0 0 0 0 0 5.0 host 1.0\nFLASER 180 {r} 0.1 0 0 0.1 0 0 5.1 host 1.1\n")
    log = read_carmen(f)
    assert log.scans[0].angles.shape == (180,)
    assert log.scans[0].angles[1] - log.scans[0].angles[0] == pytest.approx(math.pi / 179)
    assert np.isfinite(log.scans[0].ranges).all()  # no sentinel in this log


def test_relations_reader(tmp_path) -> None:
    f = tmp_path / "x.relations"
    f.write_text("10.0 11.0 0.3 0.02 0 0 0 0.2\n11.0 12.5 0.1 -0.01 0.0  0.0 0.0 -0.05\n")
    rel = read_relations(f)
    assert rel.shape == (2, 5)
    assert rel[1].tolist() == [11.0, 12.5, 0.1, -0.01, -0.05]


def test_raw_odometry_baseline_on_mit_csail(shared_data) -> None:
    """The README's check: raw odometry scores 1.68 +- 5.29 m and 5.07 +- 8.24 deg."""
    log = read_carmen(shared_data("slam", "mit-csail.clf"))
    rel = read_relations(shared_data("slam", "mit-csail.relations"))
    assert len(log.scans) == 1988 and len(rel) == 1172
    m = relation_metrics(odometry_trajectory(log), rel)
    assert m["n_relations"] == 1172
    assert m["relation_trans_mean_m"] == pytest.approx(1.68, abs=0.005)
    assert m["relation_trans_std_m"] == pytest.approx(5.29, abs=0.005)
    assert m["relation_rot_mean_deg"] == pytest.approx(5.07, abs=0.005)
    assert m["relation_rot_std_deg"] == pytest.approx(8.24, abs=0.005)


def test_slam_eval_command_on_a_simulated_log(tmp_path) -> None:
    """The CLI end to end on a small CARMEN log written from the test simulator."""
    from click.testing import CliRunner

    from covplan.commands.slam_eval import command
    from covplan.grid import OccupancyGrid

    from ._sim import simulate

    odos, scans, truth = simulate(seed=1, n_beams=181, fov=math.pi)
    truth, scans, odos = truth[:120], scans[:120], odos[:120]
    p = Pose2D(*truth[0, 1:])
    lines = []
    rng = np.random.default_rng(0)
    for k, (s, tr) in enumerate(zip(scans, truth, strict=True)):
        if k:
            p = p.compose(odos[k].delta)
        r = np.where(np.isfinite(s.ranges), s.ranges, 81.91)
        pose = f"{p.x:.6f} {p.y:.6f} {p.theta:.6f}"
        lines.append(f"FLASER {len(r)} {' '.join(f'{v:.3f}' for v in r)} {pose} {pose} {1000 + tr[0]:.6f} sim {tr[0]:.6f}")
    (tmp_path / "sim.clf").write_text("\n".join(lines) + "\n")
    rel = []
    for i in rng.integers(0, 110, 30):
        j = int(i) + int(rng.integers(1, 10))
        d = Pose2D(*truth[i, 1:]).between(Pose2D(*truth[j, 1:]))
        rel.append(f"{1000 + truth[i, 0]:.6f} {1000 + truth[j, 0]:.6f} {d.x} {d.y} 0 0 0 {d.theta}")
    (tmp_path / "sim.relations").write_text("\n".join(rel) + "\n")
    out = tmp_path / "out"
    res = CliRunner().invoke(
        command,
        [str(tmp_path / "sim.clf"), "--relations", str(tmp_path / "sim.relations"), "--slam", "odometry",
         "--set", "delta=0.1", "--set", "maxUrange=8", "--out", str(out)],
    )
    assert res.exit_code == 0, res.output
    assert "relation_trans_mean_m" in res.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_relations"] == 30 and m["n_scans"] == 120 and m["realtime_factor"] > 0
    assert m["options"]["delta"] == 0.1
    assert 0 < m["relation_trans_mean_m"] < 0.5
    csv = (out / "trajectory.csv").read_text().splitlines()
    assert csv[0] == "t,x_est,y_est,theta_est" and len(csv) == 121
    assert float(csv[1].split(",")[0]) == pytest.approx(1000 + truth[0, 0])
    assert (out / "map.png").stat().st_size > 0
    grid = OccupancyGrid.load_ros(out / "map.yaml")
    assert grid.resolution == 0.1 and (grid.log_odds > 0).any()
    bad = CliRunner().invoke(command, [str(tmp_path / "sim.clf"), "--slam", "odometry", "--set", "nope=1", "--out", str(out)])
    assert bad.exit_code != 0
