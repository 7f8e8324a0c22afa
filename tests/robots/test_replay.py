"""The replay robot: a recorded robot (a bag made from mit-csail.clf) through the online loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the replay robot needs 'rosbags' (pip install 'covplan-slam[ros]')")

from covplan.errors import MissionError  # noqa: E402
from covplan.mission import load_mission  # noqa: E402
from covplan.online import CoverageLoop  # noqa: E402
from covplan.planner import plan_mission  # noqa: E402
from covplan.rosbag_io import write_bag  # noqa: E402
from covplan.slam_eval import portion, read_carmen  # noqa: E402
from covplan.types import Pose2D  # noqa: E402
from covplan_plugins.robots.replay import ReplayRobot, scan_in_base_frame  # noqa: E402

N_SCANS = 200  # 42 s of the recording, up to 7.6 m from its start


@pytest.fixture(scope="module")
def recording(tmp_path_factory, shared_data):
    log = portion(read_carmen(shared_data("slam", "mit-csail.clf")), N_SCANS)
    bag = write_bag(log, tmp_path_factory.mktemp("replay") / "mit2", ros=2)
    return log, bag


def _mission(bag, slam: dict | str = "odometry", **online):
    return load_mission({
        "name": "replay-mit",
        "seed": 1,
        "area": {"polygon": [[-9, -9], [9, -9], [9, 9], [-9, 9]]},
        "start": [0.0, 0.0],
        "robot": {"plugin": "replay", "bag": str(bag), "coverage_width": 1.0},
        "slam": slam,
        "online": {"coverage_resolution": 0.1, "replan": False, "scan_period": 0.05, **online},
    })


def test_recording_drives_the_loop_through_slam_and_coverage(recording, tmp_path) -> None:
    log, bag = recording
    mission = _mission(bag)
    plan = plan_mission(mission)
    robot = ReplayRobot(ReplayRobot.Params(bag=str(bag)))
    res = CoverageLoop(mission, plan, tmp_path, figures=False, robot=robot).run()
    assert res.stop_reason == "end of recording"
    assert robot.scans_delivered == N_SCANS  # every recorded scan reached SLAM
    assert robot.ignored_commands > 100  # the follower kept commanding; the recording drove
    duration = log.scans[-1].t - log.scans[0].t
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["duration_s"] == pytest.approx(duration, abs=0.06)
    assert m["ate_rmse_m"] is None  # a recording has no ground truth
    # dead-reckoning SLAM: the estimate is the recorded odometry moved onto the mission's start
    tr = res.trajectory
    from covplan.rosbag_io import interpolate_poses

    first = log.scans[0].odom_pose
    start = Pose2D(*tr[0, 4:7])
    odo_t = np.array([s.t for s in log.scans])
    odo_p = np.array([s.odom_pose.as_array() for s in log.scans])
    at = interpolate_poses(odo_t, odo_p, np.minimum(log.scans[0].t + tr[:, 0], odo_t[-1]))
    want = np.array([start.compose(first.between(Pose2D(*p))).as_array() for p in at])
    assert len(tr) > 500
    assert np.abs(tr[:, 4:6] - want[:, :2]).max() < 1e-6
    recorded = sum(math.dist((a.odom_pose.x, a.odom_pose.y), (b.odom_pose.x, b.odom_pose.y))
                   for a, b in zip(log.scans, log.scans[1:], strict=False))
    assert m["driven_length_m"] == pytest.approx(recorded, rel=0.02)
    cov = np.loadtxt(tmp_path / "coverage.csv", delimiter=",", skiprows=1)
    assert cov[-1, 1] > 0.05 and np.all(np.diff(cov[:, 2]) >= -1e-9)
    assert (tmp_path / "trajectory_est.tum").exists() and not (tmp_path / "trajectory_true.tum").exists()
    assert (tmp_path / "map.yaml").exists()


def test_replay_through_the_particle_filter(recording, tmp_path) -> None:
    """The first 15 s with the particle filter: it corrects with the recorded scans (its map has
    walls, its estimate departs from dead reckoning by a little)."""
    log, bag = recording
    slam = {"plugin": "particle_filter", "particles": 5, "threads": 1}
    mission = _mission(bag, slam)
    plan = plan_mission(mission)
    robot = ReplayRobot(ReplayRobot.Params(bag=str(bag), duration=15.0))
    res = CoverageLoop(mission, plan, tmp_path, figures=False, robot=robot).run()
    assert res.stop_reason == "end of recording"
    assert res.metrics["duration_s"] == pytest.approx(15.0, abs=0.3)
    assert (res.grid.log_odds > 0).sum() > 100
    odo = CoverageLoop(_mission(bag), plan, None, figures=False,
                       robot=ReplayRobot(ReplayRobot.Params(bag=str(bag), duration=15.0))).run()
    n = min(len(odo.trajectory), len(res.trajectory))
    gap = np.hypot(*(odo.trajectory[:n, 4:6] - res.trajectory[:n, 4:6]).T)
    assert 0.0 < gap.max() < 1.0


def test_command_line_run_with_a_replay_mission(recording, tmp_path, monkeypatch) -> None:
    import yaml
    from click.testing import CliRunner

    from covplan.cli import cli

    _, bag = recording
    monkeypatch.chdir(bag.parent)
    data = {
        "name": "replay-cli", "area": {"polygon": [[-9, -9], [9, -9], [9, 9], [-9, 9]]}, "start": [0, 0],
        "robot": {"plugin": "replay", "bag": bag.name, "coverage_width": 1.5, "duration": 5.0},
        "online": {"coverage_resolution": 0.2, "replan": False},
    }
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(cli, ["run", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "out"),
                                   "--no-report", "--no-figures"])
    # five seconds of a recording cover a corner of the area: the run says it ended short (exit 4)
    assert res.exit_code == 4, res.output
    assert "stop: end of recording" in res.output and "short of its target" in res.output
    assert (tmp_path / "out" / "trajectory_est.tum").exists()


def test_errors_name_what_is_wrong(recording, tmp_path) -> None:
    _, bag = recording
    with pytest.raises(MissionError, match="no such bag"), ReplayRobot(ReplayRobot.Params(bag=str(tmp_path / "none.bag"))):
        pass
    with pytest.raises(MissionError, match="no scan between 500 s"), ReplayRobot(ReplayRobot.Params(bag=str(bag), skip=500.0)):
        pass
    with pytest.raises(MissionError, match=r"several|no topic /front"), \
            ReplayRobot(ReplayRobot.Params(bag=str(bag), scan_topic="/front")):
        pass


def test_scan_in_base_frame_keeps_the_points() -> None:
    rng = np.random.default_rng(4)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 91)
    ranges = rng.uniform(0.5, 5, 91)
    ranges[::10] = np.nan
    mount = Pose2D(0.2, -0.05, 0.3)
    a, r = scan_in_base_frame(angles, ranges, mount)
    assert np.all(np.diff(a) >= 0) and np.isnan(r).sum() == np.isnan(ranges).sum()
    ok = np.isfinite(ranges)
    want = np.array([mount.compose(Pose2D(float(q * math.cos(b)), float(q * math.sin(b)), 0.0)).as_array()[:2]
                     for b, q in zip(angles[ok], ranges[ok], strict=True)])
    got = np.column_stack((r * np.cos(a), r * np.sin(a)))[np.isfinite(r)]
    assert np.allclose(np.sort(got, axis=0), np.sort(want, axis=0))
    assert scan_in_base_frame(angles, ranges, Pose2D(0.0, 0.0, 0.0))[1] is ranges


def test_straight_recording_plays_back_its_speed(tmp_path) -> None:
    from covplan_plugins.robots.replay import straight_recording

    bag = straight_recording(tmp_path / "s2", speed=0.2, duration=3.0, ros=2)
    robot = ReplayRobot(ReplayRobot.Params(bag=str(bag)))
    with robot:
        robot.drive(1.0, 0.0)
        travelled = 0.0
        scans = []
        while not robot.recording_ended:
            robot.wait(0.05)
            travelled += robot.read_odometry().delta.x
            s = robot.read_scan()
            if s is not None:
                scans.append(s)
    assert travelled == pytest.approx(0.6, abs=1e-9)
    assert len(scans) == 31 and robot.ignored_commands == 1
    left = scans[0].points()
    assert np.allclose(left[:, 1], 1.0, atol=1e-3)  # the wall 1 m to the left
    with pytest.raises(MissionError, match="needs the bag to play"), ReplayRobot():
        pass
