"""SLAM benchmark on the MIT CSAIL log (Kummerle et al. 2009 relations).

Runs odometry, particle_filter and ekf with their default options (override with
``--set plugin.KEY=VALUE``) and prints the relation-error table with wall time and realtime factor.

    .venv/bin/python benchmarks/bench_slam.py [--data DIR] [--out DIR] [--only particle_filter] [--against DIR]

``--against DIR`` compares each plugin's trajectory with ``DIR/<plugin>/trajectory.csv`` of an
earlier run (e.g. before a speed-up that should not change results) and prints the largest
difference, or "identical".
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from covplan.slam_eval import run_slam_eval
from covplan.yamlfile import parse_assignments

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "slam"
PLUGINS = ("odometry", "particle_filter", "ekf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--log", default="mit-csail.clf")
    ap.add_argument("--relations", default="mit-csail.relations")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "bench_slam")
    ap.add_argument("--only", action="append", choices=PLUGINS, help="run only this plugin (repeatable)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="PLUGIN.KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, metavar="DIR",
                    help="an earlier --out: compare each plugin's trajectory.csv with it")
    args = ap.parse_args()
    log, rel = args.data / args.log, args.data / args.relations
    if not log.exists() or not rel.exists():
        raise SystemExit(f"data not found: {log} / {rel}")
    options: dict[str, dict] = {p: {} for p in PLUGINS}
    for key, value in parse_assignments(args.sets).items():
        plugin, opt = key.split(".", 1)
        options[plugin][opt] = value
    rows = []
    for name in args.only or PLUGINS:
        m = run_slam_eval(log, rel, name, options[name], args.out / name, seed=args.seed)
        rows.append(m)
        print(json.dumps({k: v for k, v in m.items() if k != "options"}), flush=True)
        if args.against is not None:
            print(f"{name}: {compare_trajectories(args.out / name / 'trajectory.csv', args.against / name / 'trajectory.csv')}")
    hdr = f"{'plugin':<16} {'trans mean':>10} {'trans std':>10} {'rot mean':>9} {'rot std':>8} {'wall s':>8} {'RTF':>6} {'particles':>9} {'res m':>6}"
    print()
    print(f"{log.name}: relation errors (m, deg) over {rows[0]['n_relations']} relations, {rows[0]['n_scans']} scans, {os.cpu_count()} cores")
    print(hdr)
    print("-" * len(hdr))
    for m in rows:
        o = m["options"]
        print(
            f"{m['slam']:<16} {m['relation_trans_mean_m']:>10.4f} {m['relation_trans_std_m']:>10.4f} "
            f"{m['relation_rot_mean_deg']:>9.3f} {m['relation_rot_std_deg']:>8.3f} {m['wall_time_s']:>8.1f} "
            f"{m['realtime_factor']:>6.2f} {str(o.get('particles', '-')):>9} {o.get('delta', float('nan')):>6.3f}"
        )


def compare_trajectories(new: Path, old: Path) -> str:
    """"identical" when the two trajectory files are equal byte for byte, else the largest
    differences (m, deg) of the rows they share, by timestamp."""
    if not old.exists():
        return f"no {old} to compare with"
    if new.read_bytes() == old.read_bytes():
        return "identical trajectory"
    a = np.loadtxt(new, delimiter=",", skiprows=1, ndmin=2)
    b = np.loadtxt(old, delimiter=",", skiprows=1, ndmin=2)
    if len(a) != len(b) or not np.array_equal(a[:, 0], b[:, 0]):
        return f"different scans: {len(a)} rows against {len(b)}"
    dxy = float(np.hypot(a[:, 1] - b[:, 1], a[:, 2] - b[:, 2]).max())
    dth = float(np.degrees(np.abs(np.angle(np.exp(1j * (a[:, 3] - b[:, 3]))))).max())
    return f"trajectory differs: max {dxy:.6f} m, {dth:.4f} deg"


if __name__ == "__main__":
    main()
