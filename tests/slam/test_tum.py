"""TUM trajectory files, and covplan's ATE / RPE against evo's on the same files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.slam_eval import relation_metrics
from covplan.tum import (
    associate,
    ate,
    format_tum,
    planar_to_tum,
    read_tum,
    rpe,
    tum_to_planar,
    umeyama,
    write_tum,
)
from covplan.types import Pose2D


def _walk(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = Pose2D(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3))
    rows = []
    for i in range(n):
        rows.append((10.0 + 0.1 * i, p.x, p.y, p.theta))
        p = p.compose(Pose2D(rng.uniform(0.0, 0.3), rng.uniform(-0.05, 0.05), rng.uniform(-0.4, 0.4)))
    return np.array(rows)


def _estimate(ref: np.ndarray, seed: int, frame: Pose2D) -> np.ndarray:
    """``ref`` with drifting noise, expressed in another frame (what an alignment undoes)."""
    rng = np.random.default_rng(seed + 100)
    est = ref.copy()
    est[:, 1:3] += np.cumsum(rng.normal(0, 0.02, (len(ref), 2)), axis=0)
    est[:, 3] += np.cumsum(rng.normal(0, 0.01, len(ref)))
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    x, y = est[:, 1].copy(), est[:, 2].copy()
    est[:, 1] = frame.x + c * x - s * y
    est[:, 2] = frame.y + s * x + c * y
    est[:, 3] = (est[:, 3] + frame.theta + math.pi) % (2 * math.pi) - math.pi
    return est


def test_tum_round_trip(tmp_path) -> None:
    tr = _walk(30, 1)
    path = write_tum(tmp_path / "t.tum", tr)
    rows = read_tum(path)
    assert rows.shape == (30, 8)
    assert np.allclose(np.linalg.norm(rows[:, 4:], axis=1), 1.0)
    back = tum_to_planar(rows)
    assert np.allclose(back[:, :3], tr[:, :3], atol=1e-9)
    assert np.allclose(np.angle(np.exp(1j * (back[:, 3] - tr[:, 3]))), 0.0, atol=1e-8)
    assert format_tum(np.array([[0.0, np.nan, 0.0, 0.0]])).count("\n") == 1  # a row without pose is left out
    (tmp_path / "bad.tum").write_text("1 2 3\n")
    from covplan.errors import MissionError

    with pytest.raises(MissionError, match="8 numbers"):
        read_tum(tmp_path / "bad.tum")


def test_association_nearest_within_max_diff() -> None:
    i, j = associate(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.004, 2.02, 2.995]), max_diff=0.01)
    assert i.tolist() == [0, 3] and j.tolist() == [0, 2]


@pytest.mark.parametrize("seed", range(6))
def test_umeyama_recovers_a_rigid_motion(seed) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(40, 3))
    a = rng.uniform(-math.pi, math.pi)
    r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    t = rng.normal(size=3)
    rot, tt, c = umeyama(x, x @ r.T + t)
    assert np.allclose(rot, r) and np.allclose(tt, t) and c == 1.0
    rot, tt, c = umeyama(x, 2.5 * x @ r.T + t, with_scale=True)
    assert c == pytest.approx(2.5)


def test_ate_is_invariant_to_the_estimate_frame_once_aligned() -> None:
    ref = planar_to_tum(_walk(80, 3))
    est0 = planar_to_tum(_estimate(_walk(80, 3), 3, Pose2D(0, 0, 0)))
    est1 = planar_to_tum(_estimate(_walk(80, 3), 3, Pose2D(4.0, -2.0, 1.1)))
    assert ate(ref, est1, "se3")["rmse"] == pytest.approx(ate(ref, est0, "se3")["rmse"], abs=1e-9)
    assert ate(ref, est1, "none")["rmse"] > 1.0 > ate(ref, est0, "none")["rmse"]
    assert ate(ref, est0, "se3")["rmse"] <= ate(ref, est0, "none")["rmse"] + 1e-12
    assert ate(ref, ref)["rmse"] == 0.0


def _evo():
    pytest.importorskip("evo", reason="the evo comparison needs 'evo' (in the test extra)")
    from evo.core import metrics, sync
    from evo.main_ape import ape
    from evo.main_rpe import rpe as evo_rpe
    from evo.tools import file_interface

    return metrics, sync, ape, evo_rpe, file_interface


def _evo_pair(ref_path, est_path):
    metrics, sync, *_, file_interface = _evo()
    r = file_interface.read_tum_trajectory_file(str(ref_path))
    e = file_interface.read_tum_trajectory_file(str(est_path))
    return sync.associate_trajectories(r, e, max_diff=0.01)


@pytest.mark.parametrize("seed", range(4))
def test_ate_and_rpe_agree_with_evo(tmp_path, seed) -> None:
    """covplan's ATE (no alignment, SE(3) Umeyama = evo -a, Sim(3) = evo -as, origin) and RPE
    (translation and angle, delta 1 and 5 frames) equal evo's on the same TUM files to 1e-6."""
    metrics, _, ape, evo_rpe, _ = _evo()
    ref_path = write_tum(tmp_path / "ref.tum", _walk(120, seed))
    est_path = write_tum(tmp_path / "est.tum", _estimate(_walk(120, seed), seed, Pose2D(1.5, -0.5, 0.3 * seed)))
    ref, est = read_tum(ref_path), read_tum(est_path)
    T = metrics.PoseRelation.translation_part
    for align, kw in (("none", {}), ("se3", {"align": True}), ("sim3", {"align": True, "correct_scale": True}),
                      ("origin", {"align_origin": True})):
        r, e = _evo_pair(ref_path, est_path)
        theirs = ape(r, e, T, **kw).stats
        ours = ate(ref, est, align)
        for k in ("rmse", "mean", "median", "std", "min", "max"):
            assert ours[k] == pytest.approx(theirs[k], abs=1e-6), (align, k)
    for delta in (1, 5):
        r, e = _evo_pair(ref_path, est_path)
        tt = evo_rpe(r, e, T, delta=delta, delta_unit=metrics.Unit.frames).stats
        r, e = _evo_pair(ref_path, est_path)
        ta = evo_rpe(r, e, metrics.PoseRelation.rotation_angle_deg, delta=delta, delta_unit=metrics.Unit.frames).stats
        ours = rpe(ref, est, delta)
        for k in ("rmse", "mean", "std", "max"):
            assert ours[f"trans_{k}"] == pytest.approx(tt[k], abs=1e-6), (delta, k)
            assert ours[f"rot_{k}_deg"] == pytest.approx(ta[k], abs=1e-6), (delta, k)


def test_relation_metric_is_evo_rpe_on_relations_from_the_reference(tmp_path) -> None:
    """The Kummerle relation metric with relations taken from consecutive reference poses is
    evo's RPE with delta 1 frame: the same translation and rotation means and stds."""
    metrics, _, _, evo_rpe, _ = _evo()
    ref2, est2 = _walk(90, 7), _estimate(_walk(90, 7), 7, Pose2D(0, 0, 0))
    rel = []
    for i in range(len(ref2) - 1):
        d = Pose2D(*ref2[i, 1:]).between(Pose2D(*ref2[i + 1, 1:]))
        rel.append((ref2[i, 0], ref2[i + 1, 0], d.x, d.y, d.theta))
    ours = relation_metrics(est2, np.array(rel))
    ref_path, est_path = write_tum(tmp_path / "r.tum", ref2), write_tum(tmp_path / "e.tum", est2)
    r, e = _evo_pair(ref_path, est_path)
    tt = evo_rpe(r, e, metrics.PoseRelation.translation_part, delta=1, delta_unit=metrics.Unit.frames).stats
    r, e = _evo_pair(ref_path, est_path)
    ta = evo_rpe(r, e, metrics.PoseRelation.rotation_angle_deg, delta=1, delta_unit=metrics.Unit.frames).stats
    assert ours["relation_trans_mean_m"] == pytest.approx(tt["mean"], abs=1e-6)
    assert ours["relation_trans_std_m"] == pytest.approx(tt["std"], abs=1e-6)
    assert ours["relation_rot_mean_deg"] == pytest.approx(ta["mean"], abs=1e-6)
    assert ours["relation_rot_std_deg"] == pytest.approx(ta["std"], abs=1e-6)


def test_run_writes_tum_files_and_its_ate_is_evos(tmp_path) -> None:
    """``covplan run`` writes trajectory_est.tum and trajectory_true.tum; the run's ate_rmse_m
    (estimate against ground truth, both in the mission frame, no alignment) is evo's APE RMSE
    without -a on those files."""
    import json

    import covplan

    metrics, _, ape, _, _ = _evo()
    mission = {
        "name": "tum-room", "seed": 5,
        "area": {"polygon": [[0, 0], [5, 0], [5, 4], [0, 4]]}, "start": [0.4, 0.4],
        "robot": {"plugin": "simulated", "coverage_width": 0.6},
        "slam": "odometry", "online": {"max_duration": 25.0},
    }
    res = covplan.run(mission, out_dir=tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ate_rmse_m"] > 0
    est, true = read_tum(tmp_path / "trajectory_est.tum"), read_tum(tmp_path / "trajectory_true.tum")
    assert len(est) == len(true) == len(res.trajectory)
    r, e = _evo_pair(tmp_path / "trajectory_true.tum", tmp_path / "trajectory_est.tum")
    theirs = ape(r, e, metrics.PoseRelation.translation_part).stats["rmse"]
    assert m["ate_rmse_m"] == pytest.approx(theirs, abs=1e-6)
    assert ate(true, est)["rmse"] == pytest.approx(theirs, abs=1e-9)
