"""report.html in a real browser: Debian's headless Chromium loads it from a file URL.

The page reads ``#test-slider=F`` / ``test-run=F`` / ``test-zoom=Z`` from its URL hash, moves the
sliders there on load, and mirrors the markers' positions in ``data-*`` attributes of the plan SVG;
``--dump-dom`` then shows the DOM after the scripts ran.
"""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from covplan.report import write_report

pytestmark = pytest.mark.browser

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-extensions",
    "--disable-default-apps",
    "--mute-audio",
]


@pytest.fixture(scope="module")
def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        exe = shutil.which(name)
        if exe:
            return exe
    pytest.skip("Chromium is not installed: `apt-get install -y chromium` to run the browser tests")


def run_chromium(exe: str, url: str, *extra: str, timeout: float = 90) -> str:
    """Run headless Chromium on ``url`` with a fresh profile; returns stdout."""
    with tempfile.TemporaryDirectory(prefix="covplan-chromium-") as profile:
        env = dict(os.environ, HOME=profile)
        proc = subprocess.run(
            [exe, *FLAGS, f"--user-data-dir={profile}", *extra, url],
            capture_output=True, text=True, timeout=timeout, env=env, check=False,
        )
    assert proc.returncode == 0, f"chromium failed ({proc.returncode}): {proc.stderr[-2000:]}"
    return proc.stdout


class _Attrs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.by_id: dict[str, dict[str, str]] = {}
        self.tags: list[tuple[str, dict[str, str]]] = []

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        self.tags.append((tag, a))
        if "id" in a:
            self.by_id[a["id"]] = a

    handle_startendtag = handle_starttag


def dump_dom(exe: str, report: Path, fragment: str) -> _Attrs:
    out = run_chromium(exe, report.resolve().as_uri() + "#" + fragment, "--virtual-time-budget=3000", "--dump-dom")
    p = _Attrs()
    p.feed(out)
    assert "plan-svg" in p.by_id, "the dumped DOM has no plan SVG: " + out[:500]
    return p


def _route(run_dir: Path) -> np.ndarray:
    doc = json.loads((run_dir / "path.geojson").read_text())
    f = next(f for f in doc["features"] if f["properties"]["role"] == "path")
    return np.asarray(f["geometry"]["coordinates"], float)


def _at_fraction(xy: np.ndarray, f: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    t = f * s[-1]
    return np.array([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])])


def test_report_renders_and_slider_moves_marker(chromium: str, plan_run: Path, tmp_path: Path) -> None:
    report = write_report(plan_run)
    xy = _route(plan_run)
    seen = []
    for f in (0.0, 0.5, 1.0):
        dom = dump_dom(chromium, report, f"test-slider={f}" + ("&test-zoom=2" if f == 1.0 else ""))
        assert dom.by_id.get("metrics-table") is not None, "metrics table missing from the rendered DOM"
        assert any(t == "tr" and a.get("data-key") == "path_length_m" for t, a in dom.tags)
        svg = dom.by_id["plan-svg"]
        assert float(svg["data-route-fraction"]) == pytest.approx(f)
        marker = np.array([float(svg["data-marker-x"]), float(svg["data-marker-y"])])
        np.testing.assert_allclose(marker, _at_fraction(xy, f), atol=1e-4)
        # the circle itself moved (SVG y is flipped)
        circle = dom.by_id["marker"]
        np.testing.assert_allclose([float(circle["cx"]), -float(circle["cy"])], marker, atol=1e-4)
        seen.append(marker)
    np.testing.assert_allclose(seen[0], xy[0], atol=1e-9)
    np.testing.assert_allclose(seen[2], xy[-1], atol=1e-6)
    assert np.linalg.norm(seen[1] - seen[0]) > 0.1, "the slider did not move the marker"
    svg = dom.by_id["plan-svg"]  # the last one was also zoomed in twice
    home = [float(v) for v in svg["data-viewbox"].split()]
    now = [float(v) for v in svg["viewbox"].split()]
    assert now[2] == pytest.approx(home[2] / 2) and now[3] == pytest.approx(home[3] / 2)
    assert float(svg["data-zoom"]) == pytest.approx(2.0)
    assert float(svg["data-route-length"]) == pytest.approx(
        np.hypot(*np.diff(xy, axis=0).T).sum(), rel=1e-6)


def test_run_slider_replays_trajectory(chromium: str, online_run: Path) -> None:
    report = write_report(online_run)
    rows = np.genfromtxt(online_run / "trajectory.csv", delimiter=",", names=True)
    dom = dump_dom(chromium, report, "test-run=0.5")
    svg = dom.by_id["plan-svg"]
    t_mid = rows["t"][0] + 0.5 * (rows["t"][-1] - rows["t"][0])
    assert float(svg["data-run-t"]) == pytest.approx(t_mid, abs=1e-3)
    expect_true = [np.interp(t_mid, rows["t"], rows["x_true"]), np.interp(t_mid, rows["t"], rows["y_true"])]
    expect_est = [np.interp(t_mid, rows["t"], rows["x_est"]), np.interp(t_mid, rows["t"], rows["y_est"])]
    np.testing.assert_allclose([float(svg["data-true-x"]), float(svg["data-true-y"])], expect_true, atol=1e-3)
    np.testing.assert_allclose([float(svg["data-est-x"]), float(svg["data-est-y"])], expect_est, atol=1e-3)
    assert "replans-table" in dom.by_id


def test_run_slider_without_ground_truth(chromium: str, estimated_run: Path) -> None:
    report = write_report(estimated_run)
    rows = np.genfromtxt(estimated_run / "trajectory.csv", delimiter=",", names=True)
    dom = dump_dom(chromium, report, "test-run=0.5")
    svg = dom.by_id["plan-svg"]
    t_mid = rows["t"][0] + 0.5 * (rows["t"][-1] - rows["t"][0])
    expect_est = [np.interp(t_mid, rows["t"], rows["x_est"]), np.interp(t_mid, rows["t"], rows["y_est"])]
    np.testing.assert_allclose([float(svg["data-est-x"]), float(svg["data-est-y"])], expect_est, atol=1e-3)
    assert "data-true-x" not in svg and "marker-true" not in dom.by_id
    assert any(a.get("data-report-ready") == "1" for tag, a in dom.tags if tag == "body")  # JS ran through


def test_screenshot_shows_the_plan(chromium: str, plan_run: Path, tmp_path: Path) -> None:
    from PIL import Image

    report = write_report(plan_run)
    shot = tmp_path / "report.png"
    run_chromium(chromium, report.resolve().as_uri() + "#test-slider=0.5", f"--screenshot={shot}",
                 "--window-size=1280,2000", "--virtual-time-budget=3000")
    assert shot.exists() and shot.stat().st_size > 20_000
    img = np.asarray(Image.open(io.BytesIO(shot.read_bytes())).convert("RGB")).astype(int)
    assert img.shape[:2] == (2000, 1280)

    def count(rgb: tuple[int, int, int], tol: int = 40) -> int:
        return int((np.abs(img - np.array(rgb)).sum(axis=2) < tol).sum())

    assert count((0x15, 0x65, 0xC0)) > 200, "no sweep-blue pixels: the plan SVG did not render"
    assert count((0xFF, 0xEB, 0x3B)) > 20, "no marker-yellow pixels: the marker did not render"
    assert count((0x1F, 0x3B, 0x73)) > 5000, "no header: the page did not render"


def test_wheel_zooms_about_the_cursor_and_drag_pans(chromium: str, plan_run: Path) -> None:
    report = write_report(plan_run)
    dom = dump_dom(chromium, report, "test-wheel=-300")
    svg = dom.by_id["plan-svg"]
    home = np.array([float(v) for v in svg["data-viewbox"].split()])
    now = np.array([float(v) for v in svg["viewbox"].split()])
    k = math.exp(-300 * 0.0015)
    np.testing.assert_allclose(now[2:], home[2:] * k, rtol=1e-6)
    # zoomed about the centre of the element, which is the centre of the view box
    np.testing.assert_allclose(now[:2] + now[2:] / 2, home[:2] + home[2:] / 2, atol=1e-3 * home[2])  # about a pixel
    assert float(svg["data-zoom"]) == pytest.approx(1 / k, rel=1e-3)

    dom = dump_dom(chromium, report, "test-drag=100,50")
    now = np.array([float(v) for v in dom.by_id["plan-svg"]["viewbox"].split()])
    shift = now[:2] - home[:2]
    np.testing.assert_allclose(now[2:], home[2:])  # a drag does not zoom
    assert shift[0] < 0 and shift[1] < 0, "dragging right/down must move the view left/up"
    assert shift[0] / shift[1] == pytest.approx(2.0, rel=1e-6)
