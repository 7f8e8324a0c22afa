"""The closed loop on the simulation scenarios (missions/sim/*.yaml) with each SLAM plugin.

Prints one row per (scenario, SLAM): actual coverage of the reachable true area, re-plans,
collisions, guard stops (forward motion refused by the SLAM map), skipped legs, ATE, loop-closure
error, simulated duration, wall time and the real-time factor.
Run on demand (minutes): ``.venv/bin/python benchmarks/bench_online.py [--slam odometry ...] [--slam-set KEY=VALUE ...]
[--scenario s1 ...] [--max-duration S] [--seeds 15 16 17]``.

One closed-loop run is one sample: a small change moves a particle filter's trajectory, and the
outcome with it. ``--seeds`` runs each (scenario, SLAM) with each mission seed (robot noise, SLAM
sampling) and adds a summary row: mean and worst coverage, collisions summed, mean ATE.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import yaml

from covplan.mission import load_mission
from covplan.online import run_online
from covplan.planner import plan_mission
from covplan.yamlfile import parse_assignments

REPO = Path(__file__).resolve().parents[1]


COLS = ["coverage_ratio_actual", "replans", "collisions", "guard_stops", "skipped_legs", "ate_rmse_m",
        "loop_closure_error_m", "loop_closure_error_deg", "duration_s", "wall_time_s"]


def _run_one(f: Path, slam: str, slam_set: dict, seed: int | None, args: argparse.Namespace) -> dict:
    """One closed-loop run of mission file ``f`` with ``slam`` (and ``seed``, if given): its row."""
    d = yaml.safe_load(f.read_text())
    own = d.get("slam")
    own = {"plugin": own} if isinstance(own, str) else dict(own or {})
    # the mission's own options for this plugin are kept; --slam-set overrides them
    d["slam"] = own if own.get("plugin") == slam else {"plugin": slam}
    d["slam"].update(slam_set)
    if seed is not None:
        d["seed"] = seed
    if d["name"].startswith("s1"):
        d.setdefault("online", {})["return_to_start"] = True
    if args.max_duration:
        d.setdefault("online", {})["max_duration"] = args.max_duration
    mission = load_mission(d)
    mission._source = f  # relative paths as in the file
    plan = plan_mission(mission)
    t0 = time.perf_counter()
    name = f"{f.stem}-{slam}" + ("" if seed is None else f"-{seed}")
    if args.out is not None:
        result = run_online(mission, plan, args.out / name, figures=False)
    else:
        with tempfile.TemporaryDirectory() as out:
            result = run_online(mission, plan, out, figures=False)
    wall = time.perf_counter() - t0
    m = result.metrics
    factor = m["duration_s"] / wall if wall > 0 else float("nan")
    return {"scenario": f.stem, "slam": slam, "seed": mission.seed, **{c: m.get(c) for c in COLS},
            "realtime_factor": factor, "stop_reason": result.stop_reason}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--slam", nargs="*", default=["odometry", "particle_filter", "ekf"])
    ap.add_argument("--slam-set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="SLAM plugin options for every run, e.g. --slam-set particles=50 sameSide=true")
    ap.add_argument("--scenario", nargs="*", default=None, help="name prefixes, e.g. s1 s2")
    ap.add_argument("--max-duration", type=float, default=None, help="cap on simulated seconds")
    ap.add_argument("--seeds", nargs="*", type=int, default=None,
                    help="run each (scenario, SLAM) with each of these mission seeds (default: the mission's own)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument("--out", type=Path, default=None,
                    help="keep each run's outputs (trajectory, coverage, events, map) in OUT/<scenario>-<slam>")
    args = ap.parse_args()
    slam_set = parse_assignments(args.slam_set)
    files = sorted((REPO / "missions" / "sim").glob("s*.yaml"))
    if args.scenario:
        files = [f for f in files if any(f.name.startswith(p) for p in args.scenario)]
    print(f"{'scenario':<24} {'slam':<16} " + " ".join(f"{c[:14]:>14}" for c in COLS) + f" {'x real time':>12}")
    rows = []
    for f in files:
        for slam in args.slam:
            runs = []
            for seed in args.seeds or [None]:
                row = _run_one(f, slam, slam_set, seed, args)
                label = f.stem if seed is None else f"{f.stem}@{seed}"
                vals = " ".join(
                    f"{row.get(c):>14.4f}" if isinstance(row.get(c), float) else f"{row.get(c)!s:>14}" for c in COLS
                )
                print(f"{label:<24} {slam:<16} {vals} {row['realtime_factor']:>12.1f}", flush=True)
                rows.append(row)
                runs.append(row)
            if len(runs) > 1:
                cov = [r["coverage_ratio_actual"] for r in runs]
                ate = [r["ate_rmse_m"] for r in runs if r["ate_rmse_m"] is not None]
                print(f"{'  ' + f.stem + ' mean':<24} {slam:<16} coverage mean {sum(cov) / len(cov):.4f} "
                      f"worst {min(cov):.4f}, collisions {sum(r['collisions'] for r in runs)}, "
                      f"ATE mean {sum(ate) / max(len(ate), 1):.3f} m over {len(runs)} seeds", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
