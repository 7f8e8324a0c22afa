"""ROS bags without ROS: the reader, the writer, topic choice, and slam-eval on a bag = on the log."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the ROS bag tests need 'rosbags' (pip install 'covplan-slam[ros]')")

from covplan.errors import MissionError  # noqa: E402
from covplan.rosbag_io import (  # noqa: E402
    BagTopics,
    angle_from_float32,
    bag_topics,
    decimal_from_float32,
    interpolate_poses,
    is_bag,
    read_bag,
    write_bag,
)
from covplan.slam_eval import (  # noqa: E402
    CarmenLog,
    LaserRecord,
    odometry_trajectory,
    portion,
    read_carmen,
    read_log,
    read_relations,
    relation_metrics,
)
from covplan.types import Pose2D  # noqa: E402

FORMATS = [pytest.param("x.bag", {"ros": 1}, id="ros1"),
           pytest.param("x2", {"ros": 2}, id="ros2-sqlite3"),
           pytest.param("x2m", {"ros": 2, "storage": "mcap"}, id="ros2-mcap")]


def _log(n: int = 40, seed: int = 2, mount: Pose2D | None = None, beams: int = 181) -> CarmenLog:
    """A small random log: a wandering pose, decimal-centimetre ranges with some no-returns."""
    rng = np.random.default_rng(seed)
    angles = -math.pi / 2 + np.arange(beams) * (math.pi / (beams - 1))
    p = Pose2D(3.0, -1.0, 2.9)
    recs = []
    t = 1_134_864_629.895182
    for _ in range(n):
        r = np.round(rng.uniform(0.2, 30.0, beams), 2)
        r[rng.random(beams) < 0.1] = np.nan
        laser = p if mount is None else p.compose(mount)
        recs.append(LaserRecord(t, angles, r, 81.91, laser, p, t))
        p = p.compose(Pose2D(rng.uniform(0, 0.3), rng.uniform(-0.02, 0.02), rng.uniform(-0.5, 0.5)))
        t += float(rng.uniform(0.1, 0.3))
    return CarmenLog(recs)


def _same_records(a: CarmenLog, b: CarmenLog, pose_tol: float = 1e-15) -> None:
    assert len(a.scans) == len(b.scans)
    for x, y in zip(a.scans, b.scans, strict=True):
        assert x.t == y.t
        assert np.array_equal(x.angles, y.angles)
        assert np.array_equal(x.ranges, y.ranges, equal_nan=True)
        assert x.max_range == y.max_range
        for p, q in ((x.laser_pose, y.laser_pose), (x.odom_pose, y.odom_pose)):
            assert abs(p.x - q.x) <= pose_tol and abs(p.y - q.y) <= pose_tol
            assert abs(math.remainder(p.theta - q.theta, 2 * math.pi)) <= pose_tol


def test_float32_decimals_come_back_exactly() -> None:
    rng = np.random.default_rng(0)
    for decimals in range(0, 5):
        v = np.round(rng.uniform(-100, 100, 2000), decimals)
        assert np.array_equal(decimal_from_float32(v.astype(np.float32)), v)
    # a value that is no short decimal keeps its float32 value (within half a float32 step)
    x = np.float32(1.0) / np.float32(3.0)
    back = decimal_from_float32(np.array([x]))[0]
    assert np.float32(back) == x
    assert np.isnan(decimal_from_float32(np.array([np.nan]))[0])
    assert decimal_from_float32(np.array([np.inf], dtype=np.float32))[0] == np.inf


def test_float32_angles_come_back_as_multiples_of_pi() -> None:
    for k, d in ((-1, 2), (1, 2), (-3, 4), (1, 1), (-1, 1), (2, 3), (0, 1)):
        a = k * math.pi / d
        assert angle_from_float32(float(np.float32(a))) == a
    assert angle_from_float32(float(np.float32(-2.0862138))) == pytest.approx(-2.0862138, abs=1e-7)


def test_interpolation_exact_at_samples_and_along_the_short_arc() -> None:
    t = np.array([0.0, 1.0, 3.0])
    p = np.array([[0.0, 0.0, 3.0], [1.0, 2.0, -3.0], [5.0, 2.0, 0.1]])
    q = interpolate_poses(t, p, np.array([0.0, 1.0, 3.0, 0.5, 2.0]))
    assert np.array_equal(q[:3], p)
    assert q[3, :2].tolist() == [0.5, 1.0]
    assert abs(abs(q[3, 2]) - math.pi) < 0.2  # between 3.0 and -3.0 through pi, not through 0
    assert q[4, :2].tolist() == [3.0, 2.0]


@pytest.mark.parametrize(("name", "kw"), FORMATS)
def test_round_trip_gives_the_same_records(tmp_path, name, kw) -> None:
    log = _log()
    path = write_bag(log, tmp_path / name, **kw)
    assert is_bag(path)
    info = bag_topics(path)
    assert info.of_type("sensor_msgs/msg/LaserScan") == ["/scan"]
    assert info.topics["/odom"][1] == len(log.scans)
    back = read_bag(path)
    assert back.params["odometry"] == "/odom" and back.params["scan_topic"] == "/scan"
    _same_records(log, back, pose_tol=1e-15)
    with pytest.raises(MissionError, match="exists already"):
        write_bag(log, path, **kw)


def test_odometry_from_tf_and_the_laser_mounting(tmp_path) -> None:
    mount = Pose2D(0.12, -0.03, 0.05)
    log = _log(mount=mount)
    path = write_bag(log, tmp_path / "m.bag", ros=1, odom_topic="/wheel_odom")
    for topics in (BagTopics(), BagTopics(odom_topic="/tf")):
        back = read_bag(path, topics)
        _same_records(log, back, pose_tol=1e-12)
    assert read_bag(path, BagTopics(odom_topic="/tf")).params["odometry_kind"] == "tf"
    with pytest.raises(MissionError, match=r"no odom -> base_footprint transform on /tf.*odom -> base_link"):
        read_bag(path, BagTopics(odom_topic="/tf", base_frame="base_footprint"))
    with pytest.raises(MissionError, match="no transform from base_footprint to the scan's frame 'laser'"):
        read_bag(path, BagTopics(base_frame="base_footprint"))


def test_topic_choice_errors_name_the_topics(tmp_path) -> None:
    log = _log(n=5)
    # a bag with two LaserScan and two Odometry topics, merged from two writes
    from rosbags.rosbag1 import Writer

    a = write_bag(log, tmp_path / "a.bag", ros=1, scan_topic="/front", odom_topic="/odom")
    b = write_bag(log, tmp_path / "b.bag", ros=1, scan_topic="/rear", odom_topic="/odom_gt", tf=False)
    both = tmp_path / "both.bag"
    from rosbags.highlevel import AnyReader

    with AnyReader([a, b]) as reader, Writer(both) as w:
        conns = {}
        for c in reader.connections:
            if c.topic not in conns:
                conns[c.topic] = w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
        for c, t, raw in reader.messages():
            w.write(conns[c.topic], t, raw)
    with pytest.raises(MissionError, match=r"several LaserScan topics \(/front, /rear\)"):
        read_bag(both)
    with pytest.raises(MissionError, match=r"several Odometry topics \(/odom, /odom_gt\)"):
        read_bag(both, BagTopics(scan_topic="/rear"))
    got = read_bag(both, BagTopics(scan_topic="/rear", odom_topic="/odom_gt"))
    _same_records(log, got)
    with pytest.raises(MissionError, match=r"no topic /nope in the bag; topics found: .*/front \(sensor_msgs/LaserScan, 5\)"):
        read_bag(both, BagTopics(scan_topic="/nope"))
    with pytest.raises(MissionError, match="not a sensor_msgs/LaserScan topic"):
        read_bag(both, BagTopics(scan_topic="/odom"))
    with pytest.raises(MissionError, match="options of ROS bags, not of a CARMEN log"):
        read_log(tmp_path / "x.clf", {"scan_topic": "/scan"})


def test_not_a_bag(tmp_path) -> None:
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    with pytest.raises(MissionError, match="cannot read the bag"):
        read_bag(tmp_path / "junk.bag")
    with pytest.raises(MissionError, match="no such bag"):
        bag_topics(tmp_path / "missing.bag")


# ----- the real log ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mit(tmp_path_factory):
    from conftest import shared_path

    clf = shared_path("slam", "mit-csail.clf")
    rel = shared_path("slam", "mit-csail.relations")
    log = read_carmen(clf)
    d = tmp_path_factory.mktemp("mitbags")
    return clf, rel, log, d


def test_mit_csail_bags_read_back_the_log(mit) -> None:
    """The whole log through ROS 1 and ROS 2 bags: the same stamps, angles and ranges bit for bit,
    poses within an ulp (the quaternion), the same raw-odometry relation figures to 1e-9."""
    clf, rel_path, log, d = mit
    rel = read_relations(rel_path)
    ref = relation_metrics(odometry_trajectory(log), rel)
    for name, kw in (("full.bag", {"ros": 1}), ("full2", {"ros": 2})):
        back = read_log(write_bag(log, d / name, **kw))
        _same_records(log, back, pose_tol=1e-12)
        m = relation_metrics(odometry_trajectory(back), rel)
        for k, v in ref.items():
            assert m[k] == pytest.approx(v, abs=1e-9), k


def test_slam_eval_on_bags_gives_the_clf_figures(mit, tmp_path) -> None:
    """``covplan convert clf-to-bag`` then ``covplan slam-eval`` with the particle filter on the
    first scans: the relation figures of the ROS 1 and ROS 2 bags equal the CARMEN log's to 1e-9."""
    from click.testing import CliRunner

    from covplan.commands.convert import command as convert
    from covplan.commands.slam_eval import command as slam_eval

    clf, rel, _, _ = mit
    n = 120
    runner = CliRunner()
    inputs = [str(clf)]
    for name, extra in (("p.bag", ["--ros", "1"]), ("p2", ["--ros", "2", "--storage", "mcap"])):
        res = runner.invoke(convert, ["clf-to-bag", str(clf), str(tmp_path / name), "--scans", str(n + 30), *extra])
        assert res.exit_code == 0, res.output
        inputs.append(str(tmp_path / name))
    figures = []
    for k, src in enumerate(inputs):
        out = tmp_path / f"out{k}"
        res = runner.invoke(slam_eval, [src, "--relations", str(rel), "--slam", "particle_filter", "--set",
                                        "particles=5", "--set", "threads=1", "--scans", str(n), "--out", str(out)])
        assert res.exit_code == 0, res.output
        figures.append(json.loads((out / "metrics.json").read_text()))
        tum = np.loadtxt(out / "trajectory.tum")
        assert tum.shape == (n, 8) and (out / "odometry.tum").exists()
    assert figures[1]["log_format"] == "rosbag" and figures[0]["log_format"] == "carmen"
    assert figures[0]["n_relations"] > 10 and figures[0]["n_scans"] == n
    for f in figures[1:]:
        assert f["n_relations"] == figures[0]["n_relations"] and f["n_scans"] == n
        for key in ("relation_trans_mean_m", "relation_trans_std_m", "relation_rot_mean_deg",
                    "relation_rot_std_deg", "relation_trans_sq_mean_m2", "relation_rot_sq_mean_deg2"):
            assert f[key] == pytest.approx(figures[0][key], abs=1e-9), key


def test_portion_keeps_the_first_scans() -> None:
    log = _log(n=10)
    p = portion(log, 4)
    assert len(p.scans) == 4 and p.scans[-1].t == log.scans[3].t
    assert portion(log, None) is log and portion(log, 50) is log


def test_slam_eval_against_a_ground_truth_topic(tmp_path) -> None:
    """A bag with a ground truth (Odometry on /ground_truth, in a map frame turned and shifted
    from the odometry's, with noise): slam-eval picks /odom for odometry, writes truth.tum and
    reports ATE / RPE equal to evo's on its own TUM files."""
    from click.testing import CliRunner

    from covplan.commands.slam_eval import command as slam_eval

    log = _log(n=60, seed=5)
    rng = np.random.default_rng(9)
    frame = Pose2D(10.0, -4.0, 0.7)
    truth = []
    for s in log.scans:
        q = frame.compose(s.odom_pose)
        truth.append((s.t, q.x + rng.normal(0, 0.03), q.y + rng.normal(0, 0.03), q.theta + rng.normal(0, 0.01)))
    bag = write_bag(log, tmp_path / "gt.bag", ros=1, truth=np.array(truth))
    with pytest.raises(MissionError, match=r"several Odometry topics \(/ground_truth, /odom\)"):
        read_bag(bag)
    got = read_bag(bag, BagTopics(truth_topic="/ground_truth"))
    assert got.params["odometry"] == "/odom" and got.truth.shape == (60, 4)
    out = tmp_path / "out"
    res = CliRunner().invoke(slam_eval, [str(bag), "--slam", "odometry", "--truth-topic", "/ground_truth",
                                         "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "ATE" in res.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_truth_matched"] == 60
    assert 0.01 < m["ate_rmse_m"] < 0.1 < 5.0 < m["ate_unaligned_rmse_m"]
    evo = pytest.importorskip("evo", reason="the evo comparison needs 'evo' (in the test extra)")
    assert evo
    from evo.core import metrics, sync
    from evo.main_ape import ape
    from evo.main_rpe import rpe
    from evo.tools import file_interface

    def pair():
        r = file_interface.read_tum_trajectory_file(str(out / "truth.tum"))
        e = file_interface.read_tum_trajectory_file(str(out / "trajectory.tum"))
        return sync.associate_trajectories(r, e, max_diff=0.01)

    T = metrics.PoseRelation.translation_part
    assert m["ate_rmse_m"] == pytest.approx(ape(*pair(), T, align=True).stats["rmse"], abs=1e-6)
    assert m["ate_unaligned_rmse_m"] == pytest.approx(ape(*pair(), T).stats["rmse"], abs=1e-6)
    assert m["rpe_trans_rmse_m"] == pytest.approx(
        rpe(*pair(), T, delta=1, delta_unit=metrics.Unit.frames).stats["rmse"], abs=1e-6)
    assert m["rpe_rot_rmse_deg"] == pytest.approx(rpe(*pair(), metrics.PoseRelation.rotation_angle_deg, delta=1,
                                                      delta_unit=metrics.Unit.frames).stats["rmse"], abs=1e-6)
