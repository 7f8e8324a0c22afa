"""Stitching and transit benchmarks (prints tables; not a test).

1. Stitching on synthetic instances (rectangular cells of 1-4 sweep lines on a jittered grid, in
   a room with pillars so transits bend): for 5, 10, 12 cells the time of every stitcher and its
   route's gap to the exact optimum (Held-Karp with variants); for 50 and 200 cells the times and
   the route lengths relative to ``optimal``'s heuristic; for 200 and 600 cells the lazy
   modified_tsp and the candidate-list classic_tsp against their full-matrix / dense versions.
2. Transit: OMPL (RRTConnect + simplify + exact segment validator) vs the visibility graph on the
   areas in ../shared/data/areas: per area, random point pairs whose straight segment is blocked;
   link time and length ratio OMPL / visibility (exact optimum).

    .venv/bin/python benchmarks/bench_stitching.py [--quick] [--skip-ompl] [--skip-stitching]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from covplan.area import geojson_features
from covplan.types import CellPattern
from covplan_plugins.stitching._tsp import (
    endpoint_table,
    gtsp_tables,
    held_karp,
    pair_costs,
    route_cost,
    variant_lengths,
)
from covplan_plugins.stitching.classic_tsp import ClassicTsp, ClassicTspParams
from covplan_plugins.stitching.modified_tsp import ModifiedTsp, ModifiedTspParams
from covplan_plugins.stitching.optimal import Optimal, OptimalParams
from covplan_plugins.transit.ompl_transit import OmplParams, OmplTransit
from covplan_plugins.transit.visibility import Visibility

REPO = Path(__file__).resolve().parents[1]
AREAS = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "areas"


def instance(n: int, seed: int) -> tuple[list[CellPattern], np.ndarray, Polygon]:
    """``n`` rectangles on a jittered grid in a room with one pillar between every 2 x 2 block."""
    from covplan.testing import pillar_room

    return pillar_room(n, seed)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def bench_stitching(quick: bool) -> None:
    seeds = [0, 1, 2] if quick else [0, 1, 2, 3, 4]
    print("\n## Stitching: time and gap to the exact optimum (route length incl. variant lengths)\n")
    print("| cells | tables s | classic s | modified s | optimal s | heuristic s | gap classic | gap modified | gap optimal | gap heuristic |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in (5, 10, 12):
        rows = []
        for s in seeds:
            pats, start, area = instance(n, s)
            tr = Visibility()
            tr.prepare(area, 0)
            (v0, e), t_tab = timed(lambda: gtsp_tables(pats, start, tr))  # noqa: B023
            _, _, opt = held_karp(v0, e)
            r = {"tab": t_tab}
            for key, st in (
                ("classic", ClassicTsp()),
                ("modified", ModifiedTsp()),
                ("optimal", Optimal()),
                ("heuristic", Optimal(OptimalParams(exact_limit=1))),
            ):
                vis, dt = timed(lambda: st.stitch(pats, start, tr))  # noqa: B023
                r[key] = dt
                r["gap_" + key] = route_cost(vis, v0, e) / opt - 1.0
            rows.append(r)
        m = {k: statistics.mean(r[k] for r in rows) for k in rows[0]}
        print(
            f"| {n} | {m['tab']:.3f} | {m['classic']:.3f} | {m['modified']:.3f} | {m['optimal']:.3f} | "
            f"{m['heuristic']:.3f} | {100 * m['gap_classic']:.2f} % | {100 * m['gap_modified']:.2f} % | "
            f"{100 * m['gap_optimal']:.2f} % | {100 * m['gap_heuristic']:.2f} % |"
        )
    print("\n## Stitching: large instances (no exact optimum; lengths relative to optimal)\n")
    print("| cells | cost tables s | classic s | modified s | optimal s | classic / optimal | modified / optimal |")
    print("|---|---|---|---|---|---|---|")
    for n in (50, 200):
        pats, start, area = instance(n, 0)
        tr = Visibility()
        tr.prepare(area, 0)
        (v0, e), t_tab = timed(lambda: gtsp_tables(pats, start, tr))  # noqa: B023
        res = {}
        for key, st in (("classic", ClassicTsp()), ("modified", ModifiedTsp()), ("optimal", Optimal())):
            vis, dt = timed(lambda: st.stitch(pats, start, tr))  # noqa: B023
            res[key] = (dt, route_cost(vis, v0, e))
        o = res["optimal"][1]
        print(
            f"| {n} | {t_tab:.2f} | {res['classic'][0]:.2f} | {res['modified'][0]:.2f} | {res['optimal'][0]:.2f} | "
            f"{res['classic'][1] / o:.4f} | {res['modified'][1] / o:.4f} |"
        )


def route_length(visits, pats, start: np.ndarray, tr) -> float:
    """Exact length of a stitched route: its transits (pair queries) plus the variants' own."""
    st, en = endpoint_table(pats)
    w = variant_lengths(pats)
    a = np.vstack([np.asarray(start, dtype=float).reshape(1, 2)] + [en[v.cell, v.variant][None] for v in visits[:-1]])
    b = np.array([st[v.cell, v.variant] for v in visits])
    return float(pair_costs(tr, a, b).sum() + sum(w[v.cell, v.variant] for v in visits))


def bench_many_cells(quick: bool) -> None:
    """Hundreds of cells: the lazy 4n x 4n greedy against the full matrix, and classic_tsp on
    candidate lists against its dense 2-opt (where the dense one is affordable)."""
    print("\n## Stitching: many cells (CPU s, best of 1; route length incl. variant lengths)\n")
    print("| cells | reflex vertices | stitcher | CPU s | wall s | route m | / modified |")
    print("|---|---|---|---|---|---|---|")
    for n in (200,) if quick else (200, 600):
        pats, start, area = instance(n, 0)
        runs = [("modified_tsp (lazy)", ModifiedTsp()), ("classic_tsp (candidate lists)", ClassicTsp())]
        if n <= 200:
            runs += [("modified_tsp (full matrix)", ModifiedTsp(ModifiedTspParams(matrix="full"))),
                     ("classic_tsp (dense)", ClassicTsp(ClassicTspParams(dense_limit=10**6)))]
        base = None
        for label, st in runs:
            tr = Visibility()
            tr.prepare(area, 0)  # a fresh transit each time: no cached visibility carried over
            t, w = time.process_time(), time.perf_counter()
            vis = st.stitch(pats, start, tr)
            cpu, wall = time.process_time() - t, time.perf_counter() - w
            length = route_length(vis, pats, start, tr)
            base = base or length
            print(f"| {n} | {tr.n_graph_vertices} | {label} | {cpu:.2f} | {wall:.2f} | {length:.1f} | "
                  f"{length / base:.4f} |", flush=True)


def blocked_pairs(area: Polygon, k: int, seed: int) -> np.ndarray:
    """Up to ``k`` random pairs of free points whose straight segment leaves the area."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = area.bounds
    p = rng.uniform((x0, y0), (x1, y1), (20000, 2))
    p = p[shapely.contains_xy(area, p[:, 0], p[:, 1])]
    if len(p) < 2:
        return np.zeros((0, 2, 2))
    a, b = p[: len(p) // 2], p[len(p) // 2 : 2 * (len(p) // 2)]
    segs = shapely.linestrings(np.stack([a, b], axis=1))
    bad = ~shapely.covers(area, segs)
    return np.stack([a[bad], b[bad]], axis=1)[:k]


def bench_transit(quick: bool) -> None:
    k = 10 if quick else 25
    print("\n## Transit: OMPL RRTConnect (+simplify, exact segment validator) vs visibility graph\n")
    print(f"Random blocked pairs per area (up to {k}); times per link, prepare excluded.\n")
    print("| area | vertices | holes | pairs | VG prepare ms | VG ms/link | OMPL ms/link | time ratio | length ratio mean | max | fallbacks |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    allr, allt = [], []
    for f in sorted(AREAS.glob("*.geojson")):
        for fid, poly in geojson_features(f.read_text(encoding="utf-8")):
            poly = orient(poly, 1.0)
            pairs = blocked_pairs(poly, k, 0)
            if not len(pairs):
                continue
            vg = Visibility()
            _, t_prep = timed(lambda: vg.prepare(poly, 0))  # noqa: B023
            om = OmplTransit(OmplParams(time_limit=2.0))
            om.prepare(poly, 0)
            free = poly.buffer(1e-7 * max(1.0, max(abs(c) for c in poly.bounds)))
            tv, to, ratios = [], [], []
            for a, b in pairs:
                pv, dv = timed(lambda: vg.link(a, b))  # noqa: B023
                po, do = timed(lambda: om.link(a, b))  # noqa: B023
                assert free.covers(LineString(po)) and free.covers(LineString(pv))
                lv = np.linalg.norm(np.diff(pv, axis=0), axis=1).sum()
                lo = np.linalg.norm(np.diff(po, axis=0), axis=1).sum()
                tv.append(dv)
                to.append(do)
                ratios.append(lo / lv)
            allr += ratios
            allt += [o / v for o, v in zip(to, tv, strict=True)]
            nv = len(poly.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in poly.interiors)
            print(
                f"| {fid[:34]} | {nv} | {len(poly.interiors)} | {len(pairs)} | {1e3 * t_prep:.1f} | "
                f"{1e3 * statistics.mean(tv):.2f} | {1e3 * statistics.mean(to):.1f} | "
                f"{statistics.mean(to) / statistics.mean(tv):.1f} | {statistics.mean(ratios):.3f} | "
                f"{max(ratios):.3f} | {om.fallbacks} |"
            )
    if allr:
        print(
            f"\nAll blocked pairs: {len(allr)}; length ratio OMPL/VG mean {statistics.mean(allr):.3f}, "
            f"median {statistics.median(allr):.3f}, max {max(allr):.3f}; time ratio median "
            f"{statistics.median(allt):.1f}x"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and pairs")
    ap.add_argument("--skip-ompl", action="store_true")
    ap.add_argument("--skip-stitching", action="store_true")
    args = ap.parse_args()
    if not args.skip_stitching:
        bench_stitching(args.quick)
        bench_many_cells(args.quick)
    if not args.skip_ompl:
        bench_transit(args.quick)


if __name__ == "__main__":
    main()
