"""Graph SLAM: the back end solves, the matcher finds and refuses what it should, loops close."""

from __future__ import annotations

import math

import numpy as np
import pytest

from covplan.types import Odometry, Pose2D, Scan
from covplan_plugins.slam.graph import GraphParams, GraphSlam
from covplan_plugins.slam.posegraph import Edge, PoseGraph, between, compose, optimize
from covplan_plugins.slam.scanmatch import (
    CorrelativeMatcher,
    PointMap,
    icp,
    scan_normals,
    scan_points,
)

from ._sim import ate_rmse, ray_cast, run, simulate

# ----- back end ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed,n", [(s, 4 + (7 * s) % 9) for s in range(12)])
def test_optimizer_closes_a_noisy_ring(seed: int, n: int) -> None:
    """A ring of n poses from drifted initial guesses: the optimum is within the edges' noise."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    truth = np.column_stack((5 * np.cos(ang), 5 * np.sin(ang), ang + math.pi / 2))
    g = PoseGraph()
    drift = np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0)
    drift[0] = 0
    for k in range(n):
        g.add_node(truth[k] + drift[k])
    for k in range(n):
        z = between(truth[k], truth[(k + 1) % n]) + rng.normal(0, 1e-3, 3)
        g.add_edge(Edge(k, (k + 1) % n, z, np.eye(3) * 1e6))
    optimize(g)
    assert np.abs(g.poses[:, :2] - truth[:, :2]).max() < 0.02


def test_robust_kernel_limits_a_wrong_edge() -> None:
    """A chain with one wrong long edge: with a Cauchy kernel the chain barely bends."""
    truth = np.column_stack((np.arange(10.0), np.zeros(10), np.zeros(10)))

    def solve(kernel: str) -> float:
        g = PoseGraph()
        for k in range(10):
            g.add_node(truth[k])
        for k in range(9):
            g.add_edge(Edge(k, k + 1, np.array([1.0, 0, 0]), np.eye(3) * 1e4))
        g.add_edge(Edge(0, 9, np.array([7.0, 1.0, 0.3]), np.eye(3) * 1e4, "loop", kernel))
        optimize(g, kernel_width=1.0)
        return float(np.abs(g.poses - truth).max())

    assert solve("cauchy") < 0.05 < solve("none")


# ----- matching ------------------------------------------------------------------------------

ROOM = np.array([[0, 0, 8, 0], [8, 0, 8, 6], [8, 6, 0, 6], [0, 6, 0, 0], [3, 2, 4, 2], [4, 2, 4, 3.5],
                 [4, 3.5, 3, 3.5], [3, 3.5, 3, 2]], dtype=float)
ANGLES = -math.pi + np.arange(360) * (2 * math.pi / 360)


def scan_at(pose: np.ndarray, segs: np.ndarray = ROOM, rng: np.random.Generator | None = None,
            max_range: float = 10.0) -> Scan:
    r = ray_cast(pose, ANGLES, segs, max_range)
    if rng is not None:
        r = r + rng.normal(0, 0.01, r.shape)
    return Scan(0.0, ANGLES, r, max_range)


OFFSETS = np.random.default_rng(11).uniform([-0.3, -0.3, -0.15], [0.3, 0.3, 0.15], (10, 3))


@pytest.mark.parametrize("dx,dy,dth", OFFSETS.tolist())
def test_icp_recovers_an_offset(dx: float, dy: float, dth: float) -> None:
    a = np.array([1.5, 1.2, 0.3])
    b = compose(a, np.array([0.4, 0.1, 0.2]))
    rng = np.random.default_rng(3)
    pa, pb = scan_points(scan_at(a, rng=rng), 10), scan_points(scan_at(b, rng=rng), 10)
    target = PointMap.from_scans([(pa, scan_normals(pa))], a[None])
    res = icp(pb, scan_normals(pb), target, b + [dx, dy, dth])
    assert math.hypot(*(res.pose[:2] - b[:2])) < 0.01
    assert abs(res.pose[2] - b[2]) < 0.005
    assert res.inliers > 0.8


def test_branch_and_bound_finds_the_global_optimum() -> None:
    """Over a 4 m window and +-0.3 rad the search lands on the true pose; on a smaller window it
    agrees with an exhaustive evaluation of the same lattice."""
    a = np.array([2.0, 1.0, 0.0])
    truth = np.array([5.0, 4.5, 1.2])
    pa = scan_points(scan_at(a), 10)
    pb = scan_points(scan_at(truth), 10)
    m = CorrelativeMatcher(PointMap.from_scans([(pa, scan_normals(pa))], a[None]).points, 0.05, 0.05)
    x0 = truth + [1.1, -0.8, 0.2]
    sr = m.search(pb, x0, 2.0, 0.3, 0.02)
    assert math.hypot(*(sr.pose[:2] - truth[:2])) < 0.08 and abs(sr.pose[2] - truth[2]) < 0.03
    x1 = truth + [0.33, -0.21, 0.05]
    sr = m.search(pb, x1, 0.6, 0.1, 0.02)
    best = max(m.score(pb, x1 + [i * 0.05, j * 0.05, k * 0.02])
               for k in range(-5, 6) for i in range(-12, 12) for j in range(-12, 12))
    assert sr.score >= best - 1e-6


def corridor(period: float, length: float = 30.0) -> np.ndarray:
    """A 2 m wide corridor with identical 1 m alcoves 0.5 m deep every ``period`` m (north)."""
    segs = [(0, 0, length, 0), (0, 0, 0, 2), (length, 0, length, 2)]
    x = 0.0
    while x + period <= length:
        a, b = x + (period - 1) / 2, x + (period + 1) / 2
        segs += [(x, 2, a, 2), (a, 2, a, 2.5), (a, 2.5, b, 2.5), (b, 2.5, b, 2), (b, 2, x + period, 2)]
        x += period
    return np.array(segs, dtype=float)


def test_matcher_reports_aliasing_in_a_periodic_corridor() -> None:
    """The runner-up (a pose 0.5 m from the best) nearly matches in a corridor of identical
    alcoves, and clearly does not in a room with a box."""

    def ratio(segs: np.ndarray, a: np.ndarray, shift: np.ndarray) -> float:
        pa = scan_points(scan_at(a, segs, max_range=5.0), 5)
        m = CorrelativeMatcher(PointMap.from_scans([(pa, scan_normals(pa))], a[None]).points, 0.05, 0.05)
        b = a + shift
        pb = scan_points(scan_at(b, segs, max_range=5.0), 5)
        sr = m.search(pb, b, 2.5, 0.1, 0.02, ambiguity_ratio=0.5)
        return sr.runner_up / sr.score

    assert ratio(corridor(2.0), np.array([10.0, 1.0, 0.0]), np.array([0.3, 0.0, 0.0])) > 0.75
    assert ratio(ROOM, np.array([2.0, 1.0, 0.0]), np.array([0.3, 0.2, 0.0])) < 0.6


def recessed_corridor(length: float = 30.0, seed: int = 0) -> np.ndarray:
    """A 2 m wide corridor along x with door recesses (0.9-1.2 m wide, 0.3 m deep) every 3-7 m on
    both walls: the 60 x 40 m floor benchmark's corridors."""
    rng = np.random.default_rng(seed)
    segs = [(0, 0, 0, 2), (length, 0, length, 2)]
    for y, d in ((0.0, -0.3), (2.0, 0.3)):
        x = 0.0
        while True:
            a = x + rng.uniform(3, 7)
            b = a + rng.uniform(0.9, 1.2)
            if b > length - 1:
                segs.append((x, y, length, y))
                break
            segs += [(x, y, a, y), (a, y, a, y + d), (a, y + d, b, y + d), (b, y + d, b, y)]
            x = b
    return np.array(segs, dtype=float)


LIDAR = -math.pi + np.arange(400) * (2 * math.pi / 400)  # the simulated robot's: 400 beams, 6 m


def test_icp_heading_is_unbiased_against_a_buffer_of_scans() -> None:
    """ICP of each scan along a corridor onto the ten scans before it, all at their true poses:
    the heading errors average out (a bias, however small, is the same every node and adds up
    along a corridor; a nearest-cell lookup gave +2.8e-4 rad per match here, 7 standard errors)."""
    segs = recessed_corridor()
    rng = np.random.default_rng(0)
    errs, buf = [], []
    for k in range(120):
        x = np.array([1.0 + 0.1 * k, 1.0, 0.0])
        r = ray_cast(x, LIDAR, segs, 6.0) + rng.normal(0, 0.01, len(LIDAR))
        pts = scan_points(Scan(0.0, LIDAR, r, 6.0), 6.0)
        nrm = scan_normals(pts)
        if len(buf) == 10:
            target = PointMap.from_scans([(b[0], b[1]) for b in buf], np.array([b[2] for b in buf]))
            errs.append(icp(pts, nrm, target, x + [0.02, -0.02, 0.005]).pose[2] - x[2])
        buf = [*buf, (pts, nrm, x)][-10:]
    errs = np.array(errs)
    assert abs(errs.mean()) < 3 * errs.std() / math.sqrt(len(errs)) + 2e-5, (errs.mean(), errs.std())


def test_icp_prior_holds_only_what_the_scan_cannot_tell() -> None:
    """A scan in a featureless corridor matched from a start 0.1 m behind the truth along it with a
    prior 0.1 m ahead, both 0.05 m off across it and 0.01 rad in heading: along the corridor (where
    the scan's cost is flat but for its normals' noise) the pose goes to the prior's, across it and
    in heading to the scan's."""
    segs = np.array([(-20, 0, 40, 0), (-20, 2, 40, 2)], dtype=float)
    rng = np.random.default_rng(4)
    a, b = np.array([10.0, 1.0, 0.0]), np.array([10.1, 1.1, 0.02])

    def points(x: np.ndarray) -> np.ndarray:
        return scan_points(Scan(0.0, LIDAR, ray_cast(x, LIDAR, segs, 6.0) + rng.normal(0, 0.01, len(LIDAR)), 6.0), 6.0)

    pa, pb = points(a), points(b)
    target = PointMap.from_scans([(pa, scan_normals(pa))], a[None])
    prior = b + [0.1, 0.05, 0.01]
    info = np.diag([1 / 0.02**2, 1 / 0.02**2, 1 / 0.007**2]) * 0.02**2 * 4  # odometry's, in the fit's units
    res = icp(pb, scan_normals(pb), target, b + [-0.1, 0.05, 0.01], prior=prior, prior_info=info, prior_weak=10.0)
    assert abs(res.pose[0] - prior[0]) < 0.03, res.pose - b
    assert abs(res.pose[1] - b[1]) < 0.005 and abs(res.pose[2] - b[2]) < 0.002, res.pose - b
    assert res.prior_info is not None and np.linalg.matrix_rank(res.prior_info, tol=1e-6) == 1


# ----- the plugin ------------------------------------------------------------------------------


def test_registered(registry) -> None:
    entry = registry.get("slam", "graph")
    assert entry.cls is GraphSlam


@pytest.fixture(scope="module")
def loop_run():
    """The two-room loop of the shared simulator (drifting odometry): odometry only, the front end
    alone and the full graph."""
    odos, scans, truth = simulate(seed=4, dt=0.5, noise=2.0, n_beams=180)
    from covplan_plugins.slam.odometry import OdometrySlam

    out = {"truth": truth, "odometry": run(OdometrySlam(), odos, scans, simulate_start())}
    front = GraphSlam(GraphParams(do_loop_closing=False))
    out["front_end"] = run(front, odos, scans, simulate_start())
    full = GraphSlam()
    out["graph"] = run(full, odos, scans, simulate_start())
    out["slam"] = full
    return out


def simulate_start() -> np.ndarray:
    return np.array([2.0, 2.0, 0.0])


def from_first_scan(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``est`` moved rigidly so that its first pose is the true one. The odometry from the start
    to the first scan sets the estimate's frame (in ``loop_run`` it turns the whole run by 0.3 deg
    about the start, 5 cm at 10 m): no SLAM can observe that error, and on the true frame it would
    stand for most of what the graph gets wrong."""
    d = truth[0, 3] - est[0, 3]
    c, s = math.cos(d), math.sin(d)
    rel = est[:, 1:3] - est[0, 1:3]
    out = est.copy()
    out[:, 1:3] = np.column_stack((c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1])) + truth[0, 1:3]
    out[:, 3] = est[:, 3] + d
    return out


def test_loop_closure_found_and_error_drops(loop_run) -> None:
    """The closure is found; the error where the loop closes (the last 20 scans, back on the first
    leg) drops against the front end alone; over the whole run it stays at the front end's (the
    closure spreads the end's error over the loop) and far below dead reckoning's. Errors are of
    the estimates moved onto the truth at the first scan (:func:`from_first_scan`)."""
    truth = loop_run["truth"]
    est = {k: from_first_scan(loop_run[k], truth) for k in ("odometry", "front_end", "graph")}
    ate = {k: ate_rmse(v, truth) for k, v in est.items()}
    end = {k: ate_rmse(est[k][-20:], truth[-20:]) for k in ("front_end", "graph")}
    s = loop_run["slam"].stats()
    assert s["loop_closures_accepted"] >= 1
    assert end["graph"] < 0.5 * end["front_end"], end
    assert ate["graph"] < 1.2 * ate["front_end"] and ate["graph"] < 0.01, ate
    assert ate["front_end"] < 0.1 * ate["odometry"], ate


def test_accepted_closures_agree_with_the_truth(loop_run) -> None:
    truth = loop_run["truth"]
    lc = loop_run["slam"].loop_closures()
    assert len(lc)
    t = truth[:, 0]
    i = np.searchsorted(t, lc[:, 0] - 1e-9)
    j = np.searchsorted(t, lc[:, 1] - 1e-9)
    true_rel = between(truth[i, 1:4], truth[j, 1:4])
    err = between(true_rel, lc[:, 2:5])
    assert np.hypot(err[:, 0], err[:, 1]).max() < 0.1


def test_corrected_trajectory_tracks_revisions(loop_run) -> None:
    slam = loop_run["slam"]
    rev, traj = slam.corrected_trajectory()
    assert rev >= 1 and rev == slam.revision
    assert np.allclose(traj, slam.trajectory())
    grid = slam.occupancy_grid()
    assert grid.shape[0] > 10 and (grid.log_odds > 0).sum() > 100


def drive(segs: np.ndarray, waypoints: list[tuple[float, float]], seed: int, heading_bias: float,
          max_range: float = 5.0, dt: float = 0.3, angles: np.ndarray = ANGLES):
    """Drive through ``waypoints`` (turning on the spot at each); odometry with a heading bias per
    metre and a 3 % scale error; returns odometry, scans, truth rows (t, x, y, theta)."""
    rng = np.random.default_rng(seed)
    x = np.array([*waypoints[0], 0.0])
    odos, scans, truth = [], [], []
    t = 0.0
    for wp in waypoints[1:]:
        while True:
            dx, dy = wp[0] - x[0], wp[1] - x[1]
            dist = math.hypot(dx, dy)
            if dist < 0.05:
                break
            err = (math.atan2(dy, dx) - x[2] + math.pi) % (2 * math.pi) - math.pi
            w = float(np.clip(2.0 * err, -0.8, 0.8))
            v = 0.4 * max(0.0, math.cos(err)) ** 4 * min(1.0, dist / 0.3)
            d = Pose2D(v * dt, 0.0, w * dt)
            x = Pose2D(*x).compose(d).as_array()
            od = Pose2D(d.x * 1.03 + rng.normal(0, 0.005), 0.0, d.theta + heading_bias * d.x + rng.normal(0, 0.002))
            t += dt
            r = ray_cast(x, angles, segs, max_range) + rng.normal(0, 0.01, len(angles))
            odos.append(Odometry(t, od))
            scans.append(Scan(t, angles, r, max_range))
            truth.append((t, *x))
    return odos, scans, np.array(truth)


def test_aliased_corridor_accepts_no_false_closure() -> None:
    """Out and back along a corridor of identical alcoves 2.5 m apart, with odometry drifting and
    a search window wide enough to hold the neighbouring alcoves: every closure accepted matches
    the true relative pose (none jumps an alcove)."""
    segs = corridor(2.5, 25.0)
    odos, scans, truth = drive(segs, [(1.0, 1.0), (23.0, 1.0), (23.0, 0.9), (1.0, 0.9)], seed=1,
                               heading_bias=0.01, dt=0.5)
    slam = GraphSlam(GraphParams(loop_search_space_dimension=6.0))
    est = run(slam, odos, scans, truth[0, 1:4])
    lc = slam.loop_closures()
    s = slam.stats()
    assert s["loop_searches"] > 0
    t = truth[:, 0]
    i = np.searchsorted(t, lc[:, 0] - 1e-9)
    j = np.searchsorted(t, lc[:, 1] - 1e-9)
    err = between(between(truth[i, 1:4], truth[j, 1:4]), lc[:, 2:5])
    assert len(lc) == 0 or np.hypot(err[:, 0], err[:, 1]).max() < 0.3, (s, err)
    assert ate_rmse(est, truth) < 1.0


def test_gtsam_backend_agrees_with_the_scipy_one() -> None:
    """iSAM2 (where gtsam is installed) and the sparse LM reach the same optimum on a noisy ring."""
    pytest.importorskip("gtsam")
    from covplan_plugins.slam.posegraph import GtsamBackend

    rng = np.random.default_rng(5)
    n = 8
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    truth = np.column_stack((4 * np.cos(ang), 4 * np.sin(ang), ang + math.pi / 2))
    g = PoseGraph()
    isam = GtsamBackend()
    for k in range(n):
        x = truth[k] + (rng.normal(0, 0.1, 3) if k else 0)
        g.add_node(x)
        isam.add_node(k, x, first=k == 0)
    for k in range(n):
        e = Edge(k, (k + 1) % n, between(truth[k], truth[(k + 1) % n]) + rng.normal(0, 0.01, 3), np.eye(3) * 1e4)
        isam.add_edge(g.add_edge(e), e)
    optimize(g)
    isam.update(extra_iterations=5)
    assert np.abs(isam.poses(n)[:, :2] - g.poses[:, :2]).max() < 1e-3


def test_front_end_holds_its_heading_along_a_corridor() -> None:
    """28 m down a corridor with odometry that turns 0.02 rad per metre: the front end alone (no
    loop closing) keeps the heading within 0.5 deg of the truth and the cross-corridor position
    within 0.1 m (a front end biased 2e-4 rad per node ended 1.3 deg and 0.38 m off)."""
    segs = recessed_corridor()
    odos, scans, truth = drive(segs, [(1.0, 1.0), (29.0, 1.0)], seed=2, heading_bias=0.02, max_range=6.0,
                               angles=LIDAR)
    est = run(GraphSlam(GraphParams(do_loop_closing=False)), odos, scans, truth[0, 1:4])
    dth = np.degrees(np.abs((est[:, 3] - truth[:, 3] + math.pi) % (2 * math.pi) - math.pi))
    assert dth.max() < 0.5, dth.max()
    assert np.abs(est[:, 2] - truth[:, 2]).max() < 0.1
