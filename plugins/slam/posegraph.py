"""A planar pose graph and its sparse least-squares back ends.

Nodes are poses (x, y, theta) in the world; an edge (i, j, z, info) says "pose j seen from pose i
is z", with information matrix ``info`` expressed in the frame of pose j. The error of an edge
is ``z^-1 (+) (x_i^-1 (+) x_j)`` (tangent coordinates), so ``e' info e`` is its cost.

:func:`optimize` is Levenberg-Marquardt on the whole graph with analytic Jacobians, assembled
into one sparse normal matrix and solved by SuperLU (scipy): exact, with no linearisation kept
between calls, so a loop closure that moves the graph far is relinearised everywhere. Edges may
carry a robust kernel (Huber or Cauchy, applied to the whitened error norm by iteratively
reweighting): an edge far from agreeing with the rest pulls less. :class:`GtsamBackend` does the
same with gtsam's iSAM2 where that library is installed: incremental, so each update costs what
the new edges touch rather than the whole graph.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from covplan.types import wrap_angle


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a (+) b for (..., 3) arrays."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack((a[..., 0] + c * b[..., 0] - s * b[..., 1], a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap_angle(a[..., 2] + b[..., 2])), axis=-1)


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise pose of b in a's frame, a^-1 (+) b, for (..., 3) arrays."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack((c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])), axis=-1)


@dataclass
class Edge:
    i: int
    j: int
    z: np.ndarray  #: measured pose of j in i's frame
    info: np.ndarray  #: 3 x 3 information in j's frame
    kind: str = "odometry"  #: "odometry", "scan" (front end), "loop"
    kernel: str = "none"  #: "none", "huber" or "cauchy"
    active: bool = True


@dataclass
class PoseGraph:
    """Poses and edges; the first node is held fixed (the gauge)."""

    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    edges: list[Edge] = field(default_factory=list)

    def add_node(self, pose: np.ndarray) -> int:
        self.poses = np.vstack((self.poses, np.asarray(pose, dtype=float).reshape(1, 3)))
        return len(self.poses) - 1

    def add_edge(self, edge: Edge) -> int:
        self.edges.append(edge)
        return len(self.edges) - 1

    def _arrays(self, which: list[int] | None = None):
        idx = [k for k, e in enumerate(self.edges) if e.active] if which is None else which
        ii = np.array([self.edges[k].i for k in idx], dtype=np.int64)
        jj = np.array([self.edges[k].j for k in idx], dtype=np.int64)
        zz = np.array([self.edges[k].z for k in idx], dtype=float).reshape(-1, 3)
        info = np.array([self.edges[k].info for k in idx], dtype=float).reshape(-1, 3, 3)
        kern = np.array([{"none": 0, "huber": 1, "cauchy": 2}[self.edges[k].kernel] for k in idx], dtype=np.int64)
        return idx, ii, jj, zz, info, kern

    def errors(self, poses: np.ndarray | None = None, which: list[int] | None = None) -> tuple[list[int], np.ndarray]:
        """(edge indices, (m, 3) errors in the edges' tangent coordinates)."""
        x = self.poses if poses is None else poses
        idx, ii, jj, zz, _, _ = self._arrays(which)
        return idx, edge_errors(x, ii, jj, zz)


def edge_errors(x: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray) -> np.ndarray:
    return between(zz, between(x[ii], x[jj]))


def _jacobians(x: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray):
    """Errors (m, 3) and their Jacobians wrt pose i and pose j, each (m, 3, 3)."""
    xi, xj = x[ii], x[jj]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(zz[:, 2]), np.sin(zz[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    # A = Rz^T Ri^T with Rz^T = [[cz, sz], [-sz, cz]], Ri^T = [[ci, si], [-si, ci]]
    r00, r01 = cz * ci - sz * si, cz * si + sz * ci
    r10, r11 = -sz * ci - cz * si, -sz * si + cz * ci
    e = edge_errors(x, ii, jj, zz)
    m = len(ii)
    ji = np.zeros((m, 3, 3))
    jj_ = np.zeros((m, 3, 3))
    ji[:, 0, 0], ji[:, 0, 1] = -r00, -r01
    ji[:, 1, 0], ji[:, 1, 1] = -r10, -r11
    # d/dtheta_i of Ri^T d = [-si dx + ci dy, -ci dx - si dy]
    gx, gy = -si * dx + ci * dy, -ci * dx - si * dy
    ji[:, 0, 2] = cz * gx + sz * gy
    ji[:, 1, 2] = -sz * gx + cz * gy
    ji[:, 2, 2] = -1.0
    jj_[:, 0, 0], jj_[:, 0, 1] = r00, r01
    jj_[:, 1, 0], jj_[:, 1, 1] = r10, r11
    jj_[:, 2, 2] = 1.0
    return e, ji, jj_


def _robust_weights(chi2: np.ndarray, kern: np.ndarray, width: float) -> np.ndarray:
    """IRLS weights rho'(chi2) for the whitened squared errors ``chi2``."""
    w = np.ones_like(chi2)
    r = np.sqrt(np.maximum(chi2, 0.0))
    hub = kern == 1
    w[hub] = np.where(r[hub] <= width, 1.0, width / np.maximum(r[hub], 1e-12))
    cau = kern == 2
    w[cau] = 1.0 / (1.0 + chi2[cau] / (width * width))
    return w


def _cost(e: np.ndarray, info: np.ndarray, kern: np.ndarray, width: float) -> float:
    chi2 = np.einsum("mi,mij,mj->m", e, info, e)
    c = chi2.copy()
    hub = kern == 1
    r = np.sqrt(np.maximum(chi2[hub], 0.0))
    c[hub] = np.where(r <= width, chi2[hub], 2 * width * r - width * width)
    cau = kern == 2
    c[cau] = width * width * np.log1p(chi2[cau] / (width * width))
    return float(c.sum())


@dataclass
class OptimizeResult:
    iterations: int
    initial_cost: float
    final_cost: float
    max_change: float  #: largest position change of any node, m


def optimize(graph: PoseGraph, iterations: int = 20, kernel_width: float = 3.0, tolerance: float = 1e-6,
             fixed: int = 0) -> OptimizeResult:
    """Levenberg-Marquardt over every pose but ``fixed``; updates ``graph.poses`` in place."""
    n = len(graph.poses)
    _, ii, jj, zz, info, kern = graph._arrays()
    x0 = graph.poses.copy()
    if n < 2 or not len(ii):
        return OptimizeResult(0, 0.0, 0.0, 0.0)
    x = x0.copy()
    e = edge_errors(x, ii, jj, zz)
    cost = _cost(e, info, kern, kernel_width)
    cost0 = cost
    lam = 1e-4
    rows_i = (3 * ii[:, None] + np.arange(3)[None, :])  # (m, 3)
    rows_j = (3 * jj[:, None] + np.arange(3)[None, :])
    blocks = [(rows_i, rows_i), (rows_i, rows_j), (rows_j, rows_i), (rows_j, rows_j)]
    it = 0
    for it in range(1, iterations + 1):  # noqa: B007 - reported
        e, ji, jjac = _jacobians(x, ii, jj, zz)
        chi2 = np.einsum("mi,mij,mj->m", e, info, e)
        w = _robust_weights(chi2, kern, kernel_width)
        wi = info * w[:, None, None]
        hi = np.einsum("mki,mkl,mlj->mij", ji, wi, ji)
        hij = np.einsum("mki,mkl,mlj->mij", ji, wi, jjac)
        hj = np.einsum("mki,mkl,mlj->mij", jjac, wi, jjac)
        bi = np.einsum("mki,mkl,ml->mi", ji, wi, e)
        bj = np.einsum("mki,mkl,ml->mi", jjac, wi, e)
        vals = [hi, hij, hij.transpose(0, 2, 1), hj]
        r_all = np.concatenate([np.repeat(a, 3, axis=1).reshape(-1) for a, _ in blocks])
        c_all = np.concatenate([np.tile(b, (1, 3)).reshape(-1) for _, b in blocks])
        v_all = np.concatenate([v.reshape(-1) for v in vals])
        H = sp.csc_matrix((v_all, (r_all, c_all)), shape=(3 * n, 3 * n))
        b = np.zeros(3 * n)
        np.add.at(b, rows_i.reshape(-1), bi.reshape(-1))
        np.add.at(b, rows_j.reshape(-1), bj.reshape(-1))
        keep = np.ones(3 * n, dtype=bool)
        keep[3 * fixed : 3 * fixed + 3] = False
        Hk = H[keep][:, keep]
        bk = b[keep]
        diag = Hk.diagonal()
        improved = False
        for _ in range(8):  # damping adjustments
            A = Hk + sp.diags(lam * np.maximum(diag, 1e-9) + 1e-12)
            try:
                dx = spla.spsolve(A.tocsc(), -bk)
            except RuntimeError:
                lam *= 10
                continue
            if not np.all(np.isfinite(dx)):
                lam *= 10
                continue
            step = np.zeros(3 * n)
            step[keep] = dx
            xn = x + step.reshape(n, 3)
            xn[:, 2] = wrap_angle(xn[:, 2])
            en = edge_errors(xn, ii, jj, zz)
            cn = _cost(en, info, kern, kernel_width)
            if cn <= cost:
                improved = True
                rel = (cost - cn) / max(cost, 1e-12)
                x, cost = xn, cn
                lam = max(lam / 3, 1e-9)
                break
            lam *= 10
        if not improved or rel < tolerance:
            break
    graph.poses = x
    change = float(np.hypot(*(x[:, :2] - x0[:, :2]).T).max())
    return OptimizeResult(it, cost0, cost, change)


class GtsamBackend:
    """iSAM2 (gtsam) kept beside a :class:`PoseGraph`: new nodes and edges are added
    incrementally; removing an edge (a rejected loop closure) removes its factor."""

    def __init__(self, kernel_width: float = 3.0) -> None:
        import gtsam

        self.gtsam = gtsam
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.kernel_width = kernel_width
        self.pending_graph = gtsam.NonlinearFactorGraph()
        self.pending_values = gtsam.Values()
        self.factor_of_edge: dict[int, int] = {}
        self.pending_edges: list[int] = []
        self.n_factors = 0

    def add_node(self, k: int, pose: np.ndarray, first: bool) -> None:
        g = self.gtsam
        self.pending_values.insert(k, g.Pose2(*map(float, pose)))
        if first:
            noise = g.noiseModel.Diagonal.Sigmas(np.array([1e-6, 1e-6, 1e-8]))
            self.pending_graph.add(g.PriorFactorPose2(k, g.Pose2(*map(float, pose)), noise))
            self.pending_edges.append(-1)

    def add_edge(self, idx: int, edge: Edge) -> None:
        g = self.gtsam
        # gtsam's Pose2 tangent is (x, y, theta) in the local frame, as ours
        model = g.noiseModel.Gaussian.Information(np.asarray(edge.info, dtype=float))
        if edge.kernel == "huber":
            model = g.noiseModel.Robust.Create(g.noiseModel.mEstimator.Huber.Create(self.kernel_width), model)
        elif edge.kernel == "cauchy":
            model = g.noiseModel.Robust.Create(g.noiseModel.mEstimator.Cauchy.Create(self.kernel_width), model)
        self.pending_graph.add(g.BetweenFactorPose2(edge.i, edge.j, g.Pose2(*map(float, edge.z)), model))
        self.pending_edges.append(idx)

    def update(self, remove_edges: list[int] = (), extra_iterations: int = 0) -> None:
        removed = [self.factor_of_edge.pop(k) for k in remove_edges if k in self.factor_of_edge]
        res = self.isam.update(self.pending_graph, self.pending_values, removed)
        new_idx = list(res.getNewFactorsIndices())
        for k, f in zip(self.pending_edges, new_idx, strict=True):
            if k >= 0:
                self.factor_of_edge[k] = f
        self.pending_graph = self.gtsam.NonlinearFactorGraph()
        self.pending_values = self.gtsam.Values()
        self.pending_edges = []
        for _ in range(extra_iterations):
            self.isam.update()

    def poses(self, n: int) -> np.ndarray:
        est = self.isam.calculateEstimate()
        out = np.empty((n, 3))
        for k in range(n):
            p = est.atPose2(k)
            out[k] = (p.x(), p.y(), p.theta())
        return out


def gtsam_available() -> bool:
    try:
        import gtsam  # noqa: F401
    except ImportError:
        return False
    return True


def rotation_info(info: np.ndarray, theta: float) -> np.ndarray:
    """An information matrix of a world-frame (x, y, theta) perturbation expressed in the frame of
    a pose with heading ``theta`` (the frame the edges' errors are in)."""
    c, s = math.cos(theta), math.sin(theta)
    b = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return b.T @ info @ b
