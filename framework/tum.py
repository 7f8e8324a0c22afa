"""TUM trajectory files and the trajectory errors evo computes from them (ATE, RPE).

A TUM file has one pose a line: ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, a unit
quaternion, space-separated; ``#`` starts a comment). covplan's poses are planar: ``tz = 0`` and
the quaternion is a rotation about z.

The errors follow evo's definitions, so that the same files give the same figures:

* :func:`ate` (evo ``ape``, ``translation_part``): per matched pose the distance between the
  reference and estimated positions, after an optional alignment of the estimate onto the
  reference: ``"none"`` (evo without ``-a``; what ``covplan run`` reports as ``ate_rmse_m``, both
  trajectories starting in the mission's frame), ``"se3"`` (evo ``-a``: Umeyama's least-squares
  rotation and translation over all matched positions), ``"sim3"`` (evo ``-as``, with scale) or
  ``"origin"`` (evo ``--align_origin``: the first poses made equal).
* :func:`rpe` (evo ``rpe``, ``translation_part`` / ``angle_deg``, ``delta`` frames, consecutive
  pairs): for pose pairs (i, i + delta) the error ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``, its
  translation's norm and its rotation angle. This is the relation metric of
  :mod:`covplan.slam_eval` with the relations taken from the reference.

Poses are matched like evo's ``associate_trajectories``: each pose of the shorter trajectory to
the nearest stamp of the other within ``max_diff`` seconds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: the statistics evo reports for every error
STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def planar_to_tum(traj: np.ndarray) -> np.ndarray:
    """Rows (t, x, y, theta) as TUM rows (t, x, y, 0, 0, 0, sin(theta/2), cos(theta/2))."""
    tr = np.asarray(traj, dtype=float).reshape(-1, 4)
    half = tr[:, 3] / 2.0
    z = np.zeros(len(tr))
    return np.column_stack((tr[:, 0], tr[:, 1], tr[:, 2], z, z, z, np.sin(half), np.cos(half)))


def tum_to_planar(rows: np.ndarray) -> np.ndarray:
    """TUM rows as (t, x, y, yaw); yaw of each quaternion about z."""
    r = np.asarray(rows, dtype=float).reshape(-1, 8)
    qx, qy, qz, qw = r[:, 4], r[:, 5], r[:, 6], r[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return np.column_stack((r[:, 0], r[:, 1], r[:, 2], yaw))


def format_tum(traj: np.ndarray) -> str:
    """The TUM text of planar rows (t, x, y, theta); rows with a non-finite value are left out."""
    rows = planar_to_tum(traj)
    rows = rows[np.isfinite(rows).all(axis=1)]
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    lines += [f"{r[0]:.9f} " + " ".join(f"{v:.9f}" for v in r[1:]) for r in rows]
    return "\n".join(lines) + "\n"


def write_tum(path: str | Path, traj: np.ndarray) -> Path:
    """Write planar rows (t, x, y, theta) as a TUM file (atomically)."""
    from covplan.outputs import atomic_write_text

    path = Path(path)
    atomic_write_text(path, format_tum(traj))
    return path


def read_tum(path: str | Path) -> np.ndarray:
    """The (n, 8) rows of a TUM file, sorted by time."""
    from covplan.errors import MissionError

    path = Path(path)
    rows = []
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"cannot read the trajectory: {exc}", file=path) from None
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        try:
            v = [float(x) for x in s]
        except ValueError:
            raise MissionError("malformed TUM line", file=path, line=lineno) from None
        if len(v) != 8:
            raise MissionError("a TUM line needs 8 numbers: timestamp tx ty tz qx qy qz qw",
                               file=path, line=lineno)
        rows.append(v)
    arr = np.array(rows, dtype=float).reshape(-1, 8)
    return arr[np.argsort(arr[:, 0], kind="stable")]


def write_run_tum(out_dir: str | Path, trajectory: np.ndarray) -> list[Path]:
    """``trajectory_est.tum`` and, where every row has a true pose, ``trajectory_true.tum`` from
    an online run's trajectory rows (t, x_true, y_true, theta_true, x_est, y_est, theta_est, ...)."""
    out_dir = Path(out_dir)
    tr = np.asarray(trajectory, dtype=float)
    if tr.ndim != 2 or len(tr) == 0:
        return []
    written = [write_tum(out_dir / "trajectory_est.tum", tr[:, [0, 4, 5, 6]])]
    if np.isfinite(tr[:, 1:4]).all():
        written.append(write_tum(out_dir / "trajectory_true.tum", tr[:, [0, 1, 2, 3]]))
    return written


# ----- matching and alignment ----------------------------------------------------------------


def associate(t_ref: np.ndarray, t_est: np.ndarray, max_diff: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i_ref, i_est) of matched stamps: every stamp of the shorter sequence to the
    nearest of the other within ``max_diff`` (evo's nearest-time association)."""
    t_ref, t_est = np.asarray(t_ref, float), np.asarray(t_est, float)
    swap = len(t_est) < len(t_ref)
    short, long_ = (t_est, t_ref) if swap else (t_ref, t_est)
    if len(long_) == 0 or len(short) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    order = np.argsort(long_, kind="stable")
    ls = long_[order]
    j = np.clip(np.searchsorted(ls, short), 1, max(1, len(ls) - 1))
    if len(ls) == 1:
        k = np.zeros(len(short), int)
    else:
        k = np.where(np.abs(short - ls[j - 1]) <= np.abs(ls[j] - short), j - 1, j)
    ok = np.abs(ls[k] - short) <= max_diff
    i_short, i_long = np.flatnonzero(ok), order[k[ok]]
    return (i_long, i_short) if swap else (i_short, i_long)


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, c) minimising sum |dst_i - (c R src_i + t)|^2 (Umeyama 1991), for (n, m) points."""
    x = np.asarray(src, dtype=float)
    y = np.asarray(dst, dtype=float)
    n, m = x.shape
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    sigma_x = float((xc**2).sum()) / n
    cov = yc.T @ xc / n
    u, d, vt = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(float).eps) < m - 1:
        raise ValueError("degenerate point sets: the alignment is not defined (all poses on a line?)")
    s = np.eye(m)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        s[m - 1, m - 1] = -1.0
    r = u @ s @ vt
    c = float(np.trace(np.diag(d) @ s)) / sigma_x if with_scale else 1.0
    t = my - c * r @ mx
    return r, t, c


def _stats(err: np.ndarray) -> dict[str, float]:
    if not len(err):
        return {k: math.nan for k in STATS}
    return {
        "rmse": float(np.sqrt(np.mean(err**2))),
        "mean": float(np.mean(err)),
        "median": float(np.median(err)),
        "std": float(np.std(err)),
        "min": float(np.min(err)),
        "max": float(np.max(err)),
        "sse": float(np.sum(err**2)),
    }


def _matched(ref: np.ndarray, est: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    ref = np.asarray(ref, dtype=float)
    est = np.asarray(est, dtype=float)
    i, j = associate(ref[:, 0], est[:, 0], max_diff)
    if not len(i):
        raise ValueError(f"no matching timestamps within {max_diff} s between the trajectories")
    return ref[i], est[j]


def ate(ref: np.ndarray, est: np.ndarray, align: str = "none", max_diff: float = 0.01) -> dict[str, float]:
    """Absolute trajectory error of TUM rows ``est`` against ``ref`` (see the module docstring):
    evo's statistics of the position errors, plus ``n`` (matched poses)."""
    r, e = _matched(ref, est, max_diff)
    pr, pe = r[:, 1:4], e[:, 1:4]
    if align in ("se3", "sim3"):
        rot, t, c = umeyama(pe, pr, with_scale=align == "sim3")
        pe = c * pe @ rot.T + t
    elif align == "origin":
        a, b = _se3(r[:1])[0], _se3(e[:1])[0]
        fix = a @ np.linalg.inv(b)
        pe = pe @ fix[:3, :3].T + fix[:3, 3]
    elif align != "none":
        raise ValueError(f"unknown alignment {align!r}: none, se3, sim3 or origin")
    out = _stats(np.linalg.norm(pr - pe, axis=1))
    out["n"] = len(pr)
    return out


def _se3(rows: np.ndarray) -> np.ndarray:
    """(n, 4, 4) homogeneous matrices of TUM rows."""
    r = np.asarray(rows, dtype=float).reshape(-1, 8)
    x, y, z, w = r[:, 4], r[:, 5], r[:, 6], r[:, 7]
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    m = np.zeros((len(r), 4, 4))
    m[:, 0, 0] = 1 - 2 * (y * y + z * z)
    m[:, 0, 1] = 2 * (x * y - z * w)
    m[:, 0, 2] = 2 * (x * z + y * w)
    m[:, 1, 0] = 2 * (x * y + z * w)
    m[:, 1, 1] = 1 - 2 * (x * x + z * z)
    m[:, 1, 2] = 2 * (y * z - x * w)
    m[:, 2, 0] = 2 * (x * z - y * w)
    m[:, 2, 1] = 2 * (y * z + x * w)
    m[:, 2, 2] = 1 - 2 * (x * x + y * y)
    m[:, :3, 3] = r[:, 1:4]
    m[:, 3, 3] = 1.0
    return m


def rpe(ref: np.ndarray, est: np.ndarray, delta: int = 1, max_diff: float = 0.01) -> dict[str, float]:
    """Relative pose error of TUM rows over pose pairs (i, i + delta), i = 0, delta, 2 delta, ...
    (evo ``rpe --delta delta --delta_unit f``): ``trans_*`` (m) and ``rot_*_deg`` statistics."""
    r, e = _matched(ref, est, max_diff)
    if delta < 1:
        raise ValueError("delta must be at least 1 frame")
    ids = np.arange(0, len(r), delta)
    i, j = ids[:-1], ids[1:]
    qr, qe = _se3(r), _se3(e)
    inv = np.linalg.inv
    dr = inv(qr[i]) @ qr[j]
    de = inv(qe[i]) @ qe[j]
    err = inv(dr) @ de
    trans = np.linalg.norm(err[:, :3, 3], axis=1)
    rm = err[:, :3, :3]
    # the rotation angle as atan2(sin, cos): precise for small angles too (arccos is not)
    sin = 0.5 * np.linalg.norm(np.stack((rm[:, 2, 1] - rm[:, 1, 2], rm[:, 0, 2] - rm[:, 2, 0],
                                         rm[:, 1, 0] - rm[:, 0, 1]), axis=1), axis=1)
    cos = (np.trace(rm, axis1=1, axis2=2) - 1.0) / 2.0
    rot = np.degrees(np.arctan2(sin, cos))
    out = {f"trans_{k}": v for k, v in _stats(trans).items()}
    out.update({f"rot_{k}_deg": v for k, v in _stats(rot).items()})
    out["n"] = len(i)
    return out
