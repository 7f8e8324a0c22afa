"""Decomposition benchmark: BCD and MSA ear clipping on the real and synthetic areas, side by side
with the pip peers ``trajgenpy`` (ETH polygon_coverage_planning's BCD + sweeps) and
``coverage-path-planner`` (CaSSAndRA's core). Prints tables; not a test.

1. Plans: for every feature of every GeoJSON in ../shared/data/areas (prepared as the planner does:
   normalise + Douglas-Peucker 0.1 m) and seeded random polygons of 10, 100 and 1000 vertices with
   and without holes (``tests/decomposition/decomp_shapes.py``), at the width
   max(0.5 m, sqrt(area) / 40), sweep spacing = width, start at the first outer vertex:
   CPU time of the decomposition alone and of the whole plan, n_cells, turns, coverage_ratio,
   outside_ratio (swath outside the area / area), length_ratio (path / (area / spacing)) and
   efficiency = length_ratio / coverage_ratio. Swath = path buffered by half the width, flat caps.
   covplan plans with the registry's boustrophedon pattern, ``--stitching`` (default
   modified_tsp, in_order above ``--tsp-max-cells`` cells) and the visibility transit; each
   decomposition also with ``merge_concavity: 0.02`` (nearly convex cells), bcd with
   ``cells: monotone_merged``, and bcd (default and monotone_merged cells) with the pattern's
   ``line_grid: shared``, and those two shared-grid rows with the pattern's gap spurs up to
   coverage 0.996 (``gap_spurs_to``) (``--no-merged`` skips these non-default rows).
   Peers run in a child process each (a crash or a hang is reported, not fatal): trajgenpy's
   cells are joined in its order, each swept path entered at its nearer end, by covplan's
   visibility transit; coverage-path-planner plans its whole route itself (lines pattern at the
   area's MSA angle, distanceToBorder = width / 2, one border lap).
   ``turns`` counts sweep reversals the same way on every path (two turning vertices less than
   two widths apart that add up to >= 150 degrees are one reversal, other heading changes over
   10 degrees one each); ``turns_m`` is covplan's own metric.
2. Time targets: a 25-vertex area (< 50 ms), 1000 vertices + 20 holes (< 2 s), CPU best of 3
   (wall clock too) of the decomposition alone and of the plan (``plan_area`` with ``score=False``:
   the metrics' swath buffers are timed apart as "score"), per decomposition with modified_tsp,
   classic_tsp and in_order; and the BCD sweep's growth with n (fixed angle, and ``auto``) against
   n log n.

    .venv/bin/python benchmarks/bench_decomposition.py [--quick] [--no-peers] [--areas SUBSTR ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "decomposition"))

from decomp_shapes import random_area, real_areas, width_for  # noqa: E402

from covplan.geometry import msa_direction  # noqa: E402
from covplan.interfaces import PlanContext  # noqa: E402
from covplan.metrics import coverage_figures  # noqa: E402
from covplan.planner import plan_area  # noqa: E402
from covplan.plugins import default_registry  # noqa: E402

SYNTHETIC = [(10, 0), (10, 1), (100, 0), (100, 5), (1000, 0), (1000, 20)]
METHODS = [("bcd", {}), ("msa_ear_clip", {})]
#: the gap spurs' coverage target in the rows that set one: the bar (0.995) and a margin
GAP_TARGET = 0.996
#: options off by default, next to the defaults: the nearly convex merge, bcd's merged monotone
#: cells (what they buy on jagged walls) and the boustrophedon's shared line grid on bcd's cells. A
#: row's options are the decomposition's, except "pattern": the boustrophedon's (:func:`split_opts`)
MERGED = [("bcd", {"merge_concavity": 0.02}), ("msa_ear_clip", {"merge_concavity": 0.02}),
          ("bcd", {"cells": "monotone_merged"}), ("bcd", {"pattern": {"line_grid": "shared"}}),
          ("bcd", {"cells": "monotone_merged", "pattern": {"line_grid": "shared"}}),
          ("bcd", {"pattern": {"line_grid": "shared", "gap_spurs_to": GAP_TARGET}}),
          ("bcd", {"cells": "monotone_merged", "pattern": {"line_grid": "shared", "gap_spurs_to": GAP_TARGET}})]
PEERS = ["trajgenpy", "coverage-path-planner"]
PEER_TIMEOUT_S = 300


# ----- shared figures ---------------------------------------------------------------------------


def path_turns(path: np.ndarray, width: float) -> int:
    """Sweep reversals plus other heading changes > 10 degrees, the same rule for every planner."""
    p = np.asarray(path, dtype=float)
    d = np.diff(p, axis=0)
    keep = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    p = np.vstack([p[:1], p[1:][keep]])
    if len(p) < 3:
        return 0
    d = np.diff(p, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = (np.diff(h) + np.pi) % (2 * np.pi) - np.pi  # signed change at p[1:-1]
    seg = np.hypot(d[:, 0], d[:, 1])
    turns, k = 0, 0
    idx = np.flatnonzero(np.abs(dh) > math.radians(10))
    while k < len(idx):
        i = idx[k]
        if k + 1 < len(idx):
            j = idx[k + 1]
            between = seg[i + 1 : j + 1].sum()
            if between <= 2 * width and abs(dh[i : j + 1].sum()) >= math.radians(150):
                turns += 1
                k += 2
                continue
        turns += 1
        k += 1
    return turns


def path_figures(path: np.ndarray, area: Polygon, width: float) -> dict:
    f = coverage_figures(path, area, width)
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    lr = length / (area.area / width)
    return {
        "coverage_ratio": f["coverage_ratio"],
        "outside_ratio": f["outside_ratio"],
        "length_ratio": lr,
        "efficiency": lr / f["coverage_ratio"] if f["coverage_ratio"] > 0 else math.inf,
        "turns": path_turns(path, width),
    }


# ----- covplan ----------------------------------------------------------------------------------


def split_opts(opts: dict) -> tuple[dict, dict]:
    """A row's options: (the decomposition's, the boustrophedon pattern's: its "pattern" dict)."""
    dec = dict(opts)
    return dec, dict(dec.pop("pattern", {}))


def row_tag(name: str, opts: dict) -> str:
    """A row's label: the decomposition, its options, then the pattern's (``pattern.line_grid=shared``)."""
    dec, pat = split_opts(opts)
    return (name + "".join(f":{k}={v}" for k, v in dec.items())
            + "".join(f":pattern.{k}={v}" for k, v in pat.items()))


def make_pattern(registry, pattern_opts: dict):
    """The registry's boustrophedon with these options."""
    cls = registry.get("pattern", "boustrophedon").cls
    return cls(cls.Params(**pattern_opts))


def run_covplan(registry, area: Polygon, width: float, name: str, opts: dict, stitching: str) -> dict:
    entry = registry.get("decomposition", name)
    opts, pattern_opts = split_opts(opts)
    start = np.asarray(area.exterior.coords[0], dtype=float)
    pattern = make_pattern(registry, pattern_opts)
    ctx = PlanContext(start=start, spacing=width, coverage_width=width, seed=0, pattern=pattern)
    t = time.process_time()
    cells = entry.cls(entry.cls.Params(**opts)).decompose(area, ctx)
    t_dec = time.process_time() - t
    t = time.process_time()
    plan = plan_area(
        area,
        start,
        decomposer=entry.cls(entry.cls.Params(**opts)),
        pattern=make_pattern(registry, pattern_opts),
        stitcher=registry.get("stitching", stitching).cls(),
        transit=registry.get("transit", "visibility").cls(),
        spacing=width,
        width=width,
    )
    t_plan = time.process_time() - t
    out = path_figures(plan.path, area, width)
    out.update(
        decomp_s=t_dec,
        plan_s=t_plan,
        n_cells=len(cells),
        swept_cells=len(plan.cells),
        turns_m=plan.metrics["turns"],
        coverage_ratio_m=plan.metrics["coverage_ratio"],
    )
    return out


# ----- peers (each in a child process) ---------------------------------------------------------


def _trajgenpy(area: Polygon, width: float) -> tuple[np.ndarray, int]:
    from trajgenpy import Geometries as G

    from covplan_plugins.transit.visibility import Visibility

    holes = MultiPolygon([Polygon(h) for h in area.interiors]) if area.interiors else None
    cells = G.decompose_polygon(Polygon(area.exterior), holes)
    transit = Visibility()
    transit.prepare(area, 0)
    pts = [np.asarray(area.exterior.coords[0], dtype=float)[None, :]]
    for c in cells:
        sweep = G.generate_sweep_pattern(c, width, connect_sweeps=True)[0]
        q = np.asarray(sweep.coords, dtype=float)
        cur = pts[-1][-1]
        if np.hypot(*(q[-1] - cur)) < np.hypot(*(q[0] - cur)):
            q = q[::-1]
        try:
            link = transit.link(cur, q[0])
        except Exception:  # noqa: BLE001 - a link the transit cannot make goes straight (and counts as spill)
            link = np.array([cur, q[0]])
        pts += [link, q]
    return np.vstack(pts), len(cells)


def _cpp(area: Polygon, width: float) -> tuple[np.ndarray, int]:
    import coverage_path_planner as cpp

    peri = cpp.Polygon([cpp.Point(float(x), float(y)) for x, y in list(area.exterior.coords)[:-1]])
    env = cpp.Environment(peri)
    for h in area.interiors:
        env.addObstacle(cpp.Polygon([cpp.Point(float(x), float(y)) for x, y in list(h.coords)[:-1]]))
    s = cpp.PathSettings()
    s.pattern = "lines"
    s.offset = width
    s.angle = float(msa_direction(area)[1])
    s.distanceToBorder = width / 2
    s.mowArea = True
    s.mowBorder = True
    s.borderLaps = 1
    s.mowBorderCcw = True
    s.mowExclusionsBorder = True
    s.exclusionsBorderLaps = 1
    s.mowExclusionsBorderCcw = True
    x0, y0 = area.exterior.coords[0]
    r = cpp.PathService().computeFullTask(env, s, cpp.Point(float(x0), float(y0)))
    path = np.array([(q.x, q.y) for q in r.path.getPoints()], dtype=float)
    return path, len(r.slices)


def _peer_child(conn, peer: str, wkb: bytes, width: float) -> None:
    try:
        area = shapely.from_wkb(wkb)
        t = time.process_time()
        path, n_cells = (_trajgenpy if peer == "trajgenpy" else _cpp)(area, width)
        dt = time.process_time() - t
        if len(path) < 2:
            raise RuntimeError("empty path")
        out = path_figures(path, area, width)
        out.update(plan_s=dt, n_cells=n_cells)
        conn.send(("ok", out))
    except Exception as exc:  # noqa: BLE001 - reported in the table
        conn.send(("error", f"{type(exc).__name__}: {str(exc)[:80]}"))


def run_peer(peer: str, area: Polygon, width: float) -> dict:
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_peer_child, args=(child, peer, shapely.to_wkb(area), width))
    proc.start()
    child.close()
    if parent.poll(PEER_TIMEOUT_S):
        try:
            status, payload = parent.recv()
        except EOFError:
            status, payload = "error", None
    else:
        status, payload = "error", f"timeout after {PEER_TIMEOUT_S} s"
        proc.kill()
    proc.join(5)
    if payload is None:
        payload = f"crashed (exit code {proc.exitcode})"
    return payload if status == "ok" else {"error": payload}


def peer_available(peer: str) -> str | None:
    try:
        if peer == "trajgenpy":
            import trajgenpy.Geometries  # noqa: F401
        else:
            import coverage_path_planner  # noqa: F401
    except Exception as exc:  # noqa: BLE001
        return f"not installed ({type(exc).__name__}: {exc}); pip install '.[bench]'"
    return None


# ----- tables -----------------------------------------------------------------------------------

COLS = "{:<34} {:<58} {:>8} {:>8} {:>6} {:>6} {:>7} {:>7} {:>7} {:>7} {:>7}"


def header() -> str:
    return COLS.format("area (vertices/holes, width)", "planner", "decomp_s", "plan_s", "cells", "turns",
                       "turns_m", "cover", "outside", "len_r", "effic")


def row(label: str, who: str, r: dict) -> str:
    if "error" in r:
        return f"{label:<34} {who:<58} {r['error']}"

    def f(k, fmt):
        return format(r[k], fmt) if k in r and r[k] is not None else "-"

    return COLS.format(label, who, f("decomp_s", ".3f"), f("plan_s", ".3f"), f("n_cells", "d"), f("turns", "d"),
                       f("turns_m", ".0f"), f("coverage_ratio", ".4f"), f("outside_ratio", ".4f"),
                       f("length_ratio", ".3f"), f("efficiency", ".3f"))


def n_vertices(area: Polygon) -> int:
    return len(area.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in area.interiors)


def reachable_share(area: Polygon, width: float) -> float:
    """The share of the area a swath-wide disc inside it reaches (the area opened by half the
    width): under 1 where passages are narrower than the swath, which the coverage bar exempts."""
    opened = area.buffer(-width / 2.0).buffer(width / 2.0)
    return float(opened.area / area.area) if area.area > 0 else 0.0


def bench_plans(args, registry) -> list[dict]:
    areas = [(fid, a) for fid, a in real_areas()]
    if args.quick:
        areas = [(f, a) for f, a in areas if "heidelberg_room" not in f or f.endswith("104-s")]
    areas += [(f"random_{n}_h{h}", random_area(n, h, seed=n + h)) for n, h in SYNTHETIC]
    if args.areas:
        areas = [(f, a) for f, a in areas if any(s in f for s in args.areas)]
    peers = [] if args.no_peers else PEERS
    missing = {p: peer_available(p) for p in peers}
    results = []
    print(header())
    for fid, area in areas:
        width = width_for(area)
        reach = reachable_share(area, width)
        label = f"{fid.split(':')[-1][:22]} ({n_vertices(area)}/{len(area.interiors)}, {width:.2f})"
        for name, opts in METHODS + ([] if args.no_merged else MERGED):
            tag = row_tag(name, opts)
            try:
                r = run_covplan(registry, area, width, name, opts, args.stitching)
                if r["n_cells"] > args.tsp_max_cells and args.stitching != "in_order":
                    r = run_covplan(registry, area, width, name, opts, "in_order")
                    tag += " (in_order)"
            except Exception as exc:  # noqa: BLE001
                r = {"error": f"{type(exc).__name__}: {str(exc)[:80]}"}
            print(row(label, "covplan " + tag, r), flush=True)
            results.append({"area": fid, "planner": "covplan " + tag, "width": width, "reachable": reach, **r})
        for peer in peers:
            r = {"error": missing[peer]} if missing[peer] else run_peer(peer, area, width)
            print(row(label, peer, r), flush=True)
            results.append({"area": fid, "planner": peer, "width": width, **r})
    return results


def summary(results: list[dict]) -> None:
    """Per planner: how many areas meet the bar, median efficiency, wins on efficiency."""
    by_area: dict[str, dict[str, dict]] = {}
    for r in results:
        by_area.setdefault(r["area"], {})[r["planner"].split(" (")[0]] = r
    planners = sorted({p for rs in by_area.values() for p in rs})
    print("\nsummary over", len(by_area), "areas (bar: coverage >= 0.995 and outside <= 0.01)")
    wide = max([24, *map(len, planners)])
    print(f"{'planner':<{wide}} {'ok':>4} {'errors':>6} {'bar met':>8} {'median eff':>10} {'best eff':>8}")
    for p in planners:
        rs = [rs[p] for rs in by_area.values() if p in rs]
        ok = [r for r in rs if "error" not in r]
        bar = sum(1 for r in ok if r["coverage_ratio"] >= 0.995 and r["outside_ratio"] <= 0.01)
        wins = 0
        for rs_a in by_area.values():
            cand = {q: r["efficiency"] for q, r in rs_a.items() if "error" not in r}
            if p in cand and cand[p] <= min(cand.values()) + 1e-12:
                wins += 1
        med = statistics.median(r["efficiency"] for r in ok) if ok else math.nan
        print(f"{p:<{wide}} {len(ok):>4} {len(rs) - len(ok):>6} {bar:>8} {med:>10.3f} {wins:>8}")
    covplan_vs_peers(by_area)


def meets_bar(r: dict) -> bool:
    return "error" not in r and r["coverage_ratio"] >= 0.995 and r["outside_ratio"] <= 0.01


def covplan_vs_peers(by_area: dict[str, dict[str, dict]]) -> None:
    """covplan's best row per area against the best peer: on how many areas it is the most efficient,
    and on how many it is so with a row that meets the bar; the areas it is not, with the gap."""
    best = bar_best = 0
    behind = []
    for area, rs in by_area.items():
        ours = [r for p, r in rs.items() if p.startswith("covplan") and "error" not in r]
        theirs = [r["efficiency"] for p, r in rs.items() if not p.startswith("covplan") and "error" not in r]
        if not ours:
            continue
        peer = min(theirs) if theirs else math.inf
        mine = min(r["efficiency"] for r in ours)
        mine_bar = min((r["efficiency"] for r in ours if meets_bar(r)), default=math.inf)
        best += mine <= peer + 1e-12
        bar_best += mine_bar <= peer + 1e-12
        if mine_bar > peer + 1e-12:
            behind.append((area, mine_bar, peer, min(r.get("reachable", 1.0) for r in ours)))
    print(f"\ncovplan (its best row) vs the peers: best efficiency on {best} of {len(by_area)} areas, "
          f"{bar_best} with a row that meets the bar")
    for area, mine, peer, reach in behind:
        gap = f"{100 * (mine / peer - 1):+.1f} %" if math.isfinite(mine) else "no row meets the bar"
        if reach < 0.995:
            gap += f" (passages narrower than the swath: a swath-wide disc reaches {100 * reach:.1f} % of it)"
        print(f"  {area.split(':')[-1][:34]:<34} covplan {mine:7.3f}  peer {peer:7.3f}  {gap}")


# ----- time targets -------------------------------------------------------------------------------


def _cpu(fn, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def _cpu_wall(fn, repeat: int = 3) -> tuple[float, float]:
    """(best CPU seconds, best wall seconds) over ``repeat`` runs."""
    cpu, wall = math.inf, math.inf
    for _ in range(repeat):
        t, w = time.process_time(), time.perf_counter()
        fn()
        cpu, wall = min(cpu, time.process_time() - t), min(wall, time.perf_counter() - w)
    return cpu, wall


TIME_STITCHERS = ["modified_tsp", "classic_tsp", "in_order"]


def bench_times(args, registry) -> dict:
    out: dict = {}
    print("\ntime targets (CPU seconds, best of 3, wall clock in brackets; 'plan' is plan_area without the "
          "metrics, 'score' what the metrics add: the swath buffers of the route)")
    for label, area, target in [("25 vertices", random_area(25, 0, seed=25), 0.05),
                                ("1000 vertices + 20 holes", random_area(1000, 20, seed=7), 2.0)]:
        width = width_for(area)
        start = np.asarray(area.exterior.coords[0], dtype=float)
        for name, row_opts in METHODS + ([] if args.no_merged else MERGED):
            entry = registry.get("decomposition", name)
            tag = row_tag(name, row_opts)
            opts, pattern_opts = split_opts(row_opts)
            pattern = make_pattern(registry, pattern_opts)
            ctx = PlanContext(start=start, spacing=width, coverage_width=width, seed=0, pattern=pattern)
            dec = _cpu(lambda e=entry, c=ctx, a=area, o=opts: e.cls(e.cls.Params(**o)).decompose(a, c))
            for st in TIME_STITCHERS if not row_opts else ["modified_tsp"]:

                def whole(e=entry, a=area, s=start, w=width, o=opts, po=pattern_opts, st=st, score=False):
                    return plan_area(a, s, decomposer=e.cls(e.cls.Params(**o)),
                                     pattern=make_pattern(registry, po),
                                     stitcher=registry.get("stitching", st).cls(),
                                     transit=registry.get("transit", "visibility").cls(), spacing=w, width=w,
                                     score=score)

                tot, wall = _cpu_wall(whole)
                plan = whole(score=True)
                scored = _cpu(lambda f=whole: f(score=True), 1) - tot
                verdict = "ok" if tot < target else ("decomposition ok, the rest is not" if dec < target else "MISSED")
                print(f"  {label:<25} {tag:<50} {st:<13} decomposition {dec:6.3f} s  plan {tot:6.3f} s "
                      f"({wall:6.3f} s)  score +{max(scored, 0.0):5.3f} s  cells {len(plan.cells):4d}  "
                      f"len_r {plan.metrics['length_ratio']:6.3f}  cover {plan.metrics['coverage_ratio']:.4f}  "
                      f"target {target:g} s: {verdict}", flush=True)
                out[f"{label}/{tag}/{st}"] = {"decomp_s": dec, "plan_s": tot, "plan_wall_s": wall,
                                              "score_s": scored, "n_cells": len(plan.cells),
                                              "length_ratio": plan.metrics["length_ratio"],
                                              "coverage_ratio": plan.metrics["coverage_ratio"]}
    print("\nBCD sweep time vs n (random polygons, CPU s); ratio = t / (n log2 n), normalised to the first")
    print(f"  {'n':>6} {'angle 0, monotone':>18} {'ratio':>6} {'angle 0, convex':>16} {'auto, convex':>13} {'cells':>6}")
    ns = [250, 500, 1000, 2000, 4000] + ([] if args.quick else [8000, 16000])
    base = None
    for n in ns:
        area = random_area(n, 0, seed=11)
        ctx = PlanContext(start=np.asarray(area.exterior.coords[0]), spacing=width_for(area),
                          coverage_width=width_for(area), seed=0,
                          pattern=registry.get("pattern", "boustrophedon").cls())
        bcd = registry.get("decomposition", "bcd").cls
        t_mono = _cpu(lambda b=bcd, c=ctx, a=area: b(b.Params(angle_deg=0.0, cells="monotone")).decompose(a, c))
        t_conv = _cpu(lambda b=bcd, c=ctx, a=area: b(b.Params(angle_deg=0.0)).decompose(a, c), 1)
        t_auto = _cpu(lambda b=bcd, c=ctx, a=area: b().decompose(a, c), 1) if n <= 4000 else math.nan
        cells = len(bcd(bcd.Params(angle_deg=0.0, cells="monotone")).decompose(area, ctx))
        ratio = t_mono / (n * math.log2(n))
        base = base or ratio
        print(f"  {n:>6} {t_mono:>18.4f} {ratio / base:>6.2f} {t_conv:>16.4f} {t_auto:>13.4f} {cells:>6}")
        out[f"bcd_growth/{n}"] = {"monotone_s": t_mono, "convex_s": t_conv, "auto_s": t_auto}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one Heidelberg room, no 8000/16000-vertex sweeps")
    ap.add_argument("--no-peers", action="store_true", help="skip trajgenpy and coverage-path-planner")
    ap.add_argument("--areas", nargs="+", metavar="SUBSTR", help="only the areas whose id contains one of these")
    ap.add_argument("--stitching", default=None, help="covplan stitching plugin (default modified_tsp if installed)")
    ap.add_argument("--tsp-max-cells", type=int, default=2000, help="above this many cells, stitch in_order")
    ap.add_argument("--no-merged", action="store_true", help="skip the non-default option rows (merge_concavity, monotone_merged)")
    ap.add_argument("--skip-plans", action="store_true")
    ap.add_argument("--skip-times", action="store_true")
    ap.add_argument("--json", type=Path, help="write every figure to this file")
    args = ap.parse_args(argv)
    registry = default_registry()
    if args.stitching is None:
        args.stitching = "modified_tsp" if "modified_tsp" in registry.names("stitching") else "in_order"
    print(f"stitching: {args.stitching}; transit: visibility; pattern: boustrophedon")
    results = [] if args.skip_plans else bench_plans(args, registry)
    if results:
        summary(results)
    times = {} if args.skip_times else bench_times(args, registry)
    if args.json:
        args.json.write_text(json.dumps({"plans": results, "times": times}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
