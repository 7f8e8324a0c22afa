"""Benchmark of ``covplan ablate``: speed-up of the local process pool, per-run executor overhead.

A 2 x 3 grid (decomposition x stitching, whichever plugins are installed; padded with a
``robot.coverage_width`` axis when fewer exist) over every feature of the shared areas
(/work/shared/data/areas/*.geojson, 42 areas) with 3 seeds in plan mode, run once with 1 worker
and once with 2. Then a trivial grid (a 2 m x 1 m rectangle, many seeds) measures what the
executor adds to each run: (executor wall time x workers - sum of run times) / runs.

    .venv/bin/python benchmarks/bench_ablate.py [--width 1.0] [--seeds 3] [--trivial 300]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
AREAS = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "areas"

PREFERRED = {
    "decomposition": ["bcd", "msa_ear_clip", "whole"],
    "stitching": ["classic_tsp", "modified_tsp", "optimal", "in_order"],
    "transit": ["visibility", "straight"],
}


def _pick(registry, kind: str, n: int) -> list[str]:
    names = registry.names(kind)
    ordered = [p for p in PREFERRED.get(kind, []) if p in names] + [p for p in names if p not in PREFERRED[kind]]
    return ordered[:n]


def _grid_axes(registry, width: float) -> dict[str, list]:
    decomps = _pick(registry, "decomposition", 2)
    stitchers = _pick(registry, "stitching", 3)
    axes: dict[str, list] = {"decomposition.plugin": decomps, "stitching.plugin": stitchers}
    missing = 6 // (len(decomps) * len(stitchers))
    if missing > 1:  # too few plugins installed: keep the grid at 6 combinations
        axes["robot.coverage_width"] = [round(width * (1 + 0.25 * i), 3) for i in range(missing)]
    return axes


def _load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _write(folder: Path, name: str, data: dict) -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, default=1.0, help="coverage width, metres (default 1.0)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--trivial", type=int, default=300, help="runs of the overhead grid")
    ap.add_argument("--skip-grid", action="store_true", help="only measure the executor overhead")
    args = ap.parse_args(argv)

    from covplan.ablate import default_workers, expand_grid, load_study, run_study
    from covplan.plugins import default_registry

    registry = default_registry()
    if not sorted(AREAS.glob("*.geojson")):
        print(f"shared areas not found in {AREAS} (set COVPLAN_SHARED_DATA)", file=sys.stderr)
        return 2
    transit = _pick(registry, "transit", 1)[0]
    print(f"cores available: {default_workers()} (os.cpu_count() = {os.cpu_count()})")
    with tempfile.TemporaryDirectory(prefix="bench-ablate-") as tmp:
        folder = Path(tmp)
        base = {
            "name": "bench",
            "area": {"polygon": [[0, 0], [2, 0], [2, 1], [0, 1]]},
            "start": None,
            "robot": {"coverage_width": args.width},
            "decomposition": _pick(registry, "decomposition", 1)[0],
            "stitching": _pick(registry, "stitching", 1)[0],
            "transit": transit,
        }
        base.pop("start")
        _write(folder, "base.yaml", base)

        if not args.skip_grid:
            axes = _grid_axes(registry, args.width)
            study = {
                "name": "grid", "base": "base.yaml", "areas": [str(AREAS / "*.geojson")],
                "seeds": list(range(1, args.seeds + 1)), "axes": axes, "mode": "plan",
                "metrics": ["path_length_m", "turns", "coverage_ratio", "planning_time_s"],
            }
            path = _write(folder, "grid.yaml", study)
            loaded = load_study(path)
            n = len(expand_grid(loaded))
            print(f"grid: {' x '.join(f'{k} {v}' for k, v in axes.items())} x {len(loaded.areas)} areas "
                  f"x {args.seeds} seeds = {n} runs, transit {transit}, width {args.width} m")
            walls = {}
            for workers in (1, 2):
                print(f"  load average before: {_load()}")
                t0 = time.perf_counter()
                r = run_study(loaded, folder / f"out{workers}", workers=workers, progress="log", figures=False)
                walls[workers] = (r.exec_s, time.perf_counter() - t0, r)
                print(f"  {workers} worker(s): executor {r.exec_s:.1f} s, whole study {walls[workers][1]:.1f} s, "
                      f"sum of runs {r.run_s:.1f} s, ok {r.ok}, failed {r.failed}")
            print(f"  load average after: {_load()} (other work on the machine inflates the 2-worker time)")
            if walls[1][2].failed or walls[2][2].failed:
                print("  WARNING: some runs failed; the timings below compare unequal work")
            speedup = walls[1][0] / walls[2][0]
            print(f"  speed-up 2 workers vs 1: {speedup:.2f}x (ideal 2.00x; efficiency {speedup / 2:.0%})")
            print(f"  run-time sum with 2 workers / with 1: {walls[2][2].run_s / walls[1][2].run_s:.2f} "
                  "(>1 means the runs themselves slowed down when sharing the machine)")

        trivial = {
            "name": "trivial", "base": "base.yaml", "seeds": list(range(args.trivial)),
            "axes": {}, "metrics": ["path_length_m"],
        }
        path = _write(folder, "trivial.yaml", trivial)
        for workers in (1, 2):
            r = run_study(path, folder / f"trivial{workers}", workers=workers, progress="none", figures=False)
            if r.failed:
                print(f"  WARNING: {r.failed} trivial runs failed")
            per_run = (r.exec_s * workers - r.run_s) / r.ran
            print(f"trivial grid, {workers} worker(s): {r.ran} runs in {r.exec_s:.2f} s "
                  f"({r.ran / r.exec_s:.0f} runs/s), mean run {r.run_s / r.ran * 1000:.2f} ms, "
                  f"executor overhead {per_run * 1000:.2f} ms/run (incl. pool start-up and one SQLite "
                  "commit per row)")
            if workers == 1:
                import sqlite3

                con = sqlite3.connect(r.db_path)
                gaps = [e - s for e, s in con.execute("SELECT elapsed_s, run_s FROM runs") if e and s]
                con.close()
                print(f"  median (driver-side elapsed - worker run time) per run: "
                      f"{statistics.median(gaps) * 1000:.2f} ms (includes waiting behind the run before it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
