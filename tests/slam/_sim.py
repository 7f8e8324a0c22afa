"""A tiny seeded simulator for the SLAM tests: a polygon world, ray casting, noisy odometry."""

from __future__ import annotations

import math

import numpy as np

from covplan.types import Odometry, Pose2D, Scan


def world_segments() -> np.ndarray:
    """Walls of a 20 x 10 m two-room world with a few boxes, as (k, 4) segments."""
    polys = [
        [(0, 0), (20, 0), (20, 10), (0, 10)],  # outer walls
        [(3, 3), (4.5, 3), (4.5, 4), (3, 4)],
        [(14, 6), (15, 6), (15, 8), (14, 8)],
        [(6, 7), (7.5, 7), (7.5, 7.6), (6, 7.6)],
        [(16, 1.5), (17.2, 1.5), (17.2, 2.5), (16, 2.5)],
    ]
    segs = []
    for poly in polys:
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            segs.append((*a, *b))
    # the dividing wall with a 2 m door between y = 4 and y = 6
    segs += [(10, 0, 10, 4), (10, 6, 10, 10), (9.8, 0, 9.8, 4), (9.8, 6, 9.8, 10), (9.8, 4, 10, 4), (9.8, 6, 10, 6)]
    return np.array(segs, dtype=float)


def ray_cast(pose: np.ndarray, angles: np.ndarray, segs: np.ndarray, max_range: float) -> np.ndarray:
    """Ranges of beams from ``pose`` at robot-frame ``angles`` (nan = no hit), vectorised."""
    a = angles + pose[2]
    d = np.stack((np.cos(a), np.sin(a)), -1)[:, None, :]  # (n, 1, 2)
    p = segs[None, :, :2]
    e = segs[None, :, 2:] - p
    o = pose[None, None, :2]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    w = p - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(ok, t, np.inf).min(axis=1)
    r[r > max_range] = np.nan
    return r


def waypoint_path() -> list[tuple[float, float]]:
    return [(2, 2), (8, 2), (8, 5), (12, 5), (18, 4), (18, 8.5), (12, 8.5), (11, 5), (8, 5), (8, 8.5), (2, 8.5), (2, 2), (8, 2)]


def simulate(seed: int = 0, n_beams: int = 360, fov: float = 2 * math.pi, dt: float = 0.2,
             noise: float = 1.0) -> tuple[list[Odometry], list[Scan], np.ndarray]:
    """Drive the waypoint loop; returns odometry increments, scans and the true poses (t, x, y, th)."""
    rng = np.random.default_rng(seed)
    segs = world_segments()
    if fov >= 2 * math.pi - 1e-9:
        angles = -math.pi + np.arange(n_beams) * (2 * math.pi / n_beams)
    else:
        angles = -fov / 2 + np.arange(n_beams) * (fov / (n_beams - 1))
    wps = waypoint_path()
    x = np.array([wps[0][0], wps[0][1], 0.0])
    truth, odos, scans = [], [], []
    t = 0.0
    v_max, w_max = 0.4, 0.8
    for wp in wps[1:]:
        while True:
            dx, dy = wp[0] - x[0], wp[1] - x[1]
            dist = math.hypot(dx, dy)
            if dist < 0.05:
                break
            err = (math.atan2(dy, dx) - x[2] + math.pi) % (2 * math.pi) - math.pi
            w = float(np.clip(2.0 * err, -w_max, w_max))
            v = v_max * max(0.0, math.cos(err)) ** 4 * min(1.0, dist / 0.3)
            true_d = Pose2D(v * dt, 0.0, w * dt)
            new = Pose2D(*x).compose(true_d)
            # odometry: scale error, a heading drift and white noise
            od = Pose2D(
                true_d.x * (1 + 0.03 * noise) + rng.normal(0, 0.01 * noise * abs(true_d.x) + 1e-4),
                rng.normal(0, 0.005 * noise * abs(true_d.x) + 1e-5),
                true_d.theta * (1 + 0.02 * noise) + 0.01 * noise * true_d.x + rng.normal(0, 0.02 * noise * abs(true_d.theta) + 0.003 * noise * abs(true_d.x) + 1e-5),
            )
            x = new.as_array()
            t += dt
            r = ray_cast(x, angles, segs, 12.0)
            r = r + rng.normal(0, 0.01, r.shape)
            odos.append(Odometry(t, od))
            scans.append(Scan(t, angles, r, 12.0))
            truth.append((t, *x))
    return odos, scans, np.array(truth)


def run(slam, odos, scans, start: np.ndarray, seed: int = 0) -> np.ndarray:
    slam.reset(Pose2D(*start), seed)
    for o, s in zip(odos, scans, strict=True):
        slam.predict(o)
        slam.correct(s)
    return slam.trajectory()


def ate_rmse(est: np.ndarray, truth: np.ndarray) -> float:
    """Position RMSE (both start at the true start, so no alignment)."""
    return float(np.sqrt(((est[:, 1:3] - truth[:, 1:3]) ** 2).sum(1).mean()))
