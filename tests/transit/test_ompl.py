"""OMPL transit: links inside the area, deterministic per seed, fallback, quiet exit."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

from covplan.errors import PlanningError

pytest.importorskip("ompl", reason="the ompl transit needs OMPL: pip install 'covplan-slam[ompl]'")

from covplan_plugins.transit.ompl_transit import OmplParams, OmplTransit  # noqa: E402
from covplan_plugins.transit.visibility import Visibility  # noqa: E402


def _room() -> Polygon:
    holes = [
        [(4, 2), (6, 2), (6, 14), (4, 14)],
        [(9, 6), (11, 6), (11, 18), (9, 18)],
        [(14, 2), (16, 2), (16, 14), (14, 14)],
    ]
    return orient(Polygon([(0, 0), (20, 0), (20, 20), (0, 20)], holes), 1.0)


QUERIES = [((5.0, 1.0), (5.0, 15.0)), ((1.0, 10.0), (19.0, 10.0)), ((7.5, 3.0), (12.5, 19.0))]


def _planner(seed: int = 7, **kw) -> OmplTransit:
    t = OmplTransit(OmplParams(**kw))
    t.prepare(_room(), seed)
    return t


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"planner": "rrtstar", "iterations": 1500},
        {"turning_radius": 0.8},
        {"turning_radius": 0.8, "curve": "dubins"},
    ],
    ids=["rrtconnect", "rrtstar", "reedsshepp", "dubins"],
)
def test_links_inside_and_not_shorter_than_optimal(kw):
    t = _planner(**kw)
    exact = Visibility()
    exact.prepare(_room(), 0)
    free = _room().buffer(1e-7 * 20)
    for a, b in QUERIES:
        a, b = np.array(a), np.array(b)
        p = t.link(a, b)
        assert np.allclose(p[0], a) and np.allclose(p[-1], b)
        assert free.covers(LineString(p))
        assert _length(p) >= exact.cost(a, b) - 1e-9
    if not kw.get("turning_radius"):
        assert t.fallbacks == 0


@pytest.mark.parametrize("kw", [{}, {"planner": "rrtstar", "iterations": 800}, {"turning_radius": 0.8}])
def test_deterministic_with_a_seed(kw):
    a, b = np.array(QUERIES[2][0]), np.array(QUERIES[2][1])
    first = _planner(seed=3, **kw).link(a, b)
    again = _planner(seed=3, **kw)
    assert np.array_equal(again.link(a, b), first)
    assert np.array_equal(again.link(a, b), first)  # a repeated query re-seeds too


def test_failure_falls_back_or_raises():
    """A car with a 40 m turning radius cannot turn inside a 20 m room."""
    a, b = np.array([1.0, 1.0]), np.array([1.0, 19.0])
    t = _planner(turning_radius=40.0, curve="dubins", time_limit=0.2, attempts=1)
    p = t.link(a, b)
    assert t.fallbacks == 1
    exact = Visibility()
    exact.prepare(_room(), 0)
    assert np.allclose(p, exact.link(a, b))
    strict = _planner(turning_radius=40.0, curve="dubins", time_limit=0.2, attempts=1, fallback="error")
    with pytest.raises(PlanningError, match="OMPL"):
        strict.link(a, b)


def test_cost_matrix_models():
    pts = np.array([QUERIES[0][0], QUERIES[0][1], QUERIES[1][0]])
    t = _planner()
    exact = Visibility()
    exact.prepare(_room(), 0)
    assert np.allclose(t.cost_matrix(pts, pts), exact.cost_matrix(pts, pts))
    planned = _planner(cost_model="planned").cost_matrix(pts, pts)
    assert np.all(planned >= exact.cost_matrix(pts, pts) - 1e-9)


def test_quiet_and_no_nanobind_leaks_at_exit(repo_root):
    """A script planning links (module-level variables included) prints nothing from OMPL and
    no 'nanobind: leaked' warnings at interpreter exit."""
    code = textwrap.dedent(
        """
        import numpy as np
        from shapely.geometry import Polygon
        from covplan_plugins.transit.ompl_transit import OmplParams, OmplTransit
        area = Polygon([(0, 0), (20, 0), (20, 20), (0, 20)], [[(4, 2), (6, 2), (6, 14), (4, 14)]])
        t = OmplTransit(OmplParams(turning_radius=0.5))
        t.prepare(area, 1)
        path = t.link(np.array([5.0, 1.0]), np.array([5.0, 15.0]))
        t2 = OmplTransit(OmplParams(planner="rrtstar", iterations=300))
        t2.prepare(area, 1)
        path2 = t2.link(np.array([5.0, 1.0]), np.array([5.0, 15.0]))
        print("ok", len(path) > 2, len(path2) > 2)
        """
    )
    env = {"PATH": "/usr/bin:/bin", "COVPLAN_VERBOSE": "0"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok True True"
    assert "leaked" not in r.stderr
    assert "Info:" not in r.stderr + r.stdout and "Debug:" not in r.stderr + r.stdout
