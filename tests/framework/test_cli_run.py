"""``covplan run`` as a user meets it: progress on a terminal or as log lines, a clean stop on
Ctrl-C / SIGTERM with every output written, ``python -m covplan``, a closed stdout."""

from __future__ import annotations

import io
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

from covplan.mission import load_mission
from covplan.online import CoverageLoop
from covplan.planner import plan_mission
from covplan.progress import Progress, ProgressDisplay, StopSignals

MISSION = """\
name: cli-run
seed: 3
area: {polygon: [[0, 0], [3, 0], [3, 1.5], [0, 1.5]]}
start: [0.3, 0.3]
robot: {coverage_width: 0.5, alpha1: 0, alpha2: 0, alpha3: 0, alpha4: 0, beams: 60}
decomposition: whole
slam: odometry
controller: {plugin: pure_pursuit, speed: 0.5}
"""


@pytest.fixture
def mission_file(tmp_path: Path) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(MISSION)
    return p


def _covplan(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "covplan", *args], text=True, **kw)


# ----- the loop's observer and stop request (in process) ----------------------------------


def test_request_stop_ends_the_loop_as_interrupted_with_every_output(mission_file, registry, tmp_path):
    m = load_mission(mission_file, registry)
    plan = plan_mission(m, registry)
    loop = CoverageLoop(m, plan, tmp_path / "out", figures=False, registry=registry)
    seen: list[Progress] = []

    def observe(p: Progress) -> None:
        seen.append(p)
        if p.steps >= 100:
            loop.request_stop()

    loop.progress = observe
    res = loop.run()
    assert res.stop_reason == "interrupted" and not res.completed
    assert seen[-1].stop_reason == "interrupted" and seen[-1].steps == 101  # the period in hand ends
    assert [p.steps for p in seen[:3]] == [10, 20, 30]
    assert all(b.t_s > a.t_s for a, b in zip(seen, seen[1:], strict=False))
    assert 0 < seen[-1].path_done_m < seen[-1].path_length_m and 0 < seen[-1].coverage_ratio < 1
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["stop_reason"] == "interrupted"
    assert (tmp_path / "out" / "coverage.csv").exists() and (tmp_path / "out" / "trajectory.csv").exists()


def test_progress_log_lines_and_time_left():
    clock = iter(range(0, 1000, 4)).__next__  # 4 s of wall clock between two snapshots
    out = io.StringIO()
    d = ProgressDisplay("log", stream=out, interval=10.0, clock=lambda: float(clock()))
    for k in range(1, 7):
        d(Progress(t_s=10.0 * k, wall_s=2.0 * k, steps=10 * k, path_done_m=2.0 * k,
                   path_length_m=40.0, coverage_ratio=0.05 * k, replans=0))
    d(Progress(t_s=70.0, wall_s=14.0, steps=70, path_done_m=14.0, path_length_m=40.0,
               coverage_ratio=0.35, replans=1, stop_reason="interrupted"))
    lines = out.getvalue().splitlines()
    assert len(lines) == 3  # every 10 s of wall clock (at 0 and 12 s), and the final snapshot
    assert lines[0] == ("progress: t 10.0 s (wall 2.0 s), path 5 % (2.0 / 40.0 m), coverage 0.050, "
                        "0 re-plans, ~3 min 10 s left (wall ~38 s)")  # 38 m at 0.2 m/s
    assert lines[-1].endswith("1 re-plan, stop: interrupted")


def test_time_left_counts_the_route_driven_before_a_replan():
    d = ProgressDisplay("none")
    d(Progress(50.0, 50.0, 100, 10.0, 20.0, 0.4, 0))
    p = Progress(60.0, 60.0, 120, 2.0, 8.0, 0.5, 1)  # a re-plan: a new, shorter route
    d(p)
    assert d.eta_s(p) == pytest.approx(6.0 / (12.0 / 60.0))


def test_quiet_and_auto_modes():
    assert ProgressDisplay("auto", stream=io.StringIO()).mode == "log"  # not a terminal
    quiet = io.StringIO()
    d = ProgressDisplay("none", stream=quiet)
    d(Progress(1.0, 1.0, 10, 0.5, 5.0, 0.1, 0, stop_reason="finished"))
    assert quiet.getvalue() == ""


def test_stop_signals_request_a_stop_then_restore_the_handlers():
    class Target:
        stops = 0

        def request_stop(self):
            self.stops += 1

    before = signal.getsignal(signal.SIGTERM)
    with StopSignals() as sig:
        sig.target = Target()
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert sig.target.stops == 1 and sig.exit_code == 143
        assert signal.getsignal(signal.SIGTERM) == before  # a second SIGTERM would end the process
    with pytest.raises(KeyboardInterrupt), StopSignals():  # no loop yet: planning is aborted
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
    assert signal.getsignal(signal.SIGTERM) == before


# ----- the command line (subprocesses, real signals) --------------------------------------


def _wait_for_progress(proc: subprocess.Popen, percent: int, timeout: float = 60.0) -> str:
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    deadline, seen, done = time.monotonic() + timeout, "", 0
    while time.monotonic() < deadline and done < percent:
        if sel.select(timeout=1.0):
            line = proc.stderr.readline()
            if not line:
                break
            seen += line
            hit = re.search(r"path (\d+) %", line)
            done = int(hit.group(1)) if hit else done
    assert done >= percent, seen
    return seen


def test_sigterm_stops_the_run_and_writes_every_output(mission_file, tmp_path):
    out = tmp_path / "out"
    proc = _covplan("run", str(mission_file), "--out", str(out), "--progress", "log", "--progress-interval", "0",
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for_progress(proc, 10)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "SIGTERM: stopping the robot" in stderr and "Traceback" not in stderr
    assert "stop: interrupted" in stdout and "report:" in stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] == "interrupted" and m["path_progress_ratio"] < 1.0
    for name in ("trajectory.csv", "coverage.csv", "events.json", "map.yaml", "report.html",
                 "figures/driven.png", "path.geojson"):
        assert (out / name).exists(), name


def test_progress_bar_on_a_terminal(mission_file, tmp_path):
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = _covplan("run", str(mission_file), "--out", str(tmp_path / "out"), "--no-figures", "--no-report",
                    stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    proc.communicate(timeout=120)
    os.close(master)
    screen = b"".join(chunks).decode("utf-8", "replace")
    assert proc.returncode == 0, screen
    assert "\r" in screen and "%|" in screen and "coverage" in screen and "re-plans" in screen
    assert "stop: finished" in screen and "progress:" not in screen


def test_quiet_prints_no_progress(mission_file, tmp_path):
    from click.testing import CliRunner

    from covplan.cli import cli

    res = CliRunner().invoke(cli, ["run", str(mission_file), "--out", str(tmp_path / "out"), "--quiet",
                                   "--no-figures", "--no-report"])
    assert res.exit_code == 0, res.output
    assert "progress" not in res.stderr and "stop: finished" in res.stdout


def test_python_dash_m_covplan():
    res = subprocess.run([sys.executable, "-m", "covplan", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and "Usage: covplan" in res.stdout and "run" in res.stdout


def test_closed_stdout_ends_quietly_and_still_writes_the_outputs(mission_file, tmp_path):
    """``covplan plan m.yaml | head -1``: the reader goes away after one line."""
    out = tmp_path / "out"
    proc = _covplan("plan", str(mission_file), "--out", str(out), "--no-figures",
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stdout.readline()
    proc.stdout.close()  # as head -1 does
    _, stderr = proc.communicate(timeout=120)
    assert first.startswith("planned cli-run")
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "internal error" not in stderr and stderr == ""
    assert (out / "report.html").exists()
