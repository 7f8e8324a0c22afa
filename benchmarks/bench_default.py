"""Which default: today's (msa_ear_clip + modified_tsp) against ``rooms`` + ``room_order`` and
``auto`` on the 48 areas and the real floors. Prints tables; not a test.

1. ``--set areas``: the 48 areas of the decomposition benchmark (every feature of the GeoJSONs in
   ../shared/data/areas, prepared as the planner does, and the seeded random polygons of 10, 100 and
   1000 vertices with and without holes), each planned as a mission (robot radius 0.17 m, swath
   max(0.5 m, sqrt(area) / 40)).
2. ``--set floors``: every map_server map in ../shared/data/maps/*/ and maps/ipa/, the default
   mission's robot (radius 0.17 m, swath 0.5 m).

Each plan appends one JSON line to ``--jsonl`` (so configurations can run in separate processes);
``--summary FILE ...`` reads such files and prints, per item, every configuration's path, coverage
and whether it meets the target, and the verdict on the default's three conditions: a candidate
(a) meets the coverage target wherever today's default does, (b) is no more than 1 % longer than
today's default on any area where that meets the target, (c) is shorter on the real floors
(median path / (reachable area / swath)).

    .venv/bin/python benchmarks/bench_default.py --set areas --config today --jsonl runs/default/today.jsonl
    .venv/bin/python benchmarks/bench_default.py --summary runs/default/*.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "decomposition"))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_decomposition import SYNTHETIC  # noqa: E402
from bench_floors import floor_maps, shared_data  # noqa: E402
from decomp_shapes import random_area, real_areas, width_for  # noqa: E402

import covplan  # noqa: E402
from covplan.plugins import default_registry  # noqa: E402

#: the configurations compared: mission stage overrides
CONFIGS = {
    "today": {"decomposition": "msa_ear_clip", "stitching": "modified_tsp"},  # the default before auto
    "rooms": {"decomposition": "rooms", "stitching": "room_order"},
    "auto": {"decomposition": "auto", "stitching": "modified_tsp"},
    "bcd": {"decomposition": "bcd", "stitching": "modified_tsp"},
}


class Timeout(Exception):
    pass


def _alarm(*_):
    raise Timeout


def areas() -> list[tuple[str, dict]]:
    """(id, mission without its stages) of each of the 48 areas."""
    out = []
    items = list(real_areas())
    for n, holes in SYNTHETIC:
        items.append((f"random_{n}v_{holes}h", random_area(n, holes, seed=n + holes)))
    for name, poly in items:
        m = {"name": name.replace(":", "_"),
             "area": {"polygon": [list(map(float, p)) for p in poly.exterior.coords[:-1]],
                      "holes": [[list(map(float, p)) for p in r.coords[:-1]] for r in poly.interiors]},
             "robot": {"coverage_width": width_for(poly)}}
        out.append((name, m))
    return out


def floors(only: list[str] | None) -> list[tuple[str, dict]]:
    ns = argparse.Namespace(maps=only)
    return [(m.stem, {"name": m.stem, "area": {"file": str(m)}}) for m in floor_maps(ns)]


def run(args) -> None:
    registry = default_registry()
    items = areas() if args.set == "areas" else floors(args.maps)
    if args.only:
        items = [it for it in items if any(s in it[0] for s in args.only)]
    done = set()
    out = Path(args.jsonl)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        done = {(r["item"], r["config"]) for r in map(json.loads, out.read_text().splitlines()) if r}
    signal.signal(signal.SIGALRM, _alarm)
    for name, base in items:
        if (name, args.config) in done:
            continue
        mission = dict(base, **CONFIGS[args.config])
        t = time.perf_counter()
        row = {"set": args.set, "item": name, "config": args.config}
        signal.alarm(args.timeout)
        try:
            plan = covplan.plan(mission, registry)
            signal.alarm(0)
            mt = plan.metrics
            width = plan.metrics.get("coverage_width", mission.get("robot", {}).get("coverage_width", 0.5))
            reach_area = mt["reachable_ratio"] * mt["area_m2"]
            chose = next((n.split(" (")[0].removeprefix("decomposition auto chose ") for n in plan.notes
                          if n.startswith("decomposition auto chose")), "")
            row.update(ok=True, path=mt["path_length_m"], coverage=mt["coverage_ratio"], met=mt["coverage_met"],
                       target=mt["coverage_target"], reach=mt["reachable_ratio"], area=mt["area_m2"],
                       transit=mt["transit_length_m"] / max(mt["path_length_m"], 1e-12), outside=mt["outside_ratio"],
                       cells=int(mt["n_cells"]), plan_s=mt["planning_time_s"], wall_s=time.perf_counter() - t,
                       path_lb=mt["path_length_m"] / (reach_area / width) if reach_area > 0 else float("nan"),
                       chose=chose)
            if args.figures:
                from covplan.figures import write_plan_figures

                write_plan_figures(Path(args.figures) / args.config / row["item"].replace(":", "_"), plan, name)
        except Timeout:
            row.update(ok=False, error=f"over {args.timeout} s")
        except Exception as exc:  # noqa: BLE001 - reported
            signal.alarm(0)
            row.update(ok=False, error=f"{type(exc).__name__}: {str(exc)[:160]}")
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


def _cell(r: dict | None, wide: bool) -> str:
    if r is None:
        return "-"
    if not r["ok"]:
        return f"error ({r['error'][:40]})"
    met = "met" if r["met"] else "short"
    if wide:
        return (f"{r['path']:.0f} m / {r['path_lb']:.2f} / {r['coverage']:.3f} {met} / "
                f"{100 * r['transit']:.1f} % / {r['plan_s']:.1f} s")
    return f"{r['path']:.1f} / {r['coverage']:.3f} / {met}"


def summary(files: list[Path], base: str = "today", wide: bool = False, relabel: dict | None = None) -> None:
    rows: dict[tuple[str, str], dict] = {}
    relabel = {str(Path(k)): v for k, v in (relabel or {}).items()}
    for f in files:
        for line in Path(f).read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                r["config"] = relabel.get(str(Path(f)), r["config"])
                rows[(r["item"], r["config"])] = r
    items = list(dict.fromkeys(k[0] for k in rows))
    configs = list(dict.fromkeys([c for c in CONFIGS if any(k[1] == c for k in rows)] + [k[1] for k in rows]))
    what = "path / path/lb / coverage / transit / plan s" if wide else "path / cov / met"
    print("| item | " + " | ".join(f"{c} {what}" for c in configs) + " | auto chose |")
    print("|---|" + "---|" * (len(configs) + 1))
    for it in items:
        cells = [_cell(rows.get((it, c)), wide) for c in configs]
        chose = rows.get((it, "auto"), {}).get("chose", "")
        print(f"| {it} | " + " | ".join(cells) + f" | {chose} |")
    for c in configs:
        if c == base:
            continue
        lost, longer, n, shorter_lb = [], [], 0, []
        for it in items:
            b, r = rows.get((it, base)), rows.get((it, c))
            if not b or not r or not b["ok"]:
                continue
            n += 1
            if not r["ok"]:
                lost.append(f"{it} (error)")
                continue
            if b["met"] and not r["met"]:
                lost.append(it)
            if b["met"] and r["path"] > 1.01 * b["path"]:
                longer.append(f"{it} ({r['path'] / b['path']:.3f})")
            if not math.isnan(r.get("path_lb", float("nan"))) and not math.isnan(b.get("path_lb", float("nan"))):
                shorter_lb.append((b["path_lb"], r["path_lb"]))
        ratio = [r["path"] / b["path"] for it in items
                 if (b := rows.get((it, base))) and (r := rows.get((it, c))) and b["ok"] and r["ok"]]
        print(f"\n{c} against {base} ({n} items): (a) target lost on {len(lost)}: {', '.join(lost) or '-'}")
        print(f"  (b) > 1 % longer where {base} meets the target on {len(longer)}: {', '.join(longer) or '-'}")
        if ratio:
            print(f"  path / {base}'s path: median {statistics.median(ratio):.3f}, min {min(ratio):.3f}, "
                  f"max {max(ratio):.3f}")
        if shorter_lb:
            print(f"  (c) median path/(reachable/swath): {base} {statistics.median(b for b, _ in shorter_lb):.3f}, "
                  f"{c} {statistics.median(x for _, x in shorter_lb):.3f}")
        for key in ("coverage", "transit", "plan_s"):
            vals = [(rows[(it, base)][key], rows[(it, c)][key]) for it in items
                    if rows.get((it, base), {}).get("ok") and rows.get((it, c), {}).get("ok")]
            if vals:
                print(f"  median {key}: {base} {statistics.median(v for v, _ in vals):.3f}, "
                      f"{c} {statistics.median(v for _, v in vals):.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=["areas", "floors"], default="areas")
    ap.add_argument("--config", choices=list(CONFIGS), default="today")
    ap.add_argument("--maps", nargs="+", metavar="SUBSTR", help="floors: only maps whose path contains one")
    ap.add_argument("--only", nargs="+", metavar="SUBSTR", help="only items whose id contains one of these")
    ap.add_argument("--timeout", type=int, default=600, help="seconds before a plan counts as failed")
    ap.add_argument("--jsonl", default="runs/bench_default/plans.jsonl", help="append one line per plan here")
    ap.add_argument("--figures", default="", help="write each plan's figures under this folder")
    ap.add_argument("--summary", nargs="+", type=Path, metavar="JSONL", help="summarise these files and exit")
    ap.add_argument("--wide", action="store_true", help="summary: path/lb, transit share and planning time too")
    ap.add_argument("--relabel", nargs=2, action="append", default=[], metavar=("FILE", "CONFIG"),
                    help="summary: read FILE's plans as configuration CONFIG (a rerun of one config)")
    args = ap.parse_args(argv)
    if args.summary:
        summary(args.summary, wide=args.wide, relabel=dict(args.relabel))
        return 0
    shared_data()
    run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
