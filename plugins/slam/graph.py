"""Graph SLAM: scan-to-local-map matching, correlative loop closures, a sparse pose-graph back end.

Per scan, after ``minimum_travel_distance`` m or ``minimum_travel_heading`` rad of odometry, the
scan becomes a node:

1. **Front end.** It is aligned by point-to-line ICP to the last ``scan_buffer_size`` nodes (the
   running buffer, at their current estimates), from the odometry guess; where too few returns
   find a partner (``link_match_minimum_response_fine``) a correlative search around the guess
   restarts ICP. The match is an edge to the previous node whose information is the fit's
   Hessian (firm across walls, loose along a corridor), next to an odometry edge that holds what
   the scan cannot (a corridor's axis). Scans between nodes are matched too and kept relative to
   their node, so every scan has a pose that follows the graph.
2. **Loop closures.** Nodes at least ``loop_search_minimum_travel`` m back along the path and
   within ``loop_search_maximum_distance`` of the new node are candidates; the chain of
   ``loop_match_minimum_chain_size`` nodes around the nearest one is rasterised and searched by
   branch and bound over +-``loop_search_space_dimension``/2 and +-``loop_search_maximum_angle``,
   then refined by ICP. A match is accepted when its coarse score, its ICP response and the
   smallest eigenvalue of its translational information pass their gates and no pose far from it
   scores ``loop_match_maximum_ambiguity`` as high (an aliased corridor); while the robot keeps
   matching one old chain, later nodes search a small window around the corrected pose instead.
3. **Back end.** Accepted closures enter with a robust kernel (``loop_kernel``) and the graph is
   optimised (Levenberg-Marquardt on sparse normal equations, or gtsam's iSAM2 with
   ``solver: gtsam``). After each optimisation a closure whose residual stays above
   ``loop_max_residual_translation`` / ``_rotation`` disagrees with the rest of the graph: it is
   removed and the graph re-optimised (false-positive protection beyond the gates).
4. **Map.** The occupancy grid is rebuilt from the optimised node poses whenever an optimisation
   moved a mapped node by half a cell or more (at its farthest return), else extended by the new
   nodes (``revision`` counts the optimisations that moved past poses by 1 cm or more).

The trade-off against the particle filter: one trajectory hypothesis, so a wrong closure that
passes every gate would bend the map (the consistency check is the guard), but memory grows with
the scans kept (a few kB each), not with particles times floor area, and past poses are corrected
after the fact (:meth:`GraphSlam.corrected_trajectory`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from covplan.grid import OccupancyGrid
from covplan.interfaces import Options, Slam
from covplan.types import Odometry, Pose2D, Scan, wrap_angle
from covplan_plugins.slam._mapping import GrowingGrid
from covplan_plugins.slam.posegraph import (
    Edge,
    GtsamBackend,
    PoseGraph,
    between,
    compose,
    gtsam_available,
    optimize,
    rotation_info,
)
from covplan_plugins.slam.scanmatch import (
    CorrelativeMatcher,
    PointMap,
    icp,
    scan_normals,
    scan_points,
)


class GraphParams(Options):
    """Option names follow slam_toolbox (Karto) where it has one."""

    resolution: float = Field(0.05, gt=0, description="occupancy grid resolution, m")
    max_laser_range: float = Field(20.0, gt=0, description="returns beyond this are not used, m")
    minimum_travel_distance: float = Field(0.1, ge=0, description="a scan becomes a node after this travel, m")
    minimum_travel_heading: float = Field(0.1, ge=0, description="... or this rotation, rad")
    scan_buffer_size: int = Field(10, ge=1, description="nodes in the running buffer the front end matches against")
    scan_buffer_maximum_scan_distance: float = Field(
        10.0, gt=0, description="buffer nodes farther than this from the new one are left out, m")
    link_match_minimum_response_fine: float = Field(
        0.5, ge=0, le=1, description="front end: below this share of paired returns, search correlatively first")
    match_sigma: float = Field(
        0.02, gt=0, description="std of one paired return, m: scales a match's Hessian into its information "
        "(returns are correlated, so smaller overstates how certain a match is)")
    match_points_correlation: float = Field(
        4.0, ge=1, description="returns per independent measurement (divides the information)")
    odometry_sigma_translation: float = Field(0.1, gt=0, description="odometry std per m travelled")
    odometry_sigma_rotation: float = Field(0.1, gt=0, description="odometry heading std per rad turned")
    odometry_sigma_rotation_per_m: float = Field(0.05, ge=0, description="odometry heading std per m travelled")
    odometry_weight_ratio: float = Field(
        10.0, ge=0, description="an odometry edge is added beside a scan match whose weakest translational "
        "information is below this many times the odometry's (0: only where matching failed); with "
        "scan_matcher_odometry_prior, the directions in which the match weighs the odometry")
    scan_matcher_odometry_prior: bool = Field(
        True, description="front end: the scan match also weighs the odometry's prediction from the last node, "
        "with the odometry's information, in the directions where the scan's is below odometry_weight_ratio "
        "times it (Cartographer's Ceres scan matcher translation/rotation weights, Karto's distance/angle "
        "variance penalties): where a corridor leaves the scan's cost flat the pose keeps the odometry's "
        "instead of following the noise; the edge to the node then carries both informations")
    do_loop_closing: bool = Field(True, description="search for loop closures")
    loop_search_maximum_distance: float = Field(
        4.0, gt=0, description="old nodes closer than this to the new node are loop candidates, m")
    loop_search_minimum_travel: float = Field(
        8.0, gt=0, description="... if at least this far back along the path, m")
    loop_match_minimum_chain_size: int = Field(
        10, ge=1, description="nodes on each side of the nearest candidate in the submap matched against")
    loop_search_space_dimension: float = Field(4.0, gt=0, description="side of the square searched, m")
    loop_search_maximum_angle: float = Field(0.35, gt=0, description="headings searched, +- rad")
    loop_search_angle_step: float = Field(0.01, gt=0, description="heading step of the search, rad")
    loop_search_space_resolution: float = Field(0.05, gt=0, description="cell of the search, m")
    loop_search_space_smear_deviation: float = Field(
        0.05, gt=0, description="std of the likelihood around each submap point, m")
    loop_search_interval: int = Field(
        3, ge=1, description="nodes between full loop searches (a matched chain is followed every node)")
    loop_match_minimum_response_coarse: float = Field(
        0.4, ge=0, le=1, description="minimum mean likelihood of the search's best pose")
    loop_match_minimum_response_fine: float = Field(
        0.6, ge=0, le=1, description="minimum share of returns paired within 10 cm after ICP")
    loop_match_maximum_ambiguity: float = Field(
        0.9, gt=0, le=1, description="reject when a pose 0.5 m or 0.2 rad from the best scores this share of it")
    loop_match_minimum_information: float = Field(
        1.0e4, ge=0, description="minimum smallest eigenvalue of a closure's translational information, 1/m^2 "
        "(a match that slides along a corridor is not a closure)")
    loop_kernel: Literal["none", "huber", "cauchy"] = Field("huber", description="robust kernel of closures")
    loop_kernel_width: float = Field(3.0, gt=0, description="kernel width, whitened units")
    loop_max_residual_translation: float = Field(
        0.08, gt=0, description="after optimising, a closure off by more than this is removed, m")
    loop_max_residual_rotation: float = Field(0.03, gt=0, description="... or by more than this, rad")
    optimize_every: int = Field(
        5, ge=1, description="followed-chain closures collected before optimising (a new closure optimises at once)")
    solver: Literal["auto", "scipy", "gtsam"] = Field(
        "scipy", description="back end: scipy sparse Levenberg-Marquardt, gtsam iSAM2, or auto (gtsam if installed)")
    map_update_interval: int = Field(1, ge=1, description="nodes between map extensions (mapped: every node)")


@dataclass
class _Node:
    t: float
    scan: Scan
    points: np.ndarray
    normals: np.ndarray
    travel: float  #: path length at the node, m


class GraphSlam(Slam):
    """Pose-graph SLAM with ICP front end, branch-and-bound loop closures and a sparse back end."""

    name = "graph"
    description = ("pose-graph SLAM: scan-to-buffer ICP, branch-and-bound loop closures with ambiguity and "
                   "consistency checks, sparse least squares (or gtsam iSAM2); map rebuilt from optimised poses")
    Params = GraphParams

    def __init__(self, params: GraphParams | None = None) -> None:
        super().__init__(params)
        self.reset(Pose2D(0.0, 0.0, 0.0), 0)

    # ----- state --------------------------------------------------------------------------

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        super().reset(initial_pose, seed)
        p: GraphParams = self.params  # type: ignore[assignment]
        self.graph = PoseGraph()
        self.nodes: list[_Node] = []
        self._rows: list[tuple[float, int, np.ndarray]] = []  # (t, node, pose relative to node)
        self._rel = np.zeros(3)  # current pose relative to the last node
        self._odo_since_node = np.zeros(3)
        self._travel = 0.0
        self._start = initial_pose.as_array()
        self.revision = 0
        self.counts = {"loop_closures_accepted": 0, "loop_closures_rejected": 0,
                       "loop_closures_inconsistent": 0, "loop_searches": 0, "front_end_recoveries": 0,
                       "front_end_failures": 0, "optimizations": 0}
        self.rejections: dict[str, int] = {}
        self.events: list[tuple[float, str]] = []  #: (scan time, what): recoveries, failures, removals
        self._pending_loops = 0
        self._last_full = -10**9
        self._lock: tuple[int, int] | None = None  # (node index of the last closure, old node)
        self._grid: GrowingGrid | None = None
        self._grid_nodes = 0
        self._grid_revision = -1
        self._mapped_at = np.zeros((0, 3))  # the node poses the grid was built with
        self._buffer = _ScanMap()  # the front end's target: the last scans near the robot
        self._chain = _ScanMap()  # the loop search's target: a chain of old scans
        use_gtsam = p.solver == "gtsam" or (p.solver == "auto" and gtsam_available())
        if p.solver == "gtsam" and not gtsam_available():
            raise ImportError("slam 'graph' with solver: gtsam needs gtsam: pip install 'covplan[graph]'")
        self._isam = GtsamBackend(p.loop_kernel_width) if use_gtsam else None
        self.backend = "gtsam-isam2" if use_gtsam else "scipy-lm"

    # ----- the Slam interface -------------------------------------------------------------

    def predict(self, odometry: Odometry) -> None:
        d = odometry.delta.as_array()
        self._rel = compose(self._rel, d)
        self._odo_since_node = compose(self._odo_since_node, d)
        self._travel += math.hypot(d[0], d[1])

    def correct(self, scan: Scan) -> None:
        p: GraphParams = self.params  # type: ignore[assignment]
        self._t = scan.t
        pts = scan_points(scan, p.max_laser_range)
        nrm = scan_normals(pts)
        if not self.nodes:
            self._add_node(scan, pts, nrm, compose(self._start, self._rel))
            self._rows.append((scan.t, 0, np.zeros(3)))
            self._rel = np.zeros(3)
            self._odo_since_node = np.zeros(3)
            return
        o = self._odo_since_node
        moved = math.hypot(o[0], o[1]) >= p.minimum_travel_distance or abs(o[2]) >= p.minimum_travel_heading
        guess = self._guess()
        matched, res = self._front_end(pts, nrm, guess)
        if not moved or len(pts) < 10:
            last = len(self.nodes) - 1
            x = matched if res else guess
            self._rel = between(self.graph.poses[last], x)
            self._rows.append((scan.t, last, self._rel.copy()))
            return
        prev = len(self.nodes) - 1
        k = self._add_node(scan, pts, nrm, matched if res else guess)
        for e in link_edges(prev, k, self.graph.poses[prev], matched, res, self._odo_since_node, p):
            self._add_edge(e)
        self._rows.append((scan.t, k, np.zeros(3)))
        self._rel = np.zeros(3)
        self._odo_since_node = np.zeros(3)
        if p.do_loop_closing:
            self._close_loops(k)
        if self._isam is not None:
            self._isam_update()

    @property
    def pose(self) -> Pose2D:
        if not self.nodes:
            return Pose2D(*compose(self._start, self._rel))
        return Pose2D(*map(float, self._guess()))

    @property
    def covariance(self) -> np.ndarray:
        """A nominal scan-matching covariance: the graph keeps no marginals of its poses."""
        return np.diag([1e-4, 1e-4, 1e-5])

    def trajectory(self) -> np.ndarray:
        """One row (t, x, y, theta) per scan, from the current (optimised) node poses."""
        self._flush()
        if not self._rows:
            return np.zeros((0, 4))
        t = np.array([r[0] for r in self._rows])
        k = np.array([r[1] for r in self._rows])
        rel = np.array([r[2] for r in self._rows])
        x = compose(self.graph.poses[k], rel)
        return np.column_stack((t, x))

    @property
    def trajectory_revision(self) -> int:
        return self.revision

    def corrected_trajectory(self) -> tuple[int, np.ndarray]:
        """``(revision, trajectory())``: the past poses as the graph now has them. ``revision``
        grows each time an optimisation moved past poses, so a caller that keeps poses (coverage,
        a route anchored to the map) re-reads them only when it changed."""
        return self.revision, self.trajectory()

    def occupancy_grid(self) -> OccupancyGrid:
        p: GraphParams = self.params  # type: ignore[assignment]
        self._flush()
        if self._grid is None or (self._grid_revision != self.revision and self._map_moved()):
            self._grid = GrowingGrid(p.resolution)
            self._grid_nodes = 0
        self._grid_revision = self.revision
        for k in range(self._grid_nodes, len(self.nodes)):  # nodes not yet mapped
            self._grid.integrate(self.nodes[k].scan, self.graph.poses[k], p.max_laser_range)
        self._mapped_at = np.vstack((self._mapped_at[: self._grid_nodes], self.graph.poses[self._grid_nodes:]))
        self._grid_nodes = len(self.nodes)
        return self._grid.to_grid()

    def _map_moved(self) -> bool:
        """Whether a mapped node has moved since the grid was built by half a cell or more at its
        farthest return (a revision that only nudged the poses keeps the grid: rebuilding it costs
        a scan integration per node, 13 s at 4400 nodes)."""
        p: GraphParams = self.params  # type: ignore[assignment]
        n = len(self._mapped_at)
        if not n:
            return False
        d = self.graph.poses[:n] - self._mapped_at
        reach = min(p.max_laser_range, max(float(self.nodes[0].scan.max_range), 0.0))
        shift = np.hypot(d[:, 0], d[:, 1]) + np.abs(wrap_angle(d[:, 2])) * reach
        return bool(shift.max() >= 0.5 * p.resolution)

    def stats(self) -> dict[str, float | int | str]:
        """Counters for reports: nodes, edges, loop closures accepted/rejected, optimisations."""
        out: dict[str, float | int | str] = {"backend": self.backend, "nodes": len(self.nodes),
                                             "edges": sum(e.active for e in self.graph.edges),
                                             "revision": self.revision}
        out.update(self.counts)
        for k, v in sorted(self.rejections.items()):
            out[f"loop_rejected_{k}"] = v
        return out

    def loop_closures(self) -> np.ndarray:
        """Accepted (still active) closures as rows (t_i, t_j, dx, dy, dtheta): pose j in i's frame."""
        rows = [(self.nodes[e.i].t, self.nodes[e.j].t, *e.z) for e in self.graph.edges if e.kind == "loop" and e.active]
        return np.array(rows, dtype=float).reshape(-1, 5)

    # ----- front end ------------------------------------------------------------------------

    def _guess(self) -> np.ndarray:
        return compose(self.graph.poses[len(self.nodes) - 1], self._rel)

    def _add_node(self, scan: Scan, pts: np.ndarray, nrm: np.ndarray, pose: np.ndarray) -> int:
        k = self.graph.add_node(pose)
        self.nodes.append(_Node(scan.t, scan, pts, nrm, self._travel))
        if self._isam is not None:
            self._isam.add_node(k, pose, first=(k == 0))
        return k

    def _buffer_map(self) -> PointMap:
        p: GraphParams = self.params  # type: ignore[assignment]
        last = len(self.nodes) - 1
        x_last = self.graph.poses[last]
        ks = [k for k in range(max(0, last - p.scan_buffer_size + 1), last + 1)
              if math.hypot(*(self.graph.poses[k, :2] - x_last[:2])) <= p.scan_buffer_maximum_scan_distance]
        key = (self.revision, tuple(ks), self.graph.poses[last].tobytes())
        return self._buffer.of(key, self.nodes, self.graph.poses, ks)

    def _front_end(self, pts: np.ndarray, nrm: np.ndarray, guess: np.ndarray):
        p: GraphParams = self.params  # type: ignore[assignment]
        target = self._buffer_map()
        if target.empty or len(pts) < 10:
            return guess, None
        prior = prior_info = None
        if p.scan_matcher_odometry_prior:  # odometry from the last node, in the fit's units
            prior = compose(self.graph.poses[len(self.nodes) - 1], self._odo_since_node)
            prior_info = rotation_info(odometry_info(self._odo_since_node, p), -float(prior[2])) * (
                p.match_sigma**2 * p.match_points_correlation)
        res = icp(pts, nrm, target, guess, prior=prior, prior_info=prior_info, prior_weak=p.odometry_weight_ratio)
        if res.inliers < p.link_match_minimum_response_fine:
            self.counts["front_end_recoveries"] += 1
            self.events.append((self._t, f"front_end_recovery {res.inliers:.2f}"))
            res2 = recovery_match(pts, nrm, target, guess, self._odo_since_node, p)
            if res2.inliers > res.inliers:
                res = res2
        if res.inliers < 0.5 * p.link_match_minimum_response_fine:
            self.counts["front_end_failures"] += 1
            self.events.append((self._t, f"front_end_failure {res.inliers:.2f}"))
            return guess, None
        return res.pose, res

    def _add_edge(self, e: Edge) -> int:
        k = self.graph.add_edge(e)
        if self._isam is not None:
            self._isam.add_edge(k, e)
        return k

    # ----- loop closures ---------------------------------------------------------------------

    def _reject(self, why: str) -> None:
        self.counts["loop_closures_rejected"] += 1
        self.rejections[why] = self.rejections.get(why, 0) + 1

    def _close_loops(self, k: int) -> None:
        p: GraphParams = self.params  # type: ignore[assignment]
        node = self.nodes[k]
        x = self.graph.poses[k]
        travel = np.array([n.travel for n in self.nodes[:k]])
        old = np.flatnonzero(travel <= node.travel - p.loop_search_minimum_travel)
        if not len(old):
            return
        d = np.hypot(*(self.graph.poses[old, :2] - x[:2]).T)
        near = d <= p.loop_search_maximum_distance
        if not near.any():
            self._lock = None
            return
        c = int(old[near][np.argmin(d[near])])
        locked = self._lock is not None and k - self._lock[0] <= 3 and abs(c - self._lock[1]) <= 3 * p.loop_match_minimum_chain_size
        if not locked and k - self._last_full < p.loop_search_interval:
            return
        chain = loop_chain(c, p.loop_match_minimum_chain_size, int(old[-1]))
        self.counts["loop_searches"] += 1
        if not locked:
            self._last_full = k
        sub = self._chain.of((tuple(chain), self.revision), self.nodes, self.graph.poses, chain)
        if len(sub.points) < 20:
            return
        if locked:  # following a chain already matched: ICP from the corrected estimate
            start = x
        else:
            m = self._chain.matcher(p.loop_search_space_resolution, p.loop_search_space_smear_deviation)
            sr = m.search(node.points, x, p.loop_search_space_dimension / 2, p.loop_search_maximum_angle,
                          p.loop_search_angle_step, ambiguity_ratio=p.loop_match_maximum_ambiguity,
                          min_score=0.5 * p.loop_match_minimum_response_coarse)
            if sr.score < p.loop_match_minimum_response_coarse:
                self._reject("response_coarse")
                return
            if sr.runner_up >= p.loop_match_maximum_ambiguity * sr.score:
                self._reject("ambiguous")
                return
            start = sr.pose
        res = icp(node.points, node.normals, sub, start)
        if res.inliers < p.loop_match_minimum_response_fine:
            self._reject("response_fine")
            return
        info_w = res.hessian / (p.match_sigma**2 * p.match_points_correlation)
        eig = np.linalg.eigvalsh(res.hessian[:2, :2] / p.match_sigma**2)
        if eig[0] < p.loop_match_minimum_information:
            self._reject("degenerate")
            return
        # anchor the edge at the chain node nearest the matched pose
        a = chain[int(np.argmin(np.hypot(*(self.graph.poses[chain, :2] - res.pose[:2]).T)))]
        z = between(self.graph.poses[a], res.pose)
        e = Edge(a, k, z, rotation_info(info_w, float(res.pose[2])), "loop", p.loop_kernel)
        self._add_edge(e)
        self.counts["loop_closures_accepted"] += 1
        if not locked:
            self.events.append((self._t, f"closure {self.nodes[a].t:.2f} score {sr.score:.2f}/{sr.runner_up:.2f}"))
        self._pending_loops += 1
        moved = math.hypot(*(res.pose[:2] - x[:2])) > 0.05 or abs(wrap_angle(res.pose[2] - x[2])) > 0.01
        self._lock = (k, c)
        if moved or not locked or self._pending_loops >= p.optimize_every:
            self._optimize()

    # ----- back end --------------------------------------------------------------------------

    def _isam_update(self, remove: list[int] = (), iterations: int = 0) -> None:
        assert self._isam is not None
        self._isam.update(list(remove), extra_iterations=iterations)
        self.graph.poses = self._isam.poses(len(self.nodes))

    def _flush(self) -> None:
        if self._pending_loops:
            self._optimize()

    def _optimize(self) -> None:
        p: GraphParams = self.params  # type: ignore[assignment]
        self._pending_loops = 0
        before = self.graph.poses.copy()
        removed: list[int] = []
        for _ in range(5):  # optimise, drop inconsistent closures, again
            if self._isam is not None:  # iSAM2 takes one Gauss-Newton step per update: converge
                self._isam_update(removed, iterations=4)
                removed = []
            else:
                optimize(self.graph, kernel_width=p.loop_kernel_width)
            self.counts["optimizations"] += 1
            loops = [i for i, e in enumerate(self.graph.edges) if e.kind == "loop" and e.active]
            if not loops:
                break
            worst = worst_closure(*self.graph.errors(which=loops), p)
            if worst is None:
                break
            self.graph.edges[worst].active = False
            e = self.graph.edges[worst]
            self.events.append((self._t, f"closure_removed {self.nodes[e.i].t:.2f}->{self.nodes[e.j].t:.2f}"))
            removed.append(worst)
            self.counts["loop_closures_inconsistent"] += 1
            self.counts["loop_closures_accepted"] -= 1
            self._lock = None
        if removed and self._isam is not None:
            self._isam_update(removed)
        change = float(np.hypot(*(self.graph.poses[:, :2] - before[:, :2]).T).max()) if len(before) else 0.0
        if change > 0.01:
            self.revision += 1


# ----- steps as functions of their inputs --------------------------------------------------


class _ScanMap:
    """A :class:`PointMap` of some nodes' scans at their poses, rebuilt when its key changes, and
    a correlative matcher over it made on first use."""

    def __init__(self) -> None:
        self.key: object = None
        self.map: PointMap | None = None
        self._matcher: CorrelativeMatcher | None = None

    def of(self, key: object, nodes: list[_Node], poses: np.ndarray, ks: list[int]) -> PointMap:
        if self.key != key:
            self.map = PointMap.from_scans([(nodes[k].points, nodes[k].normals) for k in ks], poses[ks])
            self._matcher = None
            self.key = key
        assert self.map is not None
        return self.map

    def matcher(self, resolution: float, smear: float) -> CorrelativeMatcher:
        if self._matcher is None:
            assert self.map is not None
            self._matcher = CorrelativeMatcher(self.map.points, resolution, smear)
        return self._matcher


def odometry_info(d: np.ndarray, p: GraphParams) -> np.ndarray:
    """The information matrix of an odometry step ``d``: its std grows with the step's length
    and turn, from a floor."""
    trans = math.hypot(d[0], d[1])
    st = p.odometry_sigma_translation * trans + 0.01
    sr = p.odometry_sigma_rotation * abs(d[2]) + p.odometry_sigma_rotation_per_m * trans + 0.002
    return np.diag([1 / st**2, 1 / st**2, 1 / sr**2])


def link_edges(prev: int, k: int, x_prev: np.ndarray, matched: np.ndarray, res, odo: np.ndarray,
               p: GraphParams) -> list[Edge]:
    """The edges from node ``prev`` (at ``x_prev``) to the new node ``k``: the scan match where
    there is one (``res``), the odometry step ``odo`` where there is none or the scan is weak (a
    corridor's axis): elsewhere odometry's bias, small per step but the same every step, would bend
    a loop's correction. A match that weighed the odometry already (``res.prior``) is one edge whose
    information is the scan's plus the odometry's (odometry's share is small wherever the scan
    constrains the pose, so its bias enters only where the scan cannot tell)."""
    odo_info = odometry_info(odo, p)
    if not res:
        return [Edge(prev, k, odo.copy(), odo_info, "odometry")]
    info = rotation_info(res.hessian, float(matched[2])) / (p.match_sigma**2 * p.match_points_correlation)
    if res.prior_info is not None:  # the match weighed the odometry where the scan is weak: one edge
        prior = rotation_info(res.prior_info, float(matched[2])) / (p.match_sigma**2 * p.match_points_correlation)
        return [Edge(prev, k, between(x_prev, matched), info + prior, "scan")]
    edges = [Edge(prev, k, between(x_prev, matched), info, "scan")]
    weak = np.linalg.eigvalsh(info[:2, :2])[0] < p.odometry_weight_ratio * odo_info[0, 0]
    if weak:
        edges.append(Edge(prev, k, odo.copy(), odo_info, "odometry"))
    return edges


def recovery_match(pts: np.ndarray, nrm: np.ndarray, target: PointMap, guess: np.ndarray, o: np.ndarray,
                   p: GraphParams):
    """ICP from a correlative search around ``guess``, for a front end whose ICP failed: in a
    window as wide as the odometry's own step ``o`` (a log whose odometry stalls and then jumps,
    dropped messages, may be off by all of it)."""
    m = CorrelativeMatcher(target.points, p.loop_search_space_resolution, p.loop_search_space_smear_deviation)
    lin = 0.5 + math.hypot(o[0], o[1])
    ang = min(math.pi, 0.25 + abs(o[2]))
    sr = m.search(pts, guess, lin, ang, p.loop_search_angle_step, ambiguity_ratio=1.0)
    return icp(pts, nrm, target, sr.pose)


def loop_chain(c: int, h: int, limit: int) -> list[int]:
    """The chain of old nodes around candidate ``c`` (``h`` each side, none past ``limit``), on a
    stride of ``h // 2`` so that neighbouring candidates share one chain."""
    step = max(1, h // 2)
    c0 = int(round(c / step)) * step
    return list(range(max(0, c0 - h), min(limit, c0 + h) + 1))


def worst_closure(idx: np.ndarray, err: np.ndarray, p: GraphParams) -> int | None:
    """The loop edge (of ``idx``, residuals ``err``) to drop first, or None where every residual is
    within bounds. The worst first: one wrong closure also strains the right ones near it."""
    bad = (np.hypot(err[:, 0], err[:, 1]) > p.loop_max_residual_translation) | (
        np.abs(err[:, 2]) > p.loop_max_residual_rotation)
    if not bad.any():
        return None
    score = np.maximum(np.hypot(err[:, 0], err[:, 1]) / p.loop_max_residual_translation,
                       np.abs(err[:, 2]) / p.loop_max_residual_rotation)
    return idx[int(np.argmax(score))]
