"""EKF SLAM on ``filterpy.kalman.ExtendedKalmanFilter`` with corner landmarks from line segments.

State: the pose (x, y, theta) followed by landmark positions (x_j, y_j). Each scan is split into
clusters at range jumps, every cluster into line segments by split-and-merge, and the corners
between adjacent long segments meeting at 45-135 degrees, and the unoccluded ends of clusters at range jumps, are the landmarks, observed as
(range, bearing). Observations are associated to landmarks by nearest neighbour under a
Mahalanobis (chi-square) gate; unmatched ones far from every landmark start new landmarks, with
their covariance and cross-covariances from the Jacobians of the inverse observation model.
Bearing residuals are wrapped; landmarks seen fewer than ``prune_min_seen`` times within
``prune_after`` scans are dropped from the state. With ``scan_match`` (default) each scan is also
matched against the EKF's own occupancy grid and the matched pose enters as a direct pose
observation (set ``scan_match: false`` for the landmark-only filter). An occupancy grid is built
from the estimated poses.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from covplan.grid import OccupancyGrid
from covplan.interfaces import Options, Slam
from covplan.types import Odometry, Pose2D, Scan, wrap_angle
from covplan_plugins.slam._mapping import PoseMapper


class EkfParams(Options):
    delta: float = Field(0.05, gt=0, description="map resolution, m")
    maxUrange: float = Field(15.0, gt=0, description="usable laser range for landmarks and map, m")
    mapUrange: float = Field(20.0, gt=0, description="usable laser range for the occupancy grid, m")
    srr: float = Field(0.1, ge=0, description="odometry translational std per metre")
    srt: float = Field(0.05, ge=0, description="odometry translational std per radian")
    str_: float = Field(0.06, ge=0, alias="str", description="odometry rotational std per metre")
    stt: float = Field(0.25, ge=0, description="odometry rotational std per radian")
    sigma_range: float = Field(0.05, gt=0, description="corner range std, m")
    sigma_bearing: float = Field(0.02, gt=0, description="corner bearing std, rad")
    split_threshold: float = Field(0.05, gt=0, description="split-and-merge distance threshold, m")
    use_endpoints: bool = Field(True, description="also use unoccluded cluster ends (jump edges) as landmarks")
    min_segment_length: float = Field(0.3, gt=0, description="shortest segment forming a corner, m")
    min_segment_points: int = Field(4, ge=2, description="fewest points of a segment forming a corner")
    gate: float = Field(9.21, gt=0, description="Mahalanobis gate (chi-square 2 dof, 99%)")
    new_landmark: float = Field(30.0, gt=0, description="Mahalanobis distance to every landmark above which a corner is new")
    max_landmarks: int = Field(400, ge=1, description="landmark cap")
    prune_after: int = Field(30, ge=1, description="scans after which a landmark seen fewer than prune_min_seen times is dropped")
    prune_min_seen: int = Field(3, ge=1, description="sightings a landmark needs to survive pruning")
    scan_match: bool = Field(True, description="also observe the pose by matching each scan against the EKF's own grid")
    match_sigma_xy: float = Field(0.03, gt=0, description="std of a scan-matched position, m")
    match_sigma_theta: float = Field(0.01, gt=0, description="std of a scan-matched heading, rad")
    linearUpdate: float = Field(0.1, ge=0, description="map update after this travel, m")
    angularUpdate: float = Field(0.1, ge=0, description="map update after this rotation, rad")

    model_config = {"extra": "forbid", "populate_by_name": True}


def _pose_ekf_class() -> type:
    """filterpy's EKF subclass, built on first use: importing filterpy pulls in scipy.stats
    (seconds), which every ``covplan`` command would otherwise pay for at plugin registration."""
    global _POSE_EKF
    if _POSE_EKF is None:
        from filterpy.kalman import ExtendedKalmanFilter

        class _PoseEKF(ExtendedKalmanFilter):
            """filterpy's EKF with the nonlinear odometry composition as its state transition."""

            def predict_x(self, u=0):  # noqa: D401 - filterpy's hook
                d = np.asarray(u, dtype=float)
                th = float(self.x[2, 0])
                c, s = math.cos(th), math.sin(th)
                self.x[0, 0] += c * d[0] - s * d[1]
                self.x[1, 0] += s * d[0] + c * d[1]
                self.x[2, 0] = wrap_angle(th + d[2])

            def update(self, z, HJacobian, Hx, R=None, args=(), hx_args=(), residual=np.subtract):
                """filterpy's update with the covariance as ``P - K (H P)``, symmetrised.

                Equal to filterpy's Joseph form ``(I-KH) P (I-KH)' + K R K'`` for the optimal
                gain, but O(n^2 m) for m measurements instead of O(n^3): with a few hundred
                landmarks the Joseph form's two n x n products were most of a run's time.
                """
                if z is None:
                    return super().update(z, HJacobian, Hx, R, args, hx_args, residual)
                args = args if isinstance(args, tuple) else (args,)
                hx_args = hx_args if isinstance(hx_args, tuple) else (hx_args,)
                R = self.R if R is None else (np.eye(self.dim_z) * R if np.isscalar(R) else R)
                H = HJacobian(self.x, *args)
                PHT = self.P @ H.T
                self.S = H @ PHT + R
                self.SI = np.linalg.inv(self.S)
                self.K = PHT @ self.SI
                self.y = residual(z, Hx(self.x, *hx_args))
                self.x = self.x + self.K @ self.y
                P = self.P - self.K @ PHT.T
                self.P = (P + P.T) * 0.5
                self._log_likelihood = self._likelihood = self._mahalanobis = None
                self.z = np.array(z, copy=True)
                self.x_post, self.P_post = self.x.copy(), self.P.copy()

            def resize(self, dim_x: int) -> None:
                """Grow the state (new entries zero) keeping x and P."""
                old = self.dim_x
                x = np.zeros((dim_x, 1))
                x[:old] = self.x[:old]
                P = np.zeros((dim_x, dim_x))
                P[:old, :old] = self.P[:old, :old]
                self.dim_x = dim_x
                self.x, self.P = x, P
                self.F = np.eye(dim_x)
                self.Q = np.zeros((dim_x, dim_x))
                self._I = np.eye(dim_x)
                self.x_prior, self.P_prior = x.copy(), P.copy()
                self.x_post, self.P_post = x.copy(), P.copy()

        _POSE_EKF = _PoseEKF
    return _POSE_EKF


_POSE_EKF: type | None = None

def _split(points: np.ndarray, thr: float) -> list[tuple[int, int]]:
    """Split-and-merge (iterative end-point fit) of ordered points: index ranges [a, b] inclusive."""
    out: list[tuple[int, int]] = []
    stack = [(0, len(points) - 1)]
    while stack:  # one iteration per segment
        a, b = stack.pop()
        if b - a < 2:
            out.append((a, b))
            continue
        p, q = points[a], points[b]
        d = q - p
        n = math.hypot(d[0], d[1])
        seg = points[a : b + 1] - p
        dist = np.abs(seg[:, 0] * d[1] - seg[:, 1] * d[0]) / max(n, 1e-9)
        k = int(np.argmax(dist))
        if dist[k] > thr:
            stack.append((a + k, b))
            stack.append((a, a + k))
        else:
            out.append((a, b))
    out.sort()
    # merge neighbours that are collinear within the threshold
    merged: list[tuple[int, int]] = []
    for a, b in out:
        if merged:
            a0, _ = merged[-1]
            p, q = points[a0], points[b]
            d = q - p
            n = math.hypot(d[0], d[1])
            seg = points[a0 : b + 1] - p
            if n > 0 and float(np.abs(seg[:, 0] * d[1] - seg[:, 1] * d[0]).max()) / n <= thr:
                merged[-1] = (a0, b)
                continue
        merged.append((a, b))
    return merged


def _fit_line(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total least-squares line: (centroid, unit direction)."""
    c = pts.mean(axis=0)
    u, s, vt = np.linalg.svd(pts - c, full_matrices=False)
    return c, vt[0]


def extract_corners(scan: Scan, params: EkfParams) -> np.ndarray:
    """Corner points (k, 2) in the robot frame."""
    r = np.asarray(scan.ranges, dtype=float)
    a = np.asarray(scan.angles, dtype=float)
    ok = np.isfinite(r) & (r > 0.05) & (r < min(scan.max_range, params.maxUrange))
    idx = np.nonzero(ok)[0]
    if len(idx) < 2 * params.min_segment_points:
        return np.zeros((0, 2))
    pts = np.column_stack((r[idx] * np.cos(a[idx]), r[idx] * np.sin(a[idx])))
    step = np.hypot(*np.diff(pts, axis=0).T)
    dphi = np.abs(np.diff(a[idx]))
    jump = (step > np.maximum(0.15, 4.0 * r[idx][1:] * dphi)) | (np.diff(idx) > 3)
    bounds = np.concatenate(([0], np.nonzero(jump)[0] + 1, [len(pts)]))
    corners = []
    rr = r[idx]
    for c0, c1 in zip(bounds[:-1], bounds[1:], strict=True):  # per cluster
        cl = pts[c0:c1]
        if len(cl) < params.min_segment_points:
            continue
        if params.use_endpoints and len(cl) >= params.min_segment_points:
            # cluster ends that are not occluded: the neighbouring beam returns from farther away
            length = float(np.hypot(*(cl[-1] - cl[0])))
            if length >= params.min_segment_length:
                if c0 > 0 and idx[c0] - idx[c0 - 1] == 1 and rr[c0 - 1] > rr[c0] + 0.3:
                    corners.append(cl[0])
                if c1 < len(pts) and idx[c1] - idx[c1 - 1] == 1 and rr[c1] > rr[c1 - 1] + 0.3:
                    corners.append(cl[-1])
        if len(cl) < 2 * params.min_segment_points:
            continue
        segs = _split(cl, params.split_threshold)
        lines = []
        for s0, s1 in segs:
            seg = cl[s0 : s1 + 1]
            length = float(np.hypot(*(seg[-1] - seg[0])))
            good = len(seg) >= params.min_segment_points and length >= params.min_segment_length
            lines.append((good, s0, s1, _fit_line(seg) if good else None))
        for (g0, _, e0, l0), (g1, b1, _, l1) in zip(lines[:-1], lines[1:], strict=True):
            if not (g0 and g1) or b1 - e0 > 2:
                continue
            (c_a, d_a), (c_b, d_b) = l0, l1
            cross = d_a[0] * d_b[1] - d_a[1] * d_b[0]
            if abs(cross) < math.sin(math.radians(45)):
                continue
            # intersection c_a + t d_a = c_b + s d_b
            w = c_b - c_a
            t = (w[0] * d_b[1] - w[1] * d_b[0]) / cross
            p = c_a + t * d_a
            if np.hypot(*(p - cl[e0])) > 0.2:
                continue
            corners.append(p)
    return np.array(corners).reshape(-1, 2)


class EkfSlam(Slam):
    """EKF SLAM (filterpy) over corner landmarks, with an occupancy grid from its poses."""

    name = "ekf"
    description = "EKF SLAM (filterpy) with split-and-merge corner landmarks, Mahalanobis gating"
    Params = EkfParams

    def __init__(self, params: EkfParams | None = None) -> None:
        super().__init__(params)
        self.reset(Pose2D(0.0, 0.0, 0.0), 0)

    def reset(self, initial_pose: Pose2D, seed: int) -> None:
        super().reset(initial_pose, seed)
        p: EkfParams = self.params  # type: ignore[assignment]
        self.ekf = _pose_ekf_class()(dim_x=3, dim_z=2)
        self.ekf.x = initial_pose.as_array().reshape(3, 1)
        self.ekf.P = np.eye(3) * 1e-9
        self.n_lm = 0
        self.seen = np.zeros(0, dtype=int)
        self.born = np.zeros(0, dtype=int)
        self.n_scans = 0
        self.rows: list[tuple[float, float, float, float]] = []
        self.mapper = PoseMapper(p.delta, p.mapUrange, p.linearUpdate, p.angularUpdate)
        self.R1 = np.diag([p.sigma_range**2, p.sigma_bearing**2])
        self.n_updates = 0
        self.n_pruned = 0  # landmarks dropped as unconfirmed

    def predict(self, odometry: Odometry) -> None:
        p: EkfParams = self.params  # type: ignore[assignment]
        d = odometry.delta.as_array()
        n = self.ekf.dim_x
        th = float(self.ekf.x[2, 0])
        c, s = math.cos(th), math.sin(th)
        F = np.eye(n)
        F[0, 2] = -s * d[0] - c * d[1]
        F[1, 2] = c * d[0] - s * d[1]
        trans, rot = math.hypot(d[0], d[1]), abs(d[2])
        st = p.srr * trans + p.srt * rot
        sr = p.stt * rot + p.str_ * trans
        V = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        Q = np.zeros((n, n))
        Q[:3, :3] = V @ np.diag([st**2 + 1e-8, (0.5 * st) ** 2 + 1e-8, sr**2 + 1e-8]) @ V.T
        self.ekf.F, self.ekf.Q = F, Q
        # P = F P F' + Q only touches the pose rows/columns: do it cheaply, then the mean
        P = self.ekf.P
        Fp = F[:3, :3]
        P[:3, :] = Fp @ P[:3, :]
        P[:, :3] = P[:, :3] @ Fp.T
        P[:3, :3] += Q[:3, :3]
        self.ekf.predict_x(d)
        self.ekf.x_prior, self.ekf.P_prior = self.ekf.x.copy(), P.copy()

    def _predicted(self, j: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted (range, bearing) of landmarks ``j`` and their pose/landmark Jacobian blocks."""
        x = self.ekf.x[:, 0]
        lx, ly = x[3 + 2 * j], x[4 + 2 * j]
        dx, dy = lx - x[0], ly - x[1]
        q = np.maximum(dx * dx + dy * dy, 1e-12)
        r = np.sqrt(q)
        z = np.column_stack((r, wrap_angle(np.arctan2(dy, dx) - x[2])))
        Hp = np.zeros((len(j), 2, 3))
        Hp[:, 0, 0], Hp[:, 0, 1] = -dx / r, -dy / r
        Hp[:, 1, 0], Hp[:, 1, 1], Hp[:, 1, 2] = dy / q, -dx / q, -1.0
        Hl = -Hp[:, :, :2]
        return z, Hp, Hl

    def correct(self, scan: Scan) -> None:
        p: EkfParams = self.params  # type: ignore[assignment]
        self.n_scans += 1
        if self.n_scans % 10 == 0:
            self._prune()
        corners = extract_corners(scan, p)
        if len(corners):
            z_obs = np.column_stack((np.hypot(corners[:, 0], corners[:, 1]), np.arctan2(corners[:, 1], corners[:, 0])))
            self._associate_and_update(z_obs)
        if p.scan_match and self.mapper.last is not None:
            self._scan_match_update(scan)
        x = self.ekf.x[:3, 0]
        self.rows.append((scan.t, float(x[0]), float(x[1]), float(x[2])))
        self.mapper.maybe_integrate(scan, x.copy())

    def _scan_match_update(self, scan: Scan) -> None:
        """Observe the pose by hill-climbing the scan against the EKF's own occupancy grid."""
        from covplan_plugins.slam._fields import DistanceField, distance_fields
        from covplan_plugins.slam._mapping import scan_beams
        from covplan_plugins.slam._scan_match import match_scans

        p: EkfParams = self.params  # type: ignore[assignment]
        g = self.mapper.grid
        hits, _, _ = scan_beams(scan, p.mapUrange)
        if len(hits) < 20 or not g.lo.size:
            return
        x0 = self.ekf.x[:3, 0].copy()
        reach = float(np.hypot(hits[:, 0], hits[:, 1]).max()) + 1.0
        c0 = np.floor((x0[:2] - reach) / g.res).astype(int) - np.array([g.ix0, g.iy0])
        c1 = np.floor((x0[:2] + reach) / g.res).astype(int) - np.array([g.ix0, g.iy0]) + 1
        c0 = np.maximum(c0, 0)
        c1 = np.minimum(c1, np.array(g.lo.shape[::-1]))
        if np.any(c1 - c0 < 8):
            return
        win = g.lo[c0[1] : c1[1], c0[0] : c1[0]]
        field = DistanceField(distance_fields(win[None], 1), (c0 + [g.ix0, g.iy0]) * g.res, g.res)
        pts = hits[None]
        xm, score = match_scans(field, x0[None], pts, np.ones(pts.shape[:2]), np.zeros(1, dtype=np.int64),
                                [(0.15, 0.1, 0.1, 2), (0.05, 0.05, 0.05, 5)])
        if score[0] < 0.3 * len(hits):
            return
        R = np.diag([p.match_sigma_xy**2, p.match_sigma_xy**2, p.match_sigma_theta**2])
        n = self.ekf.dim_x
        H = np.zeros((3, n))
        H[:, :3] = np.eye(3)

        def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            y = a - b
            y[2] = wrap_angle(y[2])
            return y

        self.ekf.dim_z = 3
        self.ekf.update(xm[0].reshape(3, 1), lambda x: H, lambda x: x[:3], R=R, residual=residual)
        self.ekf.x[2, 0] = wrap_angle(self.ekf.x[2, 0])

    def _associate_and_update(self, z_obs: np.ndarray) -> None:
        p: EkfParams = self.params  # type: ignore[assignment]
        matches: list[tuple[int, int]] = []
        new: list[int] = []
        if self.n_lm:
            j = np.arange(self.n_lm)
            z_hat, Hp, Hl = self._predicted(j)
            P = self.ekf.P
            Ppp = P[:3, :3]
            li = 3 + 2 * j
            Pll = np.stack([P[li, li], P[li, li + 1], P[li + 1, li], P[li + 1, li + 1]], -1).reshape(-1, 2, 2)
            Ppl = np.stack([P[:3, li], P[:3, li + 1]], -1)  # (3, L, 2)
            Ppl = Ppl.transpose(1, 0, 2)  # (L, 3, 2)
            S = (
                Hp @ Ppp @ Hp.transpose(0, 2, 1)
                + Hp @ Ppl @ Hl.transpose(0, 2, 1)
                + Hl @ Ppl.transpose(0, 2, 1) @ Hp.transpose(0, 2, 1)
                + Hl @ Pll @ Hl.transpose(0, 2, 1)
                + self.R1
            )
            Si = np.linalg.inv(S)
            nu = z_obs[:, None, :] - z_hat[None, :, :]
            nu[..., 1] = wrap_angle(nu[..., 1])
            d2 = np.einsum("oli,lij,olj->ol", nu, Si, nu)
            used = np.zeros(self.n_lm, dtype=bool)
            for o in np.argsort(d2.min(axis=1)):  # per observation (a handful per scan)
                row = np.where(used, np.inf, d2[o])
                k = int(np.argmin(row))
                if row[k] < p.gate:
                    matches.append((int(o), k))
                    used[k] = True
                elif d2[o].min() > p.new_landmark:
                    new.append(int(o))
        else:
            new = list(range(len(z_obs)))
        if matches:
            self._update(z_obs, matches)
        for o in new:
            if self.n_lm >= p.max_landmarks:
                break
            self._add_landmark(z_obs[o])

    def _update(self, z_obs: np.ndarray, matches: list[tuple[int, int]]) -> None:
        obs = np.array([m[0] for m in matches])
        lms = np.array([m[1] for m in matches])
        n = self.ekf.dim_x
        k = len(matches)

        def hjac(x: np.ndarray) -> np.ndarray:
            _, Hp, Hl = self._predicted(lms)
            H = np.zeros((2 * k, n))
            for i, lm in enumerate(lms):  # per matched landmark
                H[2 * i : 2 * i + 2, :3] = Hp[i]
                H[2 * i : 2 * i + 2, 3 + 2 * lm : 5 + 2 * lm] = Hl[i]
            return H

        def hx(x: np.ndarray) -> np.ndarray:
            z, _, _ = self._predicted(lms)
            return z.reshape(-1, 1)

        def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            y = a - b
            y[1::2] = wrap_angle(y[1::2])
            return y

        self.ekf.dim_z = 2 * k
        R = np.kron(np.eye(k), self.R1)
        self.ekf.update(z_obs[obs].reshape(-1, 1), hjac, hx, R=R, residual=residual)
        self.ekf.x[2, 0] = wrap_angle(self.ekf.x[2, 0])
        self.seen[lms] += 1
        self.n_updates += 1

    def _add_landmark(self, z: np.ndarray) -> None:
        x = self.ekf.x[:, 0]
        r, b = float(z[0]), float(z[1])
        a = x[2] + b
        c, s = math.cos(a), math.sin(a)
        lm = np.array([x[0] + r * c, x[1] + r * s])
        Gx = np.array([[1, 0, -r * s], [0, 1, r * c]])
        Gz = np.array([[c, -r * s], [s, r * c]])
        n = self.ekf.dim_x
        self.ekf.resize(n + 2)
        self.ekf.x[n : n + 2, 0] = lm
        P = self.ekf.P
        P[n : n + 2, :n] = Gx @ P[:3, :n]
        P[:n, n : n + 2] = P[n : n + 2, :n].T
        P[n : n + 2, n : n + 2] = Gx @ P[:3, :3] @ Gx.T + Gz @ self.R1 @ Gz.T
        self.n_lm += 1
        self.seen = np.append(self.seen, 1)
        self.born = np.append(self.born, self.n_scans)

    def _prune(self) -> None:
        """Drop landmarks seen too rarely (spurious corners) from the state."""
        p: EkfParams = self.params  # type: ignore[assignment]
        drop = (self.seen < p.prune_min_seen) & (self.n_scans - self.born > p.prune_after)
        if not drop.any():
            return
        keep_lm = ~drop
        keep = np.concatenate(([True, True, True], np.repeat(keep_lm, 2)))
        x, P = self.ekf.x[keep], self.ekf.P[np.ix_(keep, keep)]
        self.ekf.dim_x = 3
        self.ekf.resize(len(x))
        self.ekf.x, self.ekf.P = x.copy(), P.copy()
        self.seen, self.born = self.seen[keep_lm], self.born[keep_lm]
        self.n_lm = int(keep_lm.sum())
        self.n_pruned += int(drop.sum())

    @property
    def pose(self) -> Pose2D:
        x = self.ekf.x[:3, 0]
        return Pose2D(float(x[0]), float(x[1]), float(x[2]))

    @property
    def covariance(self) -> np.ndarray:
        return self.ekf.P[:3, :3].copy()

    @property
    def landmarks(self) -> np.ndarray:
        return self.ekf.x[3:, 0].reshape(-1, 2).copy()

    def trajectory(self) -> np.ndarray:
        return np.array(self.rows, dtype=float).reshape(-1, 4)

    def occupancy_grid(self) -> OccupancyGrid:
        return self.mapper.grid.to_grid()
