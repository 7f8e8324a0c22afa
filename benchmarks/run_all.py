"""Run every benchmark in turn (``make bench``); each prints its own table.

``--quick`` passes each benchmark its quick mode where it has one. Benchmarks are run on demand,
never by the test suite: their figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    out = tempfile.mkdtemp(prefix="covplan-bench-")
    runs = [
        ["bench_lidar.py"],
        ["bench_decomposition.py", *(["--quick", "--no-peers"] if args.quick else [])],
        ["bench_stitching.py", *(["--quick"] if args.quick else [])],
        ["table1.py", "--out", out],
        ["bench_slam.py", "--out", out, *(["--only", "odometry"] if args.quick else [])],
        ["bench_online.py", *(["--slam", "odometry", "--scenario", "s1"] if args.quick else [])],
        ["bench_ablate.py", *(["--skip-grid"] if args.quick else [])],
    ]
    failed = 0
    for cmd in runs:
        print(f"\n===== {' '.join(cmd)}", flush=True)
        rc = subprocess.call([sys.executable, str(HERE / cmd[0]), *cmd[1:]])
        failed += rc != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
