"""Figures like the paper's Fig. 8(a)-(d): area, decomposition with sweeps, total path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from covplan.types import Plan


def new_axes(title: str):
    """A new figure with one equal-aspect axes titled ``title`` (the Agg backend: no screen)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return fig, ax


def draw_polygon(ax, poly, face="#dfe8f5", edge="#1f3b73", lw=1.5, label=None, alpha=1.0):
    """Fill and outline a polygon and its holes on ``ax`` as one patch."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    verts, codes = [], []
    for ring in [poly.exterior, *poly.interiors]:
        c = np.asarray(ring.coords)
        verts.extend(c)
        codes.extend([MplPath.MOVETO] + [MplPath.LINETO] * (len(c) - 2) + [MplPath.CLOSEPOLY])
    ax.add_patch(PathPatch(MplPath(verts, codes), facecolor=face, edgecolor=edge, lw=lw, label=label, alpha=alpha))


def _scalebar(ax, extent: float) -> None:
    from matplotlib.font_manager import FontProperties
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    nice = [0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000]
    length = max([n for n in nice if n <= extent / 4] or [nice[0]])
    bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", "lower right", pad=0.4, frameon=True,
                          size_vertical=extent / 200, fontproperties=FontProperties(size=8))
    ax.add_artist(bar)


def save_figure(fig, path: Path) -> None:
    """Lay out, write and close a figure (creating its folder)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _finish(fig, ax, plan: Plan, path: Path) -> None:
    minx, miny, maxx, maxy = plan.area.bounds
    pad = 0.05 * max(maxx - minx, maxy - miny)
    ax.set_xlim(min(minx, plan.start[0]) - pad, max(maxx, plan.start[0]) + pad)
    ax.set_ylim(min(miny, plan.start[1]) - pad, max(maxy, plan.start[1]) + pad)
    _scalebar(ax, max(maxx - minx, maxy - miny))
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def write_plan_figures(out_dir: Path, plan: Plan, name: str = "") -> list[Path]:
    """area.png, decomposition.png and path.png in ``out_dir/figures``."""
    import matplotlib.cm as cm

    fdir = out_dir / "figures"
    written = []
    fig, ax = new_axes(f"{name}: area ({int(plan.metrics.get('n_vertices', 0))} vertices)")
    draw_polygon(ax, plan.area, label="area")
    ax.plot(*plan.start, "r*", ms=12, label="start")
    _finish(fig, ax, plan, fdir / "area.png")
    written.append(fdir / "area.png")

    fig, ax = new_axes(f"{name}: decomposition ({len(plan.cells)} cells) and sweep patterns")
    colors = cm.tab20(np.linspace(0, 1, max(len(plan.cells), 2)))
    order = {v.cell: pos for pos, v in enumerate(plan.visits)}
    for i, (cell, pat) in enumerate(zip(plan.cells, plan.patterns, strict=True)):
        draw_polygon(ax, cell, face=colors[i % len(colors)], edge="k", lw=0.8, alpha=0.35,
                      label="cells" if i == 0 else None)
        p = pat.variant(plan.visits[order[i]].variant if i in order else 0)
        ax.plot(p[:, 0], p[:, 1], "-", color="#333333", lw=0.6, label="sweeps" if i == 0 else None)
        c = cell.representative_point()
        ax.text(c.x, c.y, str(order.get(i, "?")), fontsize=8, ha="center", va="center",
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.7})
    ax.plot(*plan.start, "r*", ms=12, label="start")
    _finish(fig, ax, plan, fdir / "decomposition.png")
    written.append(fdir / "decomposition.png")

    fig, ax = new_axes(f"{name}: total path, {plan.metrics.get('path_length_m', 0):.1f} m")
    draw_polygon(ax, plan.area, label="area")
    styles = {"sweep": ("#1565c0", 0.9), "turn": ("#2e7d32", 0.9), "transit": ("#e65100", 1.6)}
    shown = set()
    for seg in plan.segments:
        color, lw = styles[seg.kind]
        ax.plot(seg.points[:, 0], seg.points[:, 1], "-", color=color, lw=lw,
                label=seg.kind if seg.kind not in shown else None)
        shown.add(seg.kind)
    ax.plot(*plan.start, "r*", ms=12, label="start")
    _finish(fig, ax, plan, fdir / "path.png")
    written.append(fdir / "path.png")
    return written
