"""Boustrophedon Cellular Decomposition (Choset & Pignon, 2000) by a sweep over vertex events.

The area is turned so the slice direction (``angle_deg``) is vertical, and a vertical slice sweeps
it left to right, stopping at every vertex (the events are sorted once, O(n log n)). Between events
the open cells are kept bottom to top, each bounded by a floor edge and a ceiling edge:

* **IN**: both edges of the vertex go right and the wedge between them is free space: a cell opens;
* **OUT**: both edges come from the left, convex: the cell between them closes;
* **split**: both edges go right around an obstacle (reflex): the cell containing the vertex
  closes at the slice through it and two cells open, below and above the obstacle;
* **merge**: both edges come from the left (reflex): the two cells on either side close at the
  slice and one cell opens;
* **middle**: one edge in, one out: the floor or ceiling of its cell moves on to the next edge.

Choset's cells (``cells: monotone``) are therefore **monotone, not necessarily convex**: every
line parallel to the slices meets a cell in one segment, but the floor and ceiling chains may bend
both ways. Such a cell is covered exactly only by sweeping it along the slices; the boustrophedon
pattern sweeps every cell in its own MSA direction and clips the lines to the cell, which loses
coverage (and its turns may cross a notch) on a non-convex cell. So the default, ``cells: convex``,
also slices at every reflex middle vertex (each piece is then convex: a trapezoidal decomposition at
the reflex vertices), then merges adjacent pieces back while the union stays convex and the MSA
cost (paper Eq. 4) does not grow. The cuts are still all parallel: a uni-directional decomposition.

A jagged wall (a scanned room, a noisy map, a finely sampled curve) has a reflex vertex every few
centimetres, and exact convexity needs a cut at each: hundreds of cells thinner than a swath, each
swept by a line of its own. ``merge_concavity`` (a fraction of the coverage width; 0, exact convex cells, by
default) then merges neighbours further while the union stays within that distance of its convex
hull, with two spacings of slack on the MSA criterion (the cell change a merge saves is a transit
out of one cell and into the next): a tenth of the cells or fewer on a jagged outline, for a little
coverage. Such cells are **nearly convex** (within that distance of their hull); the boustrophedon pattern keeps their
path inside the area by pulling back the line ends whose straight turn would cross a wall notch.
It is off by default: the merge is about quadratic in the cells, where exact convexity grows as
n log n (docs/results.md has the figures).

``cells: monotone_merged`` keeps Choset's monotone cells instead (slicing also where a reflex wall
corner turns by more than ``reflex_cut_deg``, 30 degrees: a room's corner, not a jag) and merges
neighbours while the union stays monotone across the slices, up to jags of 5 % of a swath, and no
vertex of its floor or ceiling lies more than a quarter swath inside the chord a spacing either
side (a notch, or the step a hole's first vertex leaves, that a boustrophedon turn would cross).
Such cells are **monotone, not convex**; the boustrophedon pattern sweeps a non-convex cell along
a direction it is monotone across and pulls back line ends whose turn would leave the area. On a
jagged outline this gives a handful of cells where ``convex`` gives hundreds. Off by default:
around holes its cells leave wedges at the holes' sides, and a wall bent by a hair can leave its
outer line short.

``angle_deg: auto`` tries the area's edge directions (the longest total length first, at most
``max_candidates``), sweeps each (monotone cells), estimates the plan's turns from the cells' MSA
widths (lines - 1 per cell, as the boustrophedon pattern counts lines, plus one per cell change)
and keeps the direction with the fewest.

Degeneracies: events are ordered by (x, y), which is the sweep of an infinitesimally rotated frame
(symbolic perturbation), so vertical edges, collinear vertices and several vertices at one x need no
special case: zero-width cells between slices at one x have zero area and are dropped, and slices
through a vertex include that vertex in both neighbouring cells. Angles that are multiples of 90
degrees rotate exactly. Cell vertices are the area's own coordinates or slice points shared by the
cells on both sides, so the cells partition the area exactly.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field
from shapely.geometry import Polygon

from covplan.geometry import MONOTONE_JAG, edge_directions, reversals
from covplan.interfaces import Decomposer, Options, PlanContext
from covplan_plugins.decomposition._polygon_utils import (
    exact_rotation,
    finish_cells,
    from_frame,
    greedy_merge,
    hull_widths,
    order_cells,
    oriented_rings,
    to_frame,
)


class BCDParams(Options):
    angle_deg: float | Literal["auto"] = Field(
        "auto",
        description=(
            "direction of the sweep line (the slices) in degrees from +x; 'auto': the area edge "
            "direction with the fewest estimated turns over all cells"
        ),
    )
    cells: Literal["convex", "monotone", "monotone_merged"] = Field(
        "convex",
        description=(
            "'convex' (default): also slice at reflex vertices, then merge neighbours while convex and "
            "the MSA cost does not grow; 'monotone': Choset's cells, swept well only along the slices; "
            "'monotone_merged': Choset's cells, neighbours merged while the union stays monotone "
            "across the slices (up to jags of 5 % of a swath) with no notch a turn could cross "
            "(fewest cells on a jagged outline; the pattern sweeps such a cell along a monotone direction)"
        ),
    )
    max_candidates: int = Field(
        24, ge=1, description="for 'auto': how many edge directions (longest total length first) are tried"
    )
    merge_concavity: float = Field(
        0.0,
        ge=0,
        le=0.5,
        description=(
            "for 'convex': also merge neighbours whose union is nearly convex, its boundary within this "
            "fraction of the coverage width of its convex hull, with two sweep spacings of slack on the MSA "
            "criterion (0: exactly convex cells). A jagged wall otherwise leaves a cut at every reflex "
            "vertex: hundreds of cells thinner than a swath"
        ),
    )


def x_monotone(cycle: list[int], pts: np.ndarray, tol: float = 0.0) -> bool:
    """Does every vertical line meet the cycle's polygon (sweep frame) in one segment, up to jags
    of ``tol`` in x? (Its boundary turns back in x twice by more than ``tol``.)"""
    return reversals(pts[cycle, 0], tol) <= 2


def chain_notch(cycle: list[int], pts: np.ndarray, reach: float) -> float:
    """The deepest notch of an x-monotone cycle (sweep frame) at the scale of ``reach``: for each
    vertex, how far it lies inside the chord of its own chain (floor or ceiling) between the
    points ``reach`` to its left and right (clamped to the chain), measured across the chord. A boustrophedon turn along the slices joins line ends
    about a spacing apart by a straight segment: a notch deeper than the ends' inset puts it
    across the wall, a step in a chain (a cut left where a cell beside a hole was merged) the same."""
    q = pts[cycle]
    n = len(q)
    by_x = np.lexsort((q[:, 1], q[:, 0]))  # x, then y
    lo_x, hi_x = q[by_x[0], 0], q[by_x[-1], 0]
    left, right = by_x[q[by_x, 0] == lo_x], by_x[q[by_x, 0] == hi_x]
    # CCW: the floor runs from the lowest leftmost vertex forward to the lowest rightmost one,
    # the ceiling from the highest rightmost back to the highest leftmost (vertical end sides in neither)
    f0, f1, c0, c1 = int(left[0]), int(right[0]), int(right[-1]), int(left[-1])
    k_floor = [(f0 + k) % n for k in range((f1 - f0) % n + 1)]
    k_ceil = [(c0 + k) % n for k in range((c1 - c0) % n + 1)][::-1]
    worst = 0.0
    for ks, sign in ((k_floor, 1.0), (k_ceil, -1.0)):
        c = q[ks]
        x, y = c[:, 0], c[:, 1]
        order = np.argsort(x, kind="stable")
        xs, ys = x[order], y[order]
        ya, yb = np.interp(x - reach, xs, ys), np.interp(x + reach, xs, ys)
        xa, xb = np.maximum(x - reach, xs[0]), np.minimum(x + reach, xs[-1])
        run = np.maximum(xb - xa, 1e-300)
        t = np.clip((x - xa) / run, 0.0, 1.0)
        # the vertex's distance across the chord (not in y: a steep chain's jitter is not a notch)
        depth = sign * (y - (ya + t * (yb - ya))) * run / np.hypot(run, yb - ya)
        worst = max(worst, float(np.max(depth)))
    return worst


def merge_monotone(cells: list[list[int]], pts: np.ndarray, reach: float, max_notch: float,
                   jag: float = 0.0, keep_cut: np.ndarray | None = None) -> list[list[int]]:
    """Neighbouring monotone cells (sweep frame) merged while the union stays monotone across the
    slices, smallest first: the boustrophedon pattern sweeps a monotone cell along the slices
    with one segment per line, so a cut the sweep events made where the union needs none (a
    wall's jitter at a split or merge, the cell beside a hole's first vertex) only adds a cell
    change. A slice through a point flagged in ``keep_cut`` (a steep wall edge's end) stays."""
    areas = {i: abs(_cyc_area(c, pts)) for i, c in enumerate(cells)}
    scale = max(areas.values(), default=1.0) or 1.0

    def cost(ids: list[int]) -> float:  # merging always saves the same; smaller parts first
        return 1.0 + abs(_cyc_area(ids, pts)) / scale * 1e-3

    def accept(m: list[int], a: list[int], b: list[int]) -> bool:
        if not x_monotone(m, pts, jag):
            return False
        if keep_cut is not None and keep_cut[list(set(a) & set(b))].any():
            return False
        return chain_notch(m, pts, reach) <= max_notch

    return greedy_merge(cells, pts, cost, accept=accept)


def _cyc_area(cycle: list[int], pts: np.ndarray) -> float:
    q = pts[cycle]
    return 0.5 * float(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(np.roll(q[:, 0], -1), q[:, 1]))


class _Open:
    __slots__ = ("floor", "ceil", "fpts", "cpts")

    def __init__(self, floor: int, ceil: int, fpts: list[int], cpts: list[int]) -> None:
        self.floor = floor  # edge ids (edge e runs from vertex e to nxt[e])
        self.ceil = ceil
        self.fpts = fpts  # point ids along the floor, left to right
        self.cpts = cpts  # point ids along the ceiling, left to right


class SweepError(RuntimeError):
    """The sweep met a configuration it cannot order (only on invalid or touching rings)."""


def sweep(p: np.ndarray, prv: np.ndarray, nxt: np.ndarray, convex: bool = False,
          reflex_cut_deg: float = 0.0) -> tuple[np.ndarray, list[list[int]]]:
    """BCD of rings given as vertices ``p`` (n, 2) with ring neighbours ``prv``/``nxt`` (interior on
    the left of every edge), slices vertical. Returns (points, cells as CCW cycles of point ids):
    the first n points are ``p``, the rest slice points. ``convex`` also slices at every reflex
    middle vertex, ``reflex_cut_deg`` > 0 at those where the boundary turns by more than that."""
    n = len(p)
    closed = _Sweep(p, prv, nxt, convex, reflex_cut_deg).run()
    pts = np.vstack([p, np.asarray(closed.extra, dtype=float).reshape(-1, 2)])
    scale = float(np.ptp(p[:, 0]) + np.ptp(p[:, 1])) ** 2 if n else 1.0
    return pts, finish_cells(closed.cells, pts, 1e-15 * scale)


class _Sweep:
    """One left-to-right sweep of :func:`sweep`: the open cells bottom to top (``active``), the
    cell and side owning each boundary edge, the slice points made so far and the closed cells.
    Each vertex is an event: IN or split (both edges go right), OUT or merge (both go left), or a
    middle vertex (one each way), which continues a floor or ceiling or, where reflex, slices."""

    def __init__(self, p: np.ndarray, prv: np.ndarray, nxt: np.ndarray, convex: bool,
                 reflex_cut_deg: float) -> None:
        self.cut_cos = math.cos(math.radians(reflex_cut_deg)) if reflex_cut_deg > 0 else math.inf
        self.convex = convex
        self.n = n = len(p)
        self.X = p[:, 0].tolist()
        self.Y = p[:, 1].tolist()
        self.order = np.lexsort((np.arange(n), p[:, 1], p[:, 0]))
        rank = np.empty(n, dtype=np.int64)
        rank[self.order] = np.arange(n)
        self.rank = rank.tolist()
        self.prv, self.nxt = prv.tolist(), nxt.tolist()
        self.eps = 1e-12 * float(np.ptp(p[:, 0]) + np.ptp(p[:, 1]))  # slice points this close to an end are it
        self.extra: list[tuple[float, float]] = []
        self.active: list[_Open] = []
        self.owner: dict[int, tuple[_Open, bool]] = {}  # edge id -> (cell, is floor)
        self.cells: list[list[int]] = []

    # ----- geometry of the edges ------------------------------------------------------------

    def ends(self, e: int) -> tuple[int, int]:
        f = self.nxt[e]
        return (e, f) if self.rank[e] < self.rank[f] else (f, e)

    def side(self, e: int, v: int) -> float:
        """> 0 when vertex v is above edge e (left to right)."""
        X, Y = self.X, self.Y
        a, b = self.ends(e)
        return (X[b] - X[a]) * (Y[v] - Y[a]) - (Y[b] - Y[a]) * (X[v] - X[a])

    def slice_point(self, e: int, v: int) -> int:
        """The point of edge e on the slice through vertex v (an end's id where they coincide)."""
        X, Y, eps = self.X, self.Y, self.eps
        a, b = self.ends(e)
        x = X[v]
        if abs(x - X[a]) <= eps and (X[a] != X[b] or Y[a] == Y[v]):
            return a
        if abs(x - X[b]) <= eps and (X[a] != X[b] or Y[b] == Y[v]):
            return b
        if X[a] == X[b]:  # vertical edge through v: only on touching rings
            y = min(max(Y[v], Y[a]), Y[b])
        else:
            t = (x - X[a]) / (X[b] - X[a])
            y = Y[a] + t * (Y[b] - Y[a])
        self.extra.append((x, y))
        return self.n + len(self.extra) - 1

    # ----- the open cells ---------------------------------------------------------------------

    def own(self, c: _Open) -> None:
        self.owner[c.floor] = (c, True)
        self.owner[c.ceil] = (c, False)

    def count_below(self, v: int, strict: bool) -> int:
        active = self.active
        lo, hi = 0, len(active)
        while lo < hi:
            mid = (lo + hi) // 2
            s = self.side(active[mid].ceil, v)
            if s > 0 or (not strict and s == 0):
                lo = mid + 1
            else:
                hi = mid
        return lo

    def close(self, c: _Open, right: list[int]) -> None:
        self.cells.append(c.fpts + right + c.cpts[::-1])

    # ----- events -------------------------------------------------------------------------------

    def run(self) -> _Sweep:
        X, Y = self.X, self.Y
        for v in self.order.tolist():
            a, b = self.prv[v], self.nxt[v]
            a_left = self.rank[a] < self.rank[v]
            b_left = self.rank[b] < self.rank[v]
            turn = (X[b] - X[v]) * (Y[a] - Y[v]) - (Y[b] - Y[v]) * (X[a] - X[v])  # > 0: convex
            if not a_left and not b_left:
                self.opening(v, a, turn)
            elif a_left and b_left:
                self.closing(v, a)
            else:
                self.middle(v, a, b, a_left, turn)
        if self.active:
            raise SweepError(f"{len(self.active)} cells still open after the last event")
        return self

    def opening(self, v: int, a: int, turn: float) -> None:
        """Both edges go right: a new cell (IN), or a split of the cell the vertex lies in."""
        active = self.active
        if turn > 0:  # IN: floor = edge to next, ceiling = edge to previous
            c = _Open(v, a, [v], [v])
            active.insert(self.count_below(v, strict=False), c)
            self.own(c)
            return
        k = self.count_below(v, strict=True)
        if k >= len(active):
            raise SweepError(f"split vertex {v} lies in no open cell")
        c = active[k]
        f, t = self.slice_point(c.floor, v), self.slice_point(c.ceil, v)
        self.close(c, [f, v, t])
        lower = _Open(c.floor, a, [f], [v])
        upper = _Open(v, c.ceil, [v], [t])
        active[k : k + 1] = [lower, upper]
        self.own(lower)
        self.own(upper)

    def closing(self, v: int, a: int) -> None:
        """Both edges go left: the end of a cell (OUT), or the merge of the two cells they bound."""
        active, owner = self.active, self.owner
        ca, fa = owner.pop(a)
        cb, fb = owner.pop(v)
        if ca is cb:  # OUT
            self.close(ca, [v])
            active.remove(ca)
            return
        # merge: the cell whose ceiling ends here is below
        if fa == fb:
            raise SweepError(f"merge vertex {v} joins two floors or two ceilings")
        lower, upper = (cb, ca) if fa else (ca, cb)
        k = active.index(lower)
        if k + 1 >= len(active) or active[k + 1] is not upper:
            raise SweepError(f"merge vertex {v} joins cells that are not neighbours")
        f, t = self.slice_point(lower.floor, v), self.slice_point(upper.ceil, v)
        self.close(lower, [f, v])
        self.close(upper, [v, t])
        owner.pop(lower.floor, None)
        owner.pop(upper.ceil, None)
        c = _Open(lower.floor, upper.ceil, [f], [v, t])
        active[k : k + 2] = [c]
        self.own(c)

    def middle(self, v: int, a: int, b: int, a_left: bool, turn: float) -> None:
        """One edge each way: the floor or ceiling goes on, or (a reflex vertex to cut at) a slice."""
        e_in, e_out = (a, v) if a_left else (v, a)
        c, is_floor = self.owner.pop(e_in)
        cut_cos = self.cut_cos
        if turn < 0 and (self.convex or (cut_cos < math.inf and _turns_more(self.X, self.Y, a, v, b, cut_cos))):
            # reflex middle vertex: slice here too
            k = self.active.index(c)
            if is_floor:
                t = self.slice_point(c.ceil, v)
                self.close(c, [v, t])
                new = _Open(e_out, c.ceil, [v], [t])
            else:
                f = self.slice_point(c.floor, v)
                self.close(c, [f, v])
                new = _Open(c.floor, e_out, [f], [v])
            self.active[k] = new
            self.own(new)
        elif is_floor:
            c.floor = e_out
            c.fpts.append(v)
            self.owner[e_out] = (c, True)
        else:
            c.ceil = e_out
            c.cpts.append(v)
            self.owner[e_out] = (c, False)


def _turns_more(X: list[float], Y: list[float], a: int, v: int, b: int, cut_cos: float) -> bool:
    """Does the boundary a -> v -> b turn at v by more than the angle whose cosine is ``cut_cos``?"""
    ux, uy, wx, wy = X[v] - X[a], Y[v] - Y[a], X[b] - X[v], Y[b] - Y[v]
    nu, nw = math.hypot(ux, uy), math.hypot(wx, wy)
    return nu > 0 and nw > 0 and (ux * wx + uy * wy) < cut_cos * nu * nw


def _flatten(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.vstack(rings)
    prv, nxt = [], []
    base = 0
    for r in rings:
        m = len(r)
        idx = np.arange(base, base + m)
        prv.append(np.roll(idx, 1))
        nxt.append(np.roll(idx, -1))
        base += m
    return p, np.concatenate(prv), np.concatenate(nxt)


def _line_count(width: float, spacing: float, coverage: float) -> int:
    """Sweep lines across a cell ``width`` wide (the boustrophedon pattern's rule)."""
    if width <= coverage + 1e-12:
        return 1
    return int(math.ceil((width - coverage) / spacing - 1e-9)) + 1


class BCD(Decomposer):
    """Boustrophedon Cellular Decomposition (Choset & Pignon): a sweep line stops at the area's
    vertices (IN / OUT / split / merge / middle events, holes included) and cuts the area by slices
    at the critical ones. Choset's cells (``cells: monotone``) are monotone with respect to the
    sweep (each slice-parallel line meets a cell in one segment) but **not necessarily convex**;
    the default ``cells: convex`` also slices at reflex vertices and merges the pieces back into
    convex cells under the MSA cost (and with ``merge_concavity`` > 0 into nearly convex ones)."""

    name = "bcd"
    description = "Boustrophedon Cellular Decomposition: sweep-line events; convex cells (or Choset's monotone ones)"
    Params = BCDParams

    #: ``monotone_merged`` also slices where a reflex wall corner turns by more than this (a room's
    #: corner, not a jag): a Choset cell bent round one is swept by turns across it
    reflex_cut_deg = 30.0

    def decompose(self, area: Polygon, context: PlanContext) -> list[Polygon]:
        rings = oriented_rings(area)
        if not rings:
            return []
        p, prv, nxt = _flatten(rings)
        if self.params.angle_deg == "auto":
            angle = self.auto_angle(p, prv, nxt, context)
        else:
            angle = math.radians(float(self.params.angle_deg))
        return self._cells(p, prv, nxt, angle, context)

    # ----- the decomposition at one angle ------------------------------------------------------

    def _sweep_at(self, p, prv, nxt, angle: float, convex: bool,
                  reflex_cut_deg: float = 0.0) -> tuple[np.ndarray, list[list[int]], float, float]:
        """Sweep with the slices along ``angle``; the frame turns ``angle`` to +y."""
        c, s = exact_rotation(angle - math.pi / 2.0)
        q = to_frame(p, c, s)
        try:
            pts, cells = sweep(q, prv, nxt, convex, reflex_cut_deg)
        except SweepError:
            # only touching rings get here: a slightly different direction orders them
            c, s = math.cos(angle - math.pi / 2.0 + 1e-7), math.sin(angle - math.pi / 2.0 + 1e-7)
            q = to_frame(p, c, s)
            pts, cells = sweep(q, prv, nxt, convex, reflex_cut_deg)
        return pts, cells, c, s

    def _world(self, p: np.ndarray, pts: np.ndarray, c: float, s: float) -> np.ndarray:
        """Sweep-frame points back in the world: the area's own vertices exactly."""
        out = np.empty_like(pts)
        n = len(p)
        out[:n] = p
        if len(pts) > n:
            out[n:] = from_frame(pts[n:], c, s)
        return out

    def _cells(self, p, prv, nxt, angle: float, context: PlanContext) -> list[Polygon]:
        convex = self.params.cells == "convex"
        merged = self.params.cells == "monotone_merged"
        pts, cells, c, s = self._sweep_at(p, prv, nxt, angle, convex, self.reflex_cut_deg if merged else 0.0)
        world = self._world(p, pts, c, s)
        if merged:
            w = context.coverage_width
            cells = merge_monotone(cells, pts, context.spacing, 0.25 * w, MONOTONE_JAG * w,
                                   self._steep_vertices(pts, nxt, context.spacing))
        if convex:
            pattern, spacing, width = context.pattern, context.spacing, context.coverage_width

            memo: dict[tuple[int, ...], float] = {}  # both merge passes ask about the same cells

            def cost(ids: list[int]) -> float:
                key = tuple(ids)
                if key not in memo:
                    memo[key] = float(pattern.cost(Polygon(world[ids]), spacing, width))
                return memo[key]

            cells = greedy_merge(cells, world, cost)
            if self.params.merge_concavity > 0:
                tol = self.params.merge_concavity * context.coverage_width
                cells = greedy_merge(cells, world, cost, 2 * context.spacing, max_concavity=tol)
        cells = order_cells(cells, world, np.asarray(context.start, dtype=float).reshape(2))
        return [Polygon(world[cyc]) for cyc in cells]

    #: ``monotone_merged`` keeps the slices at both ends of a wall edge within this angle of the
    #: slices (degrees; the pattern's ``follow_side_deg``) and at least ``steep_min_len`` spacings
    #: long: inside a merged cell such an edge lies beside a line that passes it and leaves a wedge
    #: up to a swath wide (a hole's side), as a cell's side the pattern follows it
    steep_cut_deg = 10.0
    steep_min_len = 0.5

    def _steep_vertices(self, pts: np.ndarray, nxt: np.ndarray, spacing: float) -> np.ndarray:
        """Which points (sweep frame, the area's vertices first) end a steep wall edge
        (:attr:`steep_cut_deg`): merges across a slice through one are refused."""
        keep = np.zeros(len(pts), dtype=bool)
        if self.steep_cut_deg <= 0:
            return keep
        n = len(nxt)
        d = pts[nxt] - pts[:n]
        steep = (np.abs(d[:, 0]) <= math.tan(math.radians(self.steep_cut_deg)) * np.abs(d[:, 1])) & (
            np.hypot(d[:, 0], d[:, 1]) >= self.steep_min_len * spacing)
        keep[np.flatnonzero(steep)] = True
        keep[nxt[steep]] = True
        return keep

    # ----- the automatic direction ------------------------------------------------------------

    def candidate_angles(self, p: np.ndarray, nxt: np.ndarray) -> list[float]:
        """Edge directions (mod 180 degrees), the longest total length first."""
        return edge_directions(p, nxt, self.params.max_candidates)

    def estimated_turns(self, cells: list[list[int]], pts: np.ndarray, context: PlanContext) -> float:
        """Turns of the plan over these cells: sweep reversals (lines - 1 per cell, lines from each
        cell's MSA width as the boustrophedon pattern counts them) plus one per cell change."""
        widths = hull_widths([pts[cyc] for cyc in cells])
        lines = [_line_count(w, context.spacing, context.coverage_width) for w in widths]
        return float(sum(lines) - len(lines) + max(0, len(cells) - 1))

    def auto_angle(self, p, prv, nxt, context: PlanContext) -> float:
        """The candidate slice direction whose (monotone) cells give the fewest estimated turns."""
        best = (math.inf, 0.0)
        for angle in self.candidate_angles(p, nxt):
            pts, cells, _, _ = self._sweep_at(p, prv, nxt, angle, convex=False)
            turns = self.estimated_turns(cells, pts, context)
            if turns < best[0] - 1e-9:
                best = (turns, angle)
        return best[1]
