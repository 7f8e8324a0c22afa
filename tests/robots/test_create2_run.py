"""``covplan run`` with the create2 plugin against the Open Interface emulator, end to end.

A real robot has no ground truth: the trajectory has estimated poses only, and the metrics,
figures, report and exports must be made from them. The run is a subprocess talking to the
emulator's pty in real time; one run finishes, one is stopped by a real SIGINT.
"""

from __future__ import annotations

import csv
import json
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("serial", reason="the create2 plugin needs pyserial: pip install 'covplan-slam[create2]'")

from covplan_plugins.robots.create2 import oi
from covplan_plugins.robots.create2.emulator import Create2Emulator

# a 1.2 x 0.8 m patch: three sweeps, about 12 s of driving at 0.5 m/s
MISSION = """\
name: create2-emulated
area: {{polygon: [[0, 0], [1.2, 0], [1.2, 0.8], [0, 0.8]]}}
start: [0.2, 0.2]
robot: {{plugin: create2, port: "{port}", lidar: none, coverage_width: 0.4, radius: 0.1}}
slam: odometry
controller: {{plugin: pure_pursuit, speed: 0.5, decel: 1.0, turn_gain: 4.0, max_omega: 3.0}}
"""


def _start(tmp_path: Path, emu: Create2Emulator, *extra: str) -> tuple[subprocess.Popen, Path]:
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION.format(port=emu.port))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "covplan", "run", str(mission), "--out", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )
    return proc, out


def _estimated_only(out: Path) -> list[dict[str, str]]:
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 20
    assert all(r["x_true"] == "" for r in rows) and all(r["x_est"] != "" for r in rows)
    return rows


def _stopped_then_off(emu: Create2Emulator) -> None:
    """The last commands: wheels to zero (Drive Direct 0 0), later Stop (173); wheels still."""
    ops = [op for op, _ in emu.commands]
    assert ops[-1] == oi.cmd_stop()[0]
    drives = [i for i, (op, _) in enumerate(emu.commands) if op == 145]
    assert drives and emu.commands[drives[-1]][1] == bytes(4) and drives[-1] < len(ops) - 1
    assert emu.v_left == 0 and emu.v_right == 0


def test_create2_run_without_ground_truth_finishes_with_every_output(tmp_path):
    with Create2Emulator() as emu:
        proc, out = _start(tmp_path, emu, "--progress", "log", "--progress-interval", "2")
        stdout, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
        _stopped_then_off(emu)
    assert "stop: finished" in stdout and "report:" in stdout
    assert "progress:" in stderr and "coverage" in stderr  # log lines: stderr is not a terminal
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] == "finished" and m["run_completed"] is True
    assert m["ate_rmse_m"] is None and m["coverage_ratio_actual"] is None  # nothing to compare with
    assert m["coverage_ratio_estimated"] > 0.8 and m["driven_length_m"] > 2.0
    _estimated_only(out)
    html = (out / "report.html").read_text()
    assert "id='traj-est'" in html and "id='traj-true'" not in html and "id='marker-true'" not in html
    assert "estimated poses only" in html
    for name in ("driven.png", "trajectories.png", "coverage.png"):
        assert (out / "figures" / name).stat().st_size > 1000, name
    from covplan.export import export_run, read_nav2

    for fmt in ("geojson", "csv", "wkt"):
        assert export_run(out, fmt).stat().st_size > 0
    assert len(read_nav2(export_run(out, "nav2"))[0]) >= 4


def test_sigint_stops_the_create2_and_still_writes_every_output(tmp_path):
    with Create2Emulator() as emu:
        proc, out = _start(tmp_path, emu, "--progress", "log", "--progress-interval", "0")
        sel = selectors.DefaultSelector()
        sel.register(proc.stderr, selectors.EVENT_READ)
        deadline, seen, done = time.monotonic() + 60, "", 0
        # wait until the robot is a fifth along the route, then Ctrl-C
        while time.monotonic() < deadline and done < 20:
            if sel.select(timeout=1.0):
                line = proc.stderr.readline()
                if not line:
                    break
                seen += line
                hit = re.search(r"path (\d+) %", line)
                done = int(hit.group(1)) if hit else done
        assert done >= 20, seen
        assert emu.v_left != 0 or emu.v_right != 0  # moving when interrupted
        os.kill(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 128 + signal.SIGINT, stderr
        _stopped_then_off(emu)
    assert "Traceback" not in stderr and "SIGINT: stopping the robot" in stderr
    assert "stop: interrupted" in stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] == "interrupted" and m["run_completed"] is False
    assert 0.1 < m["path_progress_ratio"] < 0.9
    _estimated_only(out)
    for name in ("report.html", "coverage.csv", "events.json", "map.yaml", "figures/driven.png"):
        assert (out / name).exists(), name
