"""Graph SLAM beside the particle filter on the MIT CSAIL log, in one run.

Each plugin runs in its own process (so memory is its own): relation error (Kummerle et al.
2009), wall and CPU time, realtime factor, resident memory growth over the run and, for graph,
loop closures accepted / rejected and each accepted closure checked against the relations.

    .venv/bin/python benchmarks/bench_graph_slam.py [--data DIR] [--only graph] [--set graph.KEY=VALUE]

The closure check: a closure says "scan k seen from scan c is z". A relation (t_i, t_j, delta*)
whose ends lie within ``--near`` seconds of (t_c, t_k) (either way round) gives the truth once
the short hops c -> i and k -> j are taken from the final trajectory; the closure is off by
|delta* (-)^-1 (hop_ci^-1 (+) z (+) hop_kj)|. Closures with no such relation are counted apart.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("COVPLAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "slam"
PLUGINS = ("particle_filter", "graph")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024
    return float("nan")


def closure_check(closures: np.ndarray, traj: np.ndarray, relations: np.ndarray, near: float) -> dict:
    """Per accepted closure the error (m, deg) against the nearest relation pair (see module doc)."""
    from covplan.slam_eval import nearest_indices
    from covplan_plugins.slam.posegraph import between, compose

    t = traj[:, 0]
    errs_t, errs_r = [], []
    unmatched = 0
    for tc, tk, *z in closures:  # one per closure
        z = np.array(z)
        best = None
        for flip in (False, True):
            ti, tj = (relations[:, 1], relations[:, 0]) if flip else (relations[:, 0], relations[:, 1])
            d = np.abs(ti - tc) + np.abs(tj - tk)
            ok = (np.abs(ti - tc) <= near) & (np.abs(tj - tk) <= near)
            if ok.any():
                r = int(np.flatnonzero(ok)[np.argmin(d[ok])])
                if best is None or d[r] < best[0]:
                    best = (d[r], r, flip)
        if best is None:
            unmatched += 1
            continue
        _, r, flip = best
        rel = relations[r, 2:5]
        if flip:  # the relation runs from the closure's k end to its c end: invert it
            rel = between(rel, np.zeros(3))
            ti, tj = relations[r, 1], relations[r, 0]
        else:
            ti, tj = relations[r, 0], relations[r, 1]
        ic, ik, ii, ij = nearest_indices(t, np.array([tc, tk, ti, tj]))
        hop_ci = between(traj[ic, 1:4], traj[ii, 1:4])
        hop_kj = between(traj[ik, 1:4], traj[ij, 1:4])
        est = compose(compose(between(hop_ci, np.zeros(3)), z), hop_kj)
        e = between(rel, est)
        errs_t.append(float(np.hypot(e[0], e[1])))
        errs_r.append(float(np.degrees(abs(e[2]))))
    et = np.array(errs_t)
    return {
        "closures": len(closures), "closures_checked": len(et), "closures_unmatched": unmatched,
        "closure_err_mean_m": float(et.mean()) if len(et) else float("nan"),
        "closure_err_max_m": float(et.max()) if len(et) else float("nan"),
        "closure_err_max_deg": float(max(errs_r)) if errs_r else float("nan"),
        "closures_off_by_0.2m": int((et > 0.2).sum()),
        "closure_errors_m": [round(v, 4) for v in errs_t],
    }


def worker(name: str, log_path: Path, rel_path: Path, options: dict, seed: int, near: float) -> dict:
    from covplan.plugins import default_registry
    from covplan.slam_eval import read_carmen, read_relations, relation_metrics, run_slam

    log = read_carmen(log_path)
    rel = read_relations(rel_path)
    entry = default_registry().get("slam", name)
    slam = entry.cls(entry.cls.Params(**options))
    rss0 = rss_mb()
    w0, c0 = time.perf_counter(), time.process_time()
    traj = run_slam(log, slam, seed=seed)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    m = relation_metrics(traj, rel)
    m.update({"slam": name, "wall_s": wall, "cpu_s": cpu, "realtime_factor": log.duration / wall,
              "realtime_factor_cpu": log.duration / cpu, "rss_start_mb": rss0, "rss_peak_mb": peak,
              "memory_growth_mb": peak - rss0, "log_duration_s": log.duration})
    if hasattr(slam, "stats"):
        m.update(slam.stats())
    if hasattr(slam, "loop_closures"):
        m.update(closure_check(slam.loop_closures(), traj, rel, near))
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--log", default="mit-csail.clf")
    ap.add_argument("--relations", default="mit-csail.relations")
    ap.add_argument("--only", action="append", choices=PLUGINS)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="PLUGIN.KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--near", type=float, default=1.0, help="closure check: relation ends within this, s")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()
    log, rel = args.data / args.log, args.data / args.relations
    if not log.exists() or not rel.exists():
        raise SystemExit(f"data not found: {log} / {rel} (set COVPLAN_SHARED_DATA)")
    from covplan.yamlfile import parse_assignments

    options: dict[str, dict] = {p: {} for p in PLUGINS}
    for key, value in parse_assignments(args.sets).items():
        plugin, opt = key.split(".", 1)
        options[plugin][opt] = value
    if args.worker:
        print(json.dumps(worker(args.worker, log, rel, options[args.worker], args.seed, args.near)))
        return
    rows = []
    for name in args.only or PLUGINS:  # one process each
        cmd = [sys.executable, __file__, "--worker", name, "--data", str(args.data), "--log", args.log,
               "--relations", args.relations, "--seed", str(args.seed), "--near", str(args.near)]
        for s in args.sets:
            cmd += ["--set", s]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        print(json.dumps({k: v for k, v in rows[-1].items() if k != "closure_errors_m"}), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    load = os.getloadavg()[0]
    print()
    print(f"{log.name}: {rows[0]['n_relations']} relations, {os.cpu_count()} cores, load average {load:.1f}")
    hdr = (f"{'plugin':<16} {'trans m':>8} {'+-':>7} {'rot deg':>8} {'+-':>6} {'wall s':>7} {'cpu s':>7} "
           f"{'RTF':>5} {'RTFcpu':>6} {'mem MB':>7} {'closures':>9} {'rejected':>8} {'off>0.2m':>8}")
    print(hdr)
    print("-" * len(hdr))
    for m in rows:
        print(f"{m['slam']:<16} {m['relation_trans_mean_m']:>8.4f} {m['relation_trans_std_m']:>7.4f} "
              f"{m['relation_rot_mean_deg']:>8.3f} {m['relation_rot_std_deg']:>6.3f} {m['wall_s']:>7.1f} "
              f"{m['cpu_s']:>7.1f} {m['realtime_factor']:>5.2f} {m['realtime_factor_cpu']:>6.2f} "
              f"{m['memory_growth_mb']:>7.1f} {str(m.get('loop_closures_accepted', '-')):>9} "
              f"{str(m.get('loop_closures_rejected', '-')):>8} {str(m.get('closures_off_by_0.2m', '-')):>8}")
    g = next((m for m in rows if m["slam"] == "graph"), None)
    if g is not None:
        print(f"graph closures checked against relations: {g['closures_checked']} of {g['closures']} "
              f"(max error {g['closure_err_max_m']:.3f} m, {g['closure_err_max_deg']:.2f} deg); "
              f"inconsistent (removed after optimising): {g.get('loop_closures_inconsistent')}")


if __name__ == "__main__":
    main()
