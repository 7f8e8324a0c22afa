"""The online run's figures: planned vs driven, the trajectories over the SLAM map, the coverage
over time, and the events (skipped legs, re-plans, guard stops, bumps) over the map and in time.
Functions of what the run recorded; they draw and save, nothing else."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from covplan.types import Plan, Pose2D


def draw_driven(path: Path, name: str, plan: Plan, world, tr: np.ndarray, start: Pose2D) -> None:
    """Planned vs driven (true and estimated) path over the area (and the true world)."""
    from covplan.figures import draw_polygon, new_axes, save_figure

    fig, ax = new_axes(f"{name}: planned vs driven")
    draw_polygon(ax, plan.area, label="area")
    if world is not None and not world.equals(plan.area):
        for k, g in enumerate(getattr(world, "geoms", [world])):
            draw_polygon(ax, g, face="none", edge="#b22222", lw=0.6, label="true world" if k == 0 else None)
    p = plan.path
    ax.plot(p[:, 0], p[:, 1], color="#888888", lw=0.8, label="planned")
    if np.isfinite(tr[:, 1]).all():
        ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=1.2, label="driven (true)")
    ax.plot(tr[:, 4], tr[:, 5], color="#ff7f0e", lw=1.0, ls="--", label="estimated")
    ax.plot([start.x], [start.y], "go", ms=5, label="start")
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def draw_map(path: Path, name: str, grid, tr: np.ndarray, replans: list[dict[str, Any]], start: Pose2D) -> None:
    """True and estimated trajectories over the final SLAM map (the paper's Fig. 8 g, h)."""
    from covplan.figures import new_axes, save_figure

    fig, ax = new_axes(f"{name}: trajectories over the SLAM map")
    if grid is not None:
        h, w = grid.shape
        x0, y0 = grid.origin
        ax.imshow(np.flipud(grid.to_image()), cmap="gray", origin="lower", vmin=0, vmax=255,
                  extent=(x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution))
    if np.isfinite(tr[:, 1]).all():
        ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=1.0, label="true")
    ax.plot(tr[:, 4], tr[:, 5], color="#ff7f0e", lw=0.8, ls="--", label="estimated")
    for r in replans:
        ax.plot(r["pose"][0], r["pose"][1], "rx", ms=8)
    ax.plot([start.x], [start.y], "go", ms=5, label="start")
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def draw_coverage(path: Path, name: str, coverage, replans: list[dict[str, Any]]) -> None:
    """The estimated covered ratio over time, a dotted line at each re-plan."""
    from covplan.figures import new_axes, save_figure

    fig, ax = new_axes(f"{name}: coverage over time")
    ax.set_aspect("auto")
    hist = np.asarray(coverage.history) if coverage.history else np.zeros((0, 2))
    target = coverage.target_area or 1.0
    if len(hist):
        ax.plot(hist[:, 0], hist[:, 1] / target, lw=1.2, label="A_cov / A (estimated poses)")
    for r in replans:
        ax.axvline(r["t"], color="r", lw=0.8, ls=":")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("covered ratio")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="lower right", fontsize=8)
    save_figure(fig, path)


def draw_events(path: Path, name: str, area, tr: np.ndarray, coverage, logs) -> None:
    """What the loop did and where: the skipped legs (numbered) and the re-plans over the
    map with the true trajectory, and a timeline of the coverage with every re-plan, skip,
    guard stop and bump."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from covplan.figures import draw_polygon, save_figure

    fig, (ax, tl) = plt.subplots(1, 2, figsize=(14, 6), dpi=100, gridspec_kw={"width_ratios": [3, 2]})
    ax.set_aspect("equal")
    ax.set_title(f"{name}: skipped legs (red) and re-plans (x)")
    draw_polygon(ax, area, lw=0.6)
    if np.isfinite(tr[:, 1]).all():
        ax.plot(tr[:, 1], tr[:, 2], color="#1f77b4", lw=0.5, alpha=0.7, label="driven (true)")
    for i, sk in enumerate(logs.skips):
        leg = np.asarray(sk["leg"], float).reshape(-1, 2)
        if len(leg) > 1:
            ax.plot(leg[:, 0], leg[:, 1], color="#d62728", lw=2.0, label="skipped" if i == 0 else None)
        ax.annotate(str(i + 1), sk["pose"][:2], fontsize=6, color="#d62728")
    for i, r in enumerate(logs.replans):
        ax.plot(r["pose"][0], r["pose"][1], "kx", ms=7, label="re-plan" if i == 0 else None)
    ax.legend(loc="upper right", fontsize=7)
    tl.set_title("timeline")
    hist = np.asarray(coverage.history) if coverage.history else np.zeros((0, 2))
    target = coverage.target_area or 1.0
    if len(hist):
        tl.plot(hist[:, 0], hist[:, 1] / target, lw=1.2, label="A_cov / A (estimated)")
    for i, r in enumerate(logs.replans):
        tl.axvline(r["t"], color="k", lw=0.8, ls=":", label="re-plan" if i == 0 else None)
    rows = [("skips", logs.skips, "#d62728", 0.06), ("guard stops", logs.guard, "#7f7f7f", 0.03),
            ("bumps", logs.bumps, "#000000", 0.0)]
    for label, log, colour, y in rows:
        if log:
            tl.plot([g["t"] for g in log], [y] * len(log), "|", color=colour, ms=10, label=label)
    tl.set_xlabel("t [s]")
    tl.set_ylabel("covered ratio")
    tl.set_ylim(-0.02, 1.02)
    tl.legend(loc="lower right", fontsize=7)
    save_figure(fig, path)
